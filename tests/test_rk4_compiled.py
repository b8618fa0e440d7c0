"""The compiled loop under MuJoCo's RK4 integrator against the Python loop under RK4.

How the hold works (fjr_mujoco/compiled/callback_template.py, ``step``): RK4 calls the control callback at each of
its 4 stages, once inside the step's mj_forward (the sensors of the step's start, time t) and once per further
stage (time t + dt/2, t + dt/2, t + dt; MuJoCo does not recompute the sensors there). The callback runs the law,
the record and the counters at the first call only and returns at the others, so the torque and the disturbance it
wrote into ctrl and qfrc_applied are held over the four stages and the law's states advance once per control period:
what the Python loop does with mj_forward, the law, then mj_step (which integrates with ctrl and qfrc_applied as it
finds them). Each call's time is checked against the stage times MuJoCo computes; a call out of that order stops
the run with SimulationError.

What "the same" means: the two loops run the same MuJoCo RK4 steps with the same torque, so where the law's
arithmetic is the same (DSC on the single link) the records are equal to the last bit (asserted with no tolerance).
Backstepping's Python loop evaluates sympy code of the expressions the compiled law takes from CasADi's graph, and
the baselines' compiled RNEA sums in another order than Pinocchio: last-bit differences, which on these stable
tracking runs do not grow (measured over the 1 s runs below: states within 1.2e-14 for backstepping, 3.3e-15 for
feedback linearisation, 2.8e-17 for PD + gravity; every other signal within 7.2e-12, backstepping's). They are
held to tests/test_fastpath.py's bound, 1e-10 absolute plus 1e-11 relative, which a wrong hold misses by orders of
magnitude (test_a_law_run_at_every_stage_is_caught).

Runs: 1 s on the single link at its own dt = 1 ms (1000 RK4 steps); the first test compiles the DSC callback (numba,
10-40 s on a cold cache), the backstepping and baseline tests their own.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from _models import IDEAL_DRIVE  # noqa: E402  (claims at the ideal drive: tests/_models.py)

import fjr_mujoco.compiled.loop as compiled_loop
from fjr_mujoco.compiled.buffer import H_DT, H_STAGES
from fjr_mujoco.controllers import DSCController
from fjr_mujoco.errors import SimulationError
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.run import RunSpec, build_run, plan_run
from fjr_mujoco.simulate import simulate

DURATION = 1.0  # [s]
TOL, RTOL = 1e-10, 1e-11  # where the law's arithmetic differs in rounding only (module docstring)


def rk4(robot):
    """A copy of ``robot`` integrated by MuJoCo's RK4 at the same dt."""
    r = robot.with_timestep(float(robot.model.opt.timestep))
    r.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    return r


def assert_same(a, b, tol=0.0, rtol=0.0):
    """Two Results: same rows and time stamps, every signal within tol (+ rtol relative; 0: bit for bit), same peak
    torque, warnings, divergence."""
    assert a.signals.keys() == b.signals.keys()
    np.testing.assert_array_equal(a.time, b.time)
    for k in a.signals:
        np.testing.assert_allclose(a[k], b[k], rtol=rtol, atol=tol, err_msg=k)
    np.testing.assert_allclose(a.meta["peak_abs_u"], b.meta["peak_abs_u"], rtol=rtol, atol=tol)
    assert a.meta["mujoco_warnings"] == b.meta["mujoco_warnings"]
    assert a.meta["integrator"] == b.meta["integrator"] == "RK4"
    assert (a.divergence is None) == (b.divergence is None)


def both(robot, make, ref, **kw):
    return (simulate(robot, make(), ref, backend="python", **kw),
            simulate(robot, make(), ref, backend="compiled", **kw))


@pytest.fixture(scope="module")
def single():
    return rk4(paper_case("a").robot)


def _dsc():
    return DSCController(1, paper_bounds("a"))


def test_dsc_single_link_rk4_is_the_python_loop_bit_for_bit(single):
    a, b = both(single, _dsc, Sinusoid(1), duration=DURATION)
    assert not a.diverged and a.time.size == 1000 and b.meta["backend"] == "compiled"
    assert_same(a, b)


def test_dsc_rk4_hold_over_two_steps_with_the_case_b_disturbance():
    """Control every 2 steps (the torque held over 8 stages) and the paper's case-b disturbance in qfrc_applied
    (written at the period's first call, held over the stages as the Python loop's): bit for bit."""
    pc = paper_case("b")
    a, b = both(rk4(pc.robot), lambda: DSCController(1, paper_bounds("b")), Sinusoid(1), duration=DURATION,
                control_every=2, disturbance=pc.disturbance)
    assert not a.diverged and a.meta["control_every"] == 2
    assert_same(a, b)


