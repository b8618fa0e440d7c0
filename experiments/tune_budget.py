"""What one ``fjr tune`` costs and what it reaches (issue 23): two measurements, written to docs/results/tune_budget.md.

1. ``fjr tune two_link_paper --controller pd_gravity --budget 200`` (the default 3 s runs, TPE, seed 0): the
   wall time on this machine (target <= 5 min on 2 cores) and the best objective against the defaults.
2. ``fjr tune single_link --controller feedback_linearization --budget 60`` on the exact nominal model (the
   controller's model is the plant's): the tuned max |z1| after the transient (target <= 1e-4 rad), and the same
   gains rerun for 20 s through ``fjr run --gains-file`` (window t >= 5 s).

    PYTHONPATH=. python experiments/tune_budget.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "tune_budget.md"
CASES = (("two_link_paper", "pd_gravity", 200), ("single_link", "feedback_linearization", 60))
CHECK_DURATION = 20.0  # [s] the rerun of the tuned gains


def main() -> int:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for model, ctrl, budget in CASES:
            out = Path(d) / f"{model}_{ctrl}.json"
            cmd = ["tune", model, "--controller", ctrl, "--budget", str(budget), "--out", str(out)]
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "fjr_mujoco.cli", *cmd], cwd=ROOT, env=env, check=True,
                           capture_output=True)
            wall = time.perf_counter() - t0
            rec = json.loads(out.read_text())
            run_dir = Path(d) / f"run_{model}"
            subprocess.run([sys.executable, "-m", "fjr_mujoco.cli", "run", model, "--controller", ctrl,
                            "--gains-file", str(out), "--duration", str(CHECK_DURATION), "--out", str(run_dir)],
                           cwd=ROOT, env=env, check=True, capture_output=True)
            met = json.loads((run_dir / "metrics.json").read_text())
            space = ", ".join(f"{p['name']} in [{p['low']:.4g}, {p['high']:.4g}]" for p in rec["search_space"])
            rows.append((f"`fjr {' '.join(cmd[:-2])}`", wall, rec, met, space))
    lines = ["# fjr tune: cost and reach of one study", "",
             "Written by `PYTHONPATH=. python experiments/tune_budget.py` (2-core machine shared with other jobs; "
             "each trial is one 3 s run at the model's dt = 1 ms, window t >= 0.75 s).", "",
             f"Objective: {rows[0][2]['objective']}.", "",
             "| command | wall [s] (the whole command) | complete trials | search space | best value [rad] | the "
             f"defaults' value [rad] | best gains | rerun {CHECK_DURATION:g} s, max abs z1 t >= 5 s [rad] |",
             "|---|---|---|---|---|---|---|---|"]
    for cmd, wall, rec, met, space in rows:
        g = ", ".join(f"{k} = {v:.4g}" for k, v in rec["gains"].items())
        lines.append(f"| {cmd} | {wall:.1f} | {rec['trials']['complete']} | {space} | {rec['value']:.4g} | "
                     f"{rec['default_value']:.4g} | {g} | {met['max_abs_error']:.4g} |")
    lines += ["", "'The defaults' value' is the first trial: the default gains, a per-joint default (pd_gravity's kd) "
              "as the geometric mean over the joints (the search space has one number per gain).",
              "", "A best gain at the edge of its range (x * 10 of the default) says the range, not the budget, "
              "binds: give a wider --spread to search further.", ""]
    OUT.write_text("\n".join(lines))
    print("\n".join(lines))
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
