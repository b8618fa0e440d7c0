"""Wall time per physics step of the Python closed loop (MuJoCo step + DSC law + record + divergence test), per model.

For every shipped model: the run `fjr run MODEL --initial consistent` builds (fjr_mujoco.run: the DSC law with
the tuning rule's gains at the rule's time step on the arms, the printed gains on the single link), for STEPS
steps; once with a full record and once with record_every = 100. Also the bare mj_step1 + mj_step2 cost of the
same model. Writes
benchmarks/results/step_cost.md. These numbers back the estimates printed by `fjr run` (--max-steps) and the
wall times quoted in the experiment docstrings; nothing here is asserted in the tests.

    PYTHONPATH=. python benchmarks/step_cost.py [--steps 20000]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from dataclasses import replace
from pathlib import Path

import mujoco

from fjr_mujoco.robot import MODELS_DIR
from fjr_mujoco.run import RunSpec, build_run, plan_run

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks/results/step_cost.md"


def bare_step_us(robot, steps: int) -> float:
    m = robot.model
    d = mujoco.MjData(m)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step1(m, d)
        mujoco.mj_step2(m, d)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="physics steps per measurement (default 20000)")
    a = ap.parse_args()
    rows = []
    for scene in sorted(MODELS_DIR.glob("*/scene.xml")):
        name = scene.parent.name
        # the defaults of `fjr run`: the rule's gains and time step on arms, the printed gains on the single link
        # the Python loop (the readable reference; benchmarks/fast_path.py measures the compiled one)
        plan = plan_run(RunSpec.from_options(name, duration=1.0, initial="consistent", max_steps=math.inf,
                                             backend="python"))
        plan = plan_run(replace(plan.spec, duration=a.steps * plan.dt))
        cost = {}
        for every in (1, 100):
            run = build_run(replace(plan, record_every=every))
            t0 = time.perf_counter()
            r = run.simulate()
            cost[every] = (time.perf_counter() - t0) / a.steps * 1e6
            assert not r.diverged, name
        rows.append((name, plan.robot.n, plan.dt, bare_step_us(plan.robot, a.steps), cost[1], cost[100]))
        print(f"{name}: {rows[-1][3]:.1f} / {cost[1]:.1f} / {cost[100]:.1f} us per step", flush=True)
    lines = ["# Wall time per physics step (benchmarks/step_cost.py)", "",
             f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, MuJoCo {mujoco.__version__}; {a.steps} steps each (includes the "
             "consistent-initial-state solve, small at this step count).", "",
             "| model | n | dt [s] | mj_step1 + mj_step2 [us] | closed loop, full record [us] | "
             "closed loop, record_every 100 [us] |", "|---|---|---|---|---|---|"]
    lines += [f"| {nm} | {n} | {dt:.3g} | {b:.1f} | {c1:.1f} | {c100:.1f} |" for nm, n, dt, b, c1, c100 in rows]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