def test_backstepping_single_link_rk4_matches_python(single):
    from fjr_mujoco.controllers.backstepping import BacksteppingController, BacksteppingGains, paper_case_constants
    ref = Sinusoid(1)

    def make():
        return BacksteppingController(1, paper_bounds("a"), paper_case_constants("a"),
                                      BacksteppingGains.tracking_single_link(), reference=ref)

    a, b = both(single, make, ref, duration=DURATION)
    assert not a.diverged
    assert_same(a, b, TOL, RTOL)


@pytest.mark.parametrize("controller", ["feedback_linearization", "pd_gravity"])
def test_baseline_single_link_rk4_matches_python(controller):
    run = build_run(plan_run(RunSpec.from_options("single_link", controller=controller, duration=DURATION,
                                                  **IDEAL_DRIVE)))
    kw = dict(duration=DURATION, initial=run.plan.initial, control_every=run.control_every,
              record_every=run.plan.record_every)
    robot = rk4(run.robot)
    a = simulate(robot, build_run(run.plan).controller, run.reference, backend="python", **kw)
    b = simulate(robot, build_run(run.plan).controller, run.reference, backend="compiled", **kw)
    assert not a.diverged and b.meta["backend"] == "compiled"
    assert_same(a, b, TOL, RTOL)


def _patched_buffer(monkeypatch, edit):
    real = compiled_loop.make_buffer

    def patched(*args, **kw):
        sb = real(*args, **kw)
        edit(sb.buf)
        return sb

    monkeypatch.setattr(compiled_loop, "make_buffer", patched)


def test_a_law_run_at_every_stage_is_caught(single, monkeypatch):
    """The comparison fails on a wrong hold: the callback told that a step has one call (the Euler family's
    count, what removing the RK4 refusal alone would give) runs the law at each of RK4's 4 stages (the sensors of
    the step's start, the stage's time) and advances its states 4 control periods per step. Besides the time
    stamps (its rows come at the stage times), the rotor angle at the last time both records hold (25 ms: the
    wrong run fills its 101 rows 4 times as fast) differs from the Python loop's by far more than TOL (measured:
    5.0e-4 rad; x3bar 3.4e-3)."""
    _patched_buffer(monkeypatch, lambda buf: buf.__setitem__(H_STAGES, 1))
    a, b = both(single, _dsc, Sinusoid(1), duration=0.1)
    with pytest.raises(AssertionError):
        assert_same(a, b, TOL, RTOL)
    ts = np.intersect1d(a.time, b.time)[-1]
    ia, ib = np.nonzero(a.time == ts)[0][-1], np.nonzero(b.time == ts)[0][-1]
    assert ts > 0.02 and abs(b["q2"][ib, 0] - a["q2"][ia, 0]) > 1e4 * TOL


def test_a_call_out_of_stage_order_stops_the_run(single, monkeypatch):
    """A stage time that is not MuJoCo's (here: the callback told dt is twice the model's) stops the run with a
    SimulationError naming the stage order, instead of holding a torque over the wrong stages."""
    _patched_buffer(monkeypatch, lambda buf: buf.__setitem__(H_DT, 2 * buf[H_DT]))
    with pytest.raises(SimulationError, match="out of the RK4 integrator's stage order in the step from t = 0 s"):
        simulate(single, _dsc(), Sinusoid(1), duration=0.01, backend="compiled")


def test_rk4_batch_equals_lone_runs(single):
    """simulate_batch under RK4 (each member's buffer counts its own stages): bit for bit the lone runs."""
    from fjr_mujoco.compiled.batch import simulate_batch
    from fjr_mujoco.perturb import apply_changes
    plants = [rk4(apply_changes(paper_case("a").robot, {"joint1.stiffness": k})) for k in (4.0, 6.0)]
    rs = simulate_batch(plants, [_dsc() for _ in plants], Sinusoid(1), duration=0.5, nthread=2)
    for p, r in zip(plants, rs, strict=True):
        lone = simulate(p, _dsc(), Sinusoid(1), duration=0.5, backend="compiled")
        for k in lone.signals:
            np.testing.assert_array_equal(r[k], lone[k], err_msg=k)
    assert not np.array_equal(rs[0]["q1"], rs[1]["q1"])

