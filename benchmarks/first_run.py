"""The first `fjr run MODEL --duration 1` of every controller, in an empty compile cache and again warm (run by hand).

Each controller gets a fresh, empty compile cache (FJR_CACHE_DIR in a temporary folder), so that its cold run
compiles everything it needs: the control loop (the same for every law, compiled once per code version) and the
law's entry (with the generated dynamics of a model-based law). The warm run repeats the same command in the same
cache. Wall times of the whole command (interpreter start, imports, set-up, compile, simulation, files and figure),
each the best of REPEATS for the warm run; the compile lines `fjr` prints are kept. The 1-minute load average is
written beside each row (the machine may be shared). Writes benchmarks/results/first_run.md.

    PYTHONPATH=. python benchmarks/first_run.py [--model panda_flex] [--controllers dsc,pd_gravity] [--repeats 2]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numba

from fjr_mujoco.run import CONTROLLERS

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks/results/first_run.md"


def timed_run(model: str, controller: str, cache: str, out: str) -> tuple[float, list[str], int]:
    env = dict(os.environ, FJR_CACHE_DIR=cache, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "fjr_mujoco", "run", model, "--controller", controller, "--duration", "1",
           "--out", out]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    notes = [re.sub(r" \(once per code version in [^)]*\)", "", ln.removeprefix("fjr: note: "))
             for ln in (p.stdout + p.stderr).splitlines() if re.search(r"compiled .* in |in a background process", ln)]
    return wall, notes, p.returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="panda_flex")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args()
    rows = []
    for c in a.controllers.split(","):
        with tempfile.TemporaryDirectory(prefix="fjr-first-run-") as tmp:
            cache, out = str(Path(tmp) / "cache"), str(Path(tmp) / "run")
            load = os.getloadavg()[0]
            cold, notes, rc = timed_run(a.model, c, cache, out)
            warm = min(timed_run(a.model, c, cache, out)[0] for _ in range(a.repeats))
            rows.append((c, cold, warm, rc, load, notes))
            print(f"{c}: cold {cold:.1f} s, warm {warm:.1f} s (exit {rc}, load {load:.1f}); " + "; ".join(notes),
                  flush=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    lines = [f"<!-- written by benchmarks/first_run.py at commit {commit}: `python benchmarks/first_run.py "
             f"--model {a.model} --controllers {a.controllers} --repeats {a.repeats}` -->",
             f"# First `fjr run {a.model} --duration 1`: empty compile cache, then warm", "",
             f"MuJoCo {mujoco.__version__}, numba {numba.__version__}, Python {sys.version.split()[0]}, "
             f"{os.cpu_count()} cores. Whole-command wall times; warm: best of {a.repeats}. Each controller starts "
             "from an empty cache, so its cold run includes the control loop's compile (shared by every law, once "
             "per code version; `fjr run` starts it in a background process while it sets up the run and compiles the "
             "law) and its own law's. A controller that exits 2 was refused at this rate or rating (the reason is "
             "in `fjr run`'s message).", "",
             "| controller | exit | cold [s] | warm [s] | load (1 min) | what compiled |", "|---|---|---|---|---|---|"]
    for c, cold, warm, rc, load, notes in rows:
        lines.append(f"| {c} | {rc} | {cold:.1f} | {warm:.1f} | {load:.1f} | {'; '.join(notes)} |")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {a.out}")
    return 0 if all(r[3] == 0 for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
