"""The MuJoCo DSC loop on two_link_paper converges to the independent continuous-time reference (ode_arm) as the
step shrinks, and the same check fails for the reference with a mutated law.

The runs go through the run builder (plan_run / build_run, the arm's default DSC variant feedforward_scaled with
its rule's gains, initial state "reference") on the Python loop, 0.5 s at dt = 1e-3, 5e-4, 2.5e-4 s (the control
period shrinking with the step, :meth:`RunPlan.at_dt`), recorded at 1 kHz so every run has the same sample times.
Measured (2-core machine): max |q1 - q1_ode| = 9.56e-5, 4.96e-5, 2.52e-5 rad (ratios 1.93, 1.97: first order);
the Richardson extrapolation 2 q1(dt/2) - q1(dt) from the two finest runs is 1.7e-6 rad from the ODE. With c1 10 %
high in the ODE the errors grow (7.1e-5, 1.05e-4, 1.28e-4); with tau3 50 % high they still shrink (1.05e-4,
5.8e-5, 3.4e-5: the filter's time constant is a small effect on q1 over 0.5 s) but the extrapolation stalls at
1.3e-5 rad, 0.37 of the finest error instead of 0.07.
"""

import numpy as np
import pytest
from _models import IDEAL_DRIVE  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco.ode_arm import from_plan, integrate
from fjr_mujoco.run import RunSpec, build_run, plan_run

DTS = (1e-3, 5e-4, 2.5e-4)  # [s]
HORIZON = 0.5  # [s]
MIN_RATIO = 1.6  # error(dt) / error(dt/2) of a first-order method (2 in the limit)
MAX_EXTRAPOLATED = 0.15  # Richardson-extrapolated error / error at the finest step


@pytest.fixture(scope="module")
def runs():
    plan = plan_run(RunSpec.from_options(**IDEAL_DRIVE, model="two_link_paper", duration=HORIZON, backend="python",
                                         record_rate=1000.0))
    assert plan.dsc_options.law == "feedforward_scaled" and plan.initial == "reference"
    out = {dt: build_run(plan.at_dt(dt)).simulate() for dt in DTS}
    times = out[DTS[0]].time
    for r in out.values():
        assert not r.diverged and np.array_equal(np.round(r.time, 9), np.round(times, 9))
    return plan, out


def verdict(runs, ode) -> dict:
    """Errors [rad] of each run against the ODE, their ratios, the extrapolated error, and the check's outcome."""
    err = [float(np.max(np.abs(runs[dt]["q1"] - ode.q1))) for dt in DTS]
    ratios = [err[i] / err[i + 1] for i in range(len(err) - 1)]
    extrapolated = float(np.max(np.abs(2 * runs[DTS[-1]]["q1"] - runs[DTS[-2]]["q1"] - ode.q1)))
    ok = min(ratios) >= MIN_RATIO and extrapolated <= MAX_EXTRAPOLATED * err[-1]
    return {"errors": err, "ratios": ratios, "extrapolated": extrapolated, "converges": ok}


def _x0(r):
    return r["q1"][0], r["dq1"][0], r["q2"][0], r["dq2"][0]


def test_mujoco_loop_converges_to_the_ode_first_order(runs):
    plan, rr = runs
    r = rr[DTS[0]]
    ode = integrate(from_plan(plan), _x0(r), r.time)
    v = verdict(rr, ode)
    assert v["converges"], v
    assert v["errors"][0] < 2e-4  # measured 9.6e-5 rad at 1 ms
    assert all(1.6 < q < 2.4 for q in v["ratios"]), v  # first order


@pytest.mark.parametrize("gain, factor", [("c1", 1.1), ("tau3", 1.5)])
def test_the_check_fails_on_a_mutated_law(runs, gain, factor):
    plan, rr = runs
    r = rr[DTS[0]]
    loop = from_plan(plan)
    ode = integrate(loop.with_gains(**{gain: loop.g[gain] * factor}), _x0(r), r.time)
    v = verdict(rr, ode)
    assert not v["converges"], v
