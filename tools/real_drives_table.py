"""The table of docs/results/real_drives.md: every (model, controller) pair run by ``fjr run`` at the defaults
(the arm's control rate, its rated torque), read back from each run's metrics.json.

    python tools/real_drives_table.py run OUT     # runs the pairs (fjr run ... --out OUT/<model>_<controller>)
    python tools/real_drives_table.py write OUT   # writes docs/results/real_drives.md from OUT

The numbers are those of the runs' own metrics.json (fjr_mujoco.result.metrics), nothing recomputed here.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "results" / "real_drives.md"
MODELS = ("panda_flex", "two_link_paper", "two_link_planar", "three_link")
#: (row label, output folder, fjr run arguments): the default DSC (with the real-drive elements), the same variant
#: without them (the law before issue 22 part 4), backstepping and PD + gravity
CONTROLLERS = (("dsc", "dsc", ["--controller", "dsc"]),
               ("dsc --drive-terms none", "dsc_none", ["--controller", "dsc", "--drive-terms", "none"]),
               ("backstepping", "backstepping", ["--controller", "backstepping"]),
               ("pd_gravity", "pd_gravity", ["--controller", "pd_gravity"]))
DURATION = 10.0  # [s]


def command(model: str, args: list[str], out: Path, folder: str) -> list[str]:
    return ["fjr", "run", model, *args, "--duration", f"{DURATION:g}", "--out", str(out / f"{model}_{folder}")]


def run(out: Path) -> None:
    for m in MODELS:
        for _, folder, args in CONTROLLERS:
            cmd = command(m, args, out, folder)
            err = out / f"{m}_{folder}.err"
            out.mkdir(parents=True, exist_ok=True)
            p = subprocess.run([sys.executable, "-m", "fjr_mujoco.cli", *cmd[1:]], cwd=ROOT, check=False,
                               capture_output=True, text=True)
            if p.returncode != 0:
                err.write_text(p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}")


def _control_period(npz: Path) -> float | None:
    """The run's control period [s], from its result file's metadata."""
    sys.path.insert(0, str(ROOT))
    from fjr_mujoco.result import Result
    return float(Result.load(npz).meta["control_period"]) if npz.is_file() else None


def _fmt(v, spec=".3g") -> str:
    return "-" if v is None else format(v, spec)


def write(out: Path) -> None:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    rows = []
    for m in MODELS:
        for c, folder, _ in CONTROLLERS:
            f = out / f"{m}_{folder}" / "metrics.json"
            if not f.is_file():
                err = out / f"{m}_{folder}.err"
                why = " ".join(err.read_text().split()) if err.is_file() else "no metrics.json"
                rows.append(f"| {m} | {c} | - | - | - | - | - | refused: {why} |")
                continue
            met = json.loads(f.read_text())
            met["control_period_s"] = _control_period(out / f"{m}_{folder}" / "result.npz")
            dv = met.get("divergence")
            status = f"diverged at t = {dv['time']:.3g} s ({dv['signal']})" if met["diverged"] else "no"
            rows.append(f"| {m} | {c} | {_fmt(met.get('control_period_s'), 'g')} | {_fmt(met['max_abs_error'])} | "
                        f"{_fmt(met['peak_torque'])} | {_fmt(met['peak_torque_applied'])} | "
                        f"{_fmt(100 * met['saturation_fraction'], '.3g')} % | {status} |")
    cmd = " ".join(command("MODEL", ["--controller", "CONTROLLER"], Path("OUT"), "CONTROLLER"))
    text = HEADER.format(commit=commit, cmd=cmd, duration=DURATION) + TABLE_HEAD + "\n".join(rows) + "\n" + FOOTER
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text(text)
    print(f"wrote {DOC}")


HEADER = """# Real drives, real control rates (issue 22)

Every controller on every arm at the arm's own control rate and within its rated torque, as a user gets it from
`fjr run` at the defaults. Written by `python tools/real_drives_table.py write OUT` from the runs of
`{cmd}` (duration {duration:g} s; `python tools/real_drives_table.py run OUT` runs them), at commit `{commit}`
(plus the uncommitted table itself), on this machine's CPU, MuJoCo 4.1.

Defaults taken: panda_flex at Franka's 1 kHz (stored in the model) with Franka's rated 87 / 12 N m; the other arms
at 1 kHz (none published) with their illustrative ratings (their README.md, "Rated torque"); the physics step
chosen for the spring modes and dividing the 1 ms period. The gain rules (DSC, backstepping) design for the 1 ms
control period. The adaptive laws are the repository's, unchanged.

Columns: control period [s]; max |z1| = max |q1 - qd| over t >= 0.75 s (the default window, min(5 s, duration / 4))
[rad]; peak commanded |u| (per physics step; a diverged run stops when |u| > 1e8 N m) and peak applied |u|
(MuJoCo's `actuator_force`, clamped to the rating) [N m]; the fraction of control periods in which MuJoCo clamped
at least one motor; whether the run diverged.

"""

TABLE_HEAD = ("| model | controller | control period [s] | max \\|z1\\| [rad] | peak commanded \\|u\\| [N m] | "
              "peak applied \\|u\\| [N m] | saturated periods | diverged |\n|---|---|---|---|---|---|---|---|\n")

FOOTER = """
Reading (the laws are unchanged; only the drive became real):

- The model-based motor PD with gravity compensation fits every rating and never saturates (it is a regulator
  without feed-forward: two_link_paper's 0.25 rad is its lag on the moving set point, not a drive effect).
- The arms' adaptive laws are not ready for a real drive. On two_link_paper both diverge with every control period
  saturated: their start-up burst (DSC 332 N m, backstepping 4.2e4 N m commanded against 20 / 10 N m) is clipped,
  the error grows and the laws wind up. The same runs with `--torque-limit none` track to max |z1| = 1.5e-3 rad
  (DSC) and 5.7e-4 rad (backstepping) at the same 1 kHz, so the rating, not the rate, breaks them there.
  two_link_planar's backstepping does not diverge but commands 2e6 N m and saturates all the time (0.61 rad).
- On panda_flex the DSC law does not diverge but does not track (2.7 rad, theta-hat 20.9 at 3 s, 440 N m
  commanded), and the backstepping rule refuses a 1 ms period (no stable link bandwidth up to 1 / period). On
  three_link the DSC law stays within the rating but tracks to 0.78 rad only; backstepping reaches 0.064 rad with a
  short saturated start.
- "refused": the run builder could not make the run; the message is the builder's.
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("run", "write"))
    ap.add_argument("out", type=Path)
    a = ap.parse_args(argv)
    if a.action == "run":
        run(a.out)
    else:
        write(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
