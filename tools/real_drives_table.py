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
#: (row label, output folder, fjr run arguments): the default DSC (with the real-drive elements, its knobs from the
#: shipped nominal-model search, examples/designs/), the same with the rule's knobs for the control period, the
#: same variant without the elements (the law before issue 22 part 4), backstepping and PD + gravity
CONTROLLERS = (("dsc", "dsc", ["--controller", "dsc"]),
               ("dsc --link-bandwidth rule", "dsc_rule", ["--controller", "dsc", "--link-bandwidth", "rule"]),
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
    head = HEADER.format(commit=commit, cmd=cmd, duration=DURATION, window=min(5.0, DURATION / 4))
    text = head + TABLE_HEAD + "\n".join(rows) + "\n" + FOOTER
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
control period. The default DSC carries the real-drive elements (`--drive-terms spring_bias`, the default on a
real drive); the row `dsc --drive-terms none` is the same variant without them, the law before they existed.

Columns: control period [s]; max |z1| = max |q1 - qd| over t >= {window:g} s (the default window, min(5 s,
duration / 4)) [rad]; peak commanded |u| (per physics step; a diverged run stops when |u| > 1e8 N m) and peak
applied |u| (MuJoCo's `actuator_force`, clamped to the rating) [N m]; the fraction of control periods in which
MuJoCo clamped at least one motor; whether the run diverged.

"""

TABLE_HEAD = ("| model | controller | control period [s] | max \\|z1\\| [rad] | peak commanded \\|u\\| [N m] | "
              "peak applied \\|u\\| [N m] | saturated periods | diverged |\n|---|---|---|---|---|---|---|---|\n")

FOOTER = """
Reading:

- **The DSC's knobs by default** (`--link-bandwidth auto`): for each shipped arm's default run the link bandwidth
  and bias rate come from the nominal-model search shipped in `examples/designs/MODEL.json`
  (fjr_mujoco/rule_search.py: simulations of the nominal model at the run's rate, rating and task; it reads the
  whole nominal model at design time, said in the notes and metrics.json's `plan.knob_search`). The row
  `dsc --link-bandwidth rule` is the rule for the control period alone. `dsc --drive-terms none` is another run
  than the searched one, so it runs at the rule's knobs.
- **panda_flex: target met.** The default DSC (the `feedforward_scaled` variant with the real-drive elements of
  docs/theory/derivations.md, "Real-drive elements": spring-torque feed-forward reading K, a learnt per-joint
  deflection, adaptation held at the rating) tracks to 3.3e-4 rad over 10 s at Franka's 1 kHz. It never
  saturates and peaks at 76 N m against 87 N m; the search keeps the rule's own choice. PD + gravity reaches
  9.3e-3 rad. Without the elements (`--drive-terms none`) the variant commands 440 N m and tracks to 3.9 rad.
  Backstepping is refused at 1 kHz (message in the table; why in derivations.md, "Real-drive elements for
  backstepping": the link-side spring modes sit at 0.45-0.72 of the Nyquist rate and the unfiltered law turns the
  hold's delay into negative damping).
- **two_link_planar: target met** by the default DSC (4.0e-3 rad; the rule's knobs give 7.0e-3) and, just
  missed, by backstepping with its real-drive elements (5.2e-3 rad; 2.4e-3 with `--link-bandwidth search`,
  derivations.md).
- **three_link: target met** by the default DSC (1.8e-3 rad at the searched 26 rad/s; the rule's 89 rad/s gives
  0.53 rad with 23 % of the periods saturated) and by backstepping (9.3e-4 rad, no saturation).
- **two_link_paper: the target (0.005) is missed by the default DSC.** Its soft springs (K = 5 N m/rad, spring
  modes near 3 rad/s) need deflections of order a radian against ratings of 20 / 10 N m. The searched knobs give
  0.029 rad at 44 rad/s (0.55 % saturated), 10 times better than PD + gravity (0.29 rad, a regulator without
  feed-forward); the rule's 222 rad/s saturates in every period (4.5 rad). Backstepping diverges at 0.84 s by
  default and reaches 3.9e-3 rad with its own search (derivations.md).
- **Actuator delay** (`--actuator-delay`, MuJoCo's actuator delay, now on the compiled loop too):
  [actuator_delay.md](actuator_delay.md) (panda_flex, 4 s: the DSC 4.7e-4 / 5.0e-4 / 0.73 rad at 0 / 1 / 2 ms,
  PD + gravity 9.3e-3 / 0.055 / 0.88 rad).
- "refused": the run builder could not make the run; the message is the builder's. From rest, the default
  2 s soft start (`--blend`) keeps two_link_planar within its rating (docs/theory/derivations.md). On panda_flex
  from rest (joint 4 at the end of its range, -0.07 rad, the rest of the arm at 0: 1.6-1.8 rad from the task's
  centre) the default DSC does not recover: 2.5 rad over t >= 1.5 s of a 6 s run with the 2 s soft start (371 N m
  commanded, 3.1 % of the periods saturated; joints 4 and 6 overshoot by 1-2 rad during the move), unchanged by a
  design box of [-3, 3] rad (2.5 rad) or by theta-hat held in [0.01, 0.3] (2.6 rad); PD + gravity reaches 0.016
  rad with 11.5 % of the periods saturated (3 s and 8 s runs).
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
