"""Complexity and performance of the backstepping (Theorem 1) and DSC (Theorem 2) controllers.

For the paper's single-link cases (and any multi-link model under models/, bounds designed as `fjr run` does):
tracking (max and RMS |z1| over t >= T_TRANSIENT), peak/RMS torque, theta-hat, the controller's compute time
per step (perf_counter around compute) and, for backstepping, the operation count of its generated expressions
(sympy count_ops, before and after CSE, from tools/gen_backstepping.py) as n grows.

Every run is a RunSpec (paper case or model, gains and gain overrides, the law every physics step, the Python loop:
the timer is Python) built by fjr_mujoco.run, the timer put around the controller by build_run(wrap=Timed); the
multi-link runs keep the model's own step even where check_timestep would lower it (allow_large_dt), as before.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from fjr_mujoco.controllers import _bs_generated as gen
from fjr_mujoco.controllers.backstepping import BacksteppingGains
from fjr_mujoco.errors import run_script
from fjr_mujoco.result import metrics, write_json
from fjr_mujoco.run import ReferenceSpec, RunSpec, build_run

DURATION = 20.0  # s
T_TRANSIENT = 5.0  # s
TUNED_DURATION = 4.0  # s, multi-link runs with the tuning rule (dt ~ 2e-5 s); metrics over t >= 2 s


class Timed:
    """Wraps a controller; accumulates the wall time spent in compute()."""

    def __init__(self, c):
        self.c, self.n, self.total, self.calls = c, c.n, 0.0, 0
        self.reference_order = c.reference_order  # the derivatives of q_d the law needs (backstepping: 3)

    def reset(self, *a):
        self.c.reset(*a)

    def compute(self, *a):
        t0 = time.perf_counter()
        out = self.c.compute(*a)
        self.total += time.perf_counter() - t0
        self.calls += 1
        return out

    def advance(self, dt):
        self.c.advance(dt)

    def describe(self):
        return self.c.describe()


def run(case: str, name: str, nu: float, *, tracking: bool = False) -> dict:
    """A single-link case; ``tracking`` uses BacksteppingGains.tracking_single_link() (c3 = 30, c4 = 500)."""
    gain: tuple = ()
    if name != "dsc":
        g = BacksteppingGains.tracking_single_link() if tracking else BacksteppingGains(nu=nu)
        gain, nu = tuple(asdict(g).items()), g.nu
    spec = RunSpec.from_options("single_link", controller="dsc" if name == "dsc" else "backstepping", case=case,
                                duration=DURATION, initial="reference", bounds="printed", gains="printed", gain=gain,
                                backend="python")
    name = "backstepping (tracking gains)" if tracking else name
    run_ = build_run(spec, wrap=Timed)
    tc = run_.controller
    r = run_.simulate()
    m = metrics(r, t_transient=T_TRANSIENT)
    return {"case": case, "controller": name, "nu": nu if not name.startswith("dsc") else None,
            "max_abs_error": m["max_abs_error"], "rms_error": m["rms_error"], "peak_torque": m["peak_torque"],
            "rms_torque": m["rms_torque"], "theta_hat_final": m["theta_hat_final"], "diverged": m["diverged"],
            "t_end": m["t_end"], "compute_us": 1e6 * tc.total / max(tc.calls, 1)}


def run_model(model: str, name: str, nu: float, duration: float = DURATION, *, suggested: bool = False) -> dict:
    """A multi-link model under models/, bounds from fjr_mujoco.design.design_bounds, paper gains (or, for the
    DSC with ``suggested``, fjr_mujoco.tuning's rule with the time step it needs and initial="consistent")."""
    from fjr_mujoco.robot import load_robot
    n = load_robot(model).n
    suggested = suggested and name == "dsc"
    spec = RunSpec.from_options(
        model, controller=name, duration=duration, initial="consistent" if suggested else "reference",
        gains="suggested" if suggested else "printed", gain=() if name == "dsc" else (("nu", float(nu)),),
        reference=ReferenceSpec(offset=(0.0,) * n), control_rate=math.inf, allow_large_dt=True, backend="python")
    name = "dsc (suggested gains)" if suggested else name
    run_ = build_run(spec, wrap=Timed)
    tc = run_.controller
    r = run_.simulate()
    m = metrics(r, t_transient=min(T_TRANSIENT, duration / 2))
    return {"case": model, "controller": name, "nu": nu if not name.startswith("dsc") else None,
            "max_abs_error": m["max_abs_error"], "rms_error": m["rms_error"], "peak_torque": m["peak_torque"],
            "rms_torque": m["rms_torque"], "theta_hat_final": m["theta_hat_final"], "diverged": m["diverged"],
            "t_end": m["t_end"], "compute_us": 1e6 * tc.total / max(tc.calls, 1)}


def compute_time_vs_n(reps: int = 2000) -> dict:
    """Per-call time of the backstepping law (CasADi's pieces) at a random point, n = 1, 2, 3 (the sizes the sympy
    oracle's operation counts cover)."""
    from fjr_mujoco.bounds import paper_single_link_bounds
    from fjr_mujoco.controllers.backstepping import BacksteppingBounds, BacksteppingLaw
    from fjr_mujoco.controllers.base import Measurement
    out = {}
    rng = np.random.default_rng(0)
    for n in sorted(gen.FUNCTIONS):
        law = BacksteppingLaw(n, paper_single_link_bounds(), BacksteppingBounds(b2=1.0), BacksteppingGains())
        meas = Measurement(*(rng.uniform(-0.5, 0.5, n) for _ in range(4)))
        r = tuple(rng.uniform(-0.5, 0.5, n) for _ in range(4))
        t0 = time.perf_counter()
        for _ in range(reps):
            law.evaluate(meas, r, 0.2)
        out[n] = 1e6 * (time.perf_counter() - t0) / reps
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="out/controller_complexity")
    a = ap.parse_args()
    rows = []
    for case in ("a", "b"):
        rows.append(run(case, "dsc", 0.0))
        for nu in (1.0, 1e2, 1e4):
            rows.append(run(case, "backstepping", nu))
        rows.append(run(case, "backstepping", 0.0, tracking=True))
    rows.append(run_model("two_link_planar", "dsc", 0.0, duration=TUNED_DURATION, suggested=True))
    for model in ("two_link_planar", "three_link"):
        rows.append(run_model(model, "dsc", 0.0))
        for nu in (1.0, 1e4):
            rows.append(run_model(model, "backstepping", nu))
    ops = {n: gen.META[n]["ops"] for n in sorted(gen.FUNCTIONS)}
    times = compute_time_vs_n()
    out = Path(a.out)
    write_json(out / "results.json", {"runs": rows, "ops_vs_n": ops, "compute_us_vs_n": times,
                                      "duration_s": DURATION, "t_transient_s": T_TRANSIENT})
    lines = ["| case | controller | nu | max abs z1 [rad] | RMS z1 [rad] | peak u [N m] | RMS u [N m] | theta-hat end "
             "| diverged (t_end s) | compute [us/step] |", "|" + "---|" * 10]
    for r in rows:
        lines.append(f"| {r['case']} | {r['controller']} | {r['nu'] if r['nu'] is not None else '-'} | "
                     f"{r['max_abs_error']:.4g} | {r['rms_error']:.4g} | {r['peak_torque']:.3g} | "
                     f"{r['rms_torque']:.3g} | {r['theta_hat_final']:.4g} | {r['diverged']} ({r['t_end']:.3f}) | "
                     f"{r['compute_us']:.1f} |")
    lines += ["", "| n | ops x3* | ops x4* | ops dx4*/dth | ops A3 | ops dx4*/dx2 | ops all (raw) | ops all (CSE) "
              "| CSE temporaries | sympy time [s] | law eval [us] |", "|" + "---|" * 11]
    for n, o in ops.items():
        lines.append(f"| {n} | {o['x3s']} | {o['x4s']} | {o['dx4s_dth']} | {o['A3']} | {o['J4_x2']} | "
                     f"{o['all_raw']} | {o['all_cse']} | {o['cse_temporaries']} | {o['generation_s']} | "
                     f"{times[n]:.1f} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(run_script(main, "controller_complexity"))
