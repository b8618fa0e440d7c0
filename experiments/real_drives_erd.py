"""Arms flexified from example-robot-data, run at their defaults: the makers' control rate and the URDF's ratings.

For each robot of examples/robots.toml (ur5, panda, z1) it runs, as a new user would,
  fjr flexify --robot NAME OUT/NAME/NAME.xml
  fjr run OUT/NAME/NAME.xml --duration 4 --controller C --out OUT/runs/NAME_C
for C in dsc (the default adaptive law, default real-drive elements) and pd_gravity, at fjr run's defaults: the
control rate flexify stores in the model (UR 500 Hz, Panda 1 kHz, from examples/robots.toml), the motors' rating
flexify copies from the URDF's <limit effort> (MuJoCo's forcerange), the default reference, initial state, soft
start and metrics window (t >= 1 s). A step that fails is recorded with its exact message (a finding, not a skip).
Reported: max |z1| after the transient, the fraction of control periods at the rating, the peak commanded and
applied torque per joint against the rating. Target (issue 22): max |z1| <= 0.02 rad over 4 s.

Writes docs/results/real_drives_erd.md.

Usage: python experiments/real_drives_erd.py [--robots NAME ...] [--controllers C ...] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

from _pages import commit, reading_section

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ("ur5", "panda", "z1")
CONTROLLERS = ("dsc", "pd_gravity")
DURATION = 4.0          # [s]
TARGET = 0.02           # [rad] issue 22's max |z1| target for the flexified arms
TIMEOUT = 1800.0        # [s] per command (a first run compiles its law: minutes)


def fjr(*args: str) -> tuple[int, str, float]:
    """Run ``python -m fjr_mujoco ARGS`` with this worktree first on the path: (exit status, output, wall [s])."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "fjr_mujoco", *args], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=TIMEOUT)
    return p.returncode, (p.stdout + p.stderr).strip(), time.perf_counter() - t0


def _last_error(text: str) -> str:
    lines = [ln for ln in text.splitlines() if "error" in ln.lower()] or text.splitlines()[-3:]
    return " ".join(lines[-1:]).strip()


def robot_rows(name: str, controllers, out: Path) -> list[dict]:
    """Flexify ``name`` and run each controller on it."""
    from fjr_mujoco.result import Result
    xml = out / name / f"{name}.xml"
    rc, text, wall = fjr("flexify", "--robot", name, str(xml), "--force")
    if rc != 0:
        return [{"robot": name, "controller": "-", "status": "flexify failed", "why": _last_error(text),
                 "wall_s": wall}]
    rate = next((ln.split("control rate")[1].strip() for ln in text.splitlines() if "control rate" in ln), None)
    rows = []
    for c in controllers:
        run_dir = out / "runs" / f"{name}_{c}"
        rc, text, wall = fjr("run", str(xml), "--duration", f"{DURATION:g}", "--controller", c, "--out",
                             str(run_dir))
        row = {"robot": name, "controller": c, "flexify_rate": rate, "wall_s": wall,
               "command": f"fjr run {xml.relative_to(out.parent) if xml.is_relative_to(out.parent) else xml} "
                          f"--duration {DURATION:g} --controller {c}"}
        notes = [ln.removeprefix("fjr: ") for ln in text.splitlines() if ln.startswith("fjr: control rate")
                 or ln.startswith("fjr: dt =")]
        row["notes"] = notes
        if rc != 0 or not (run_dir / "metrics.json").exists():
            rows.append({**row, "status": f"run failed (exit {rc})", "why": _last_error(text)})
            continue
        m = json.loads((run_dir / "metrics.json").read_text())
        r = Result.load(run_dir / "result.npz")
        peak_j = r.meta.get("peak_abs_u_applied")
        row.update(status="diverged" if m["diverged"] else "ok", max_abs_z1=m["max_abs_error"],
                   saturation=m["saturation_fraction"], peak_u=m["peak_torque"],
                   peak_u_applied=m["peak_torque_applied"], torque_limit=m["torque_limit"],
                   peak_applied_per_joint=[float(v) for v in peak_j] if peak_j else None,
                   control_period=(r.meta.get("run") or {}).get("control_period"),
                   dt=(r.meta.get("run") or {}).get("dt"))
        if m["diverged"]:
            row["why"] = str(r.divergence.as_dict() if r.divergence else "")
        rows.append(row)
        print(json.dumps(row, default=str), flush=True)
    return rows


