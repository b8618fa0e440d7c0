"""The table of docs/results/actuator_delay.md: panda_flex's default DSC and PD + gravity under MuJoCo's actuator
delay (0, 1 and 2 ms), on the compiled loop and on the Python loop, with each run's wall time.

    python tools/delay_table.py [--duration 4] [--out docs/results/actuator_delay.md]

Every run is built by the run builder as ``fjr run panda_flex --controller C --actuator-delay D --duration 4
--backend B`` builds it; the metrics are :func:`fjr_mujoco.result.metrics` of the run (window t >= the plan's
transient). The wall time is that of ``Run.simulate`` alone (the plan, the bound design and the compile are done
before: a 10 ms compiled run of each law loads its kernel first). The two loops' records are compared: bit for
bit is the claim of tests/test_delay_compiled.py.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODEL = "panda_flex"
CONTROLLERS = ("dsc", "pd_gravity")
DELAYS = (0.0, 0.001, 0.002)  # [s]


def _load() -> str:
    return " / ".join(f"{v:.2f}" for v in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "actuator_delay.md"))
    a = ap.parse_args()
    from fjr_mujoco.result import metrics
    from fjr_mujoco.run import RunSpec, build_run, plan_run

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()  # at the start: the code the runs import
    load0 = _load()
    rows = []
    for c in CONTROLLERS:
        warm = plan_run(RunSpec.from_options(model=MODEL, controller=c, duration=0.01, backend="compiled"))
        build_run(warm).simulate()
        for delay in DELAYS:
            res = {}
            for backend in ("compiled", "python"):
                plan = plan_run(RunSpec.from_options(model=MODEL, controller=c, duration=a.duration,
                                                     actuator_delay=delay, backend=backend))
                run = build_run(plan)
                t0 = time.perf_counter()
                r = run.simulate()
                res[backend] = (r, time.perf_counter() - t0, plan)
            rc, wc, plan = res["compiled"]
            rp, wp, _ = res["python"]
            m = metrics(rc, t_transient=plan.transient)
            same = all(np.array_equal(rc[k], rp[k], equal_nan=True) for k in rc.signals)
            diff = max(float(np.nanmax(np.abs(np.asarray(rc[k]) - np.asarray(rp[k])))) for k in rc.signals)
            rows.append(dict(controller=c, delay=delay, err=m["max_abs_error"], peak=m["peak_torque"],
                             applied=m["peak_torque_applied"], sat=m["saturation_fraction"],
                             diverged=rc.divergence, wc=wc, wp=wp, same=same, diff=diff, dt=plan.dt,
                             period=plan.control_period, transient=plan.transient))
            print(rows[-1], flush=True)
    load1 = _load()
    r0 = rows[0]
    lines = [
        f"<!-- written by `python tools/delay_table.py --duration {a.duration:g}` at commit {commit}"
        + (" (plus uncommitted changes)" if dirty else "") + " -->",
        "# Actuator delay on the compiled loop (issue 22)",
        "",
        f"`fjr run {MODEL} --controller C --actuator-delay D --duration {a.duration:g} --backend B`: MuJoCo's actuator "
        "delay (every motor applies its command D late; history buffer, zero-order interpolation), the defaults "
        f"otherwise (Franka's 1 kHz, 87 / 12 N m, dt = {r0['dt']:g} s, from the reference). Metrics over "
        f"t >= {r0['transient']:g} s. Wall time: `Run.simulate` alone, on this machine's 2 cores shared with other "
        f"work (load average 1 / 5 / 15 min: {load0} at the start, {load1} at the end).",
        "",
        "| controller | delay [ms] | max \\|z1\\| [rad] | peak commanded \\|u\\| [N m] | peak applied \\|u\\| [N m] | "
        "saturated periods | diverged | compiled [s] | Python loop [s] | Python / compiled | records |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        dv = "no" if r["diverged"] is None else f"at t = {r['diverged']['time']:.3g} s"
        rec = "bit for bit" if r["same"] else f"differ by {r['diff']:.2g}"
        lines.append(f"| {r['controller']} | {1e3 * r['delay']:g} | {r['err']:.3g} | {r['peak']:.3g} | "
                     f"{r['applied']:.3g} | {100 * r['sat']:.3g} % | {dv} | {r['wc']:.2f} | {r['wp']:.1f} | "
                     f"{r['wp'] / r['wc']:.0f} | {rec} |")
    lines += ["", "Records: every recorded signal of the compiled run against the Python loop's (`u_applied` "
              "included): PD + gravity's compiled RNEA sums in another order than Pinocchio, so its records differ at "
              "rounding level where the loop is well damped (tests/test_delay_compiled.py); where the delayed loop "
              "sits at the rating in nearly every period those last-bit differences grow along the trajectory, "
              "and the largest difference is then of the order of the signals themselves (no bound is claimed "
              "there).", ""]
    Path(a.out).write_text("\n".join(lines))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