def _fmt(v, spec=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def page(rows: list[dict], stamp: str, command: str, wall: float, md: Path) -> str:
    out = ["# Arms flexified from example-robot-data, at their makers' rates and URDF ratings (issue 22)", "",
           f"Written by `{command}` at commit `{stamp}`, on this machine's CPU (2 cores shared with other jobs: "
           f"{wall:.0f} s of wall time in all, an upper bound, including compiling any control law not yet cached). "
           f"Each arm: `fjr flexify --robot NAME OUT/NAME/NAME.xml` (drive values and rate from "
           f"examples/robots.toml, effort limits from the URDF), then `fjr run OUT/NAME/NAME.xml --duration "
           f"{DURATION:g} --controller C` at its defaults (the rate flexify stored, the rating, the default "
           "reference about the home keyframe, initial state, soft start, window t >= 1 s). The laws and rules "
           f"are the repository's, unchanged. Target: max |z1| <= {TARGET:g} rad.", "",
           "Columns: control period and physics step [s]; max |z1| [rad] after the transient; the fraction of "
           "control periods in which MuJoCo clamped a motor; peak commanded |u| (what the law asked) and peak "
           "applied |u| per joint (MuJoCo's, clamped) [N m] against the URDF's effort limits.", "",
           "| robot | controller | period / dt [s] | max \\|z1\\| [rad] | saturated | peak commanded \\|u\\| [N m] | "
           "peak applied per joint [N m] | rating [N m] | target met | status |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["status"] not in ("ok", "diverged"):
            out.append(f"| {r['robot']} | {r['controller']} | | | | | | | no | {r['status']}: `{r['why']}` |")
            continue
        met = "yes" if r["status"] == "ok" and r["max_abs_z1"] <= TARGET else "no"
        status = "bounded" if r["status"] == "ok" else r["status"]  # not diverged: read max |z1|
        pj = r.get("peak_applied_per_joint")
        lim = r.get("torque_limit")
        out.append(f"| {r['robot']} | {r['controller']} | {_fmt(r.get('control_period'))} / {_fmt(r.get('dt'))} | "
                   f"{_fmt(r['max_abs_z1'])} | {_fmt(100 * r['saturation'])} % | {_fmt(r['peak_u'])} | "
                   f"{', '.join(_fmt(v, '.3g') for v in pj) if pj else '-'} | "
                   f"{', '.join(_fmt(float(v), 'g') for v in lim) if lim else '-'} | {met} | {status}"
                   f"{': ' + r['why'] if r.get('why') else ''} |")
    out += ["", "The builder's choices, as `fjr run` printed them:", ""]
    seen = set()
    for r in rows:
        for n in r.get("notes", []):
            key = (r["robot"], n)
            if key not in seen:
                seen.add(key)
                out.append(f"- {r['robot']}: {n}")
    return "\n".join(out + [""] + reading_section(md)) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS))
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    ap.add_argument("--out", default="out/real_drives_erd", help="folder for the flexified models and the runs")
    ap.add_argument("--docs", default=str(ROOT / "docs"), help="docs folder (the page goes to results/ under it)")
    ap.add_argument("--from-json", default=None, metavar="FILE",
                    help="rewrite the page from an earlier OUT/results.json (its commit and command)")
    a = ap.parse_args()
    from fjr_mujoco.atomic import write_text
    md = Path(a.docs) / "results" / "real_drives_erd.md"
    if a.from_json:
        saved = json.loads(Path(a.from_json).read_text())
        write_text(md, page(saved["rows"], saved["commit"], saved["command"], saved["wall_s"], md))
        print(f"wrote {md}")
        return 0
    stamp = commit()
    command = "python " + " ".join(shlex.quote(x) for x in ["experiments/real_drives_erd.py", *sys.argv[1:]])
    out = Path(a.out).resolve()
    t0 = time.perf_counter()
    rows: list[dict] = []
    for name in a.robots:
        rows += robot_rows(name, a.controllers, out)
        wall = time.perf_counter() - t0
        write_text(out / "results.json", json.dumps({"commit": stamp, "command": command, "wall_s": wall,
                                                     "rows": rows}, indent=1, default=str))
        write_text(md, page(rows, stamp, command, wall, md))  # after each robot: partial pages
    print(f"wrote {md} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    from fjr_mujoco.errors import run_script
    sys.exit(run_script(main, "real_drives_erd"))
