"""The compiled loop on a motor with MuJoCo's actuator delay, against the Python loop.

What MuJoCo 4.1 does (checked on this machine): an actuator with ``delay`` and ``nsample`` keeps a history buffer
of (time, ctrl) samples; ``mj_step`` (and ``mj_step2``) appends the ctrl the control callback wrote at time t, and
the actuation stage of a later step reads the sample of t - delay (zero-order interpolation), clamps it to the
rating and stores it in ``actuator_force``. Both loops write the same ctrl and run the same MuJoCo steps, so the
plants agree to the last bit; what the compiled callback must do itself is the record: the applied torque of a
step is read from ``actuator_force`` when the callback runs in the NEXT step, before MuJoCo overwrites it
(fjr_mujoco/compiled/buffer.py, ``H_DELAYED``), and the last step's after the run.

"The same" is bit for bit here (no tolerance) for the DSC law, whose compiled form is the Python law's arithmetic
element by element (tests/test_rk4_compiled.py); PD + gravity's compiled RNEA sums in another order than
Pinocchio, so its records agree to rounding only (tests/test_fastpath.py's bound). A wrong delay (none, or one step
off) changes the applied torque by the command's change over a step, orders of magnitude above either bound.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fjr_mujoco.compiled import simulate_batch
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.run import RunSpec, build_run, plan_run
from fjr_mujoco.simulate import simulate

MODEL = "two_link_planar"  # 1 kHz control, dt 5e-4 s, rated 25 / 25 N m: the 2 ms-delayed DSC saturates
DURATION = 0.5  # [s]
TOL, RTOL = 1e-10, 1e-11  # rounding-only differences (tests/test_fastpath.py)


def _run(backend, delay, controller="dsc", **kw):
    plan = plan_run(RunSpec.from_options(model=MODEL, controller=controller, duration=DURATION,
                                         actuator_delay=delay, backend=backend, record_rate=math.inf, **kw))
    return plan, build_run(plan).simulate()


def _same(a, b, tol=0.0, rtol=0.0):
    assert a.signals.keys() == b.signals.keys()
    np.testing.assert_array_equal(a.time, b.time)
    for k in a.signals:
        np.testing.assert_allclose(a[k], b[k], rtol=rtol, atol=tol, err_msg=k)
    for k in ("peak_abs_u", "peak_abs_u_applied"):
        np.testing.assert_allclose(a.meta[k], b.meta[k], rtol=rtol, atol=tol, err_msg=k)
    for k in ("control_periods", "saturated_periods_any", "saturated_periods"):
        assert a.meta[k] == b.meta[k], k


@pytest.fixture(scope="module")
def delayed():
    """(plan, python result, compiled result) of the 2 ms-delayed default DSC."""
    plan, py = _run("python", 0.002)
    _, fast = _run("compiled", 0.002)
    return plan, py, fast


def test_compiled_delay_equals_python_bit_for_bit(delayed):
    """Every recorded signal (the applied torque included), the peaks and the saturated-period counts are equal
    with no tolerance; the case saturates (so the count is compared where it is not zero)."""
    plan, py, fast = delayed
    assert py.meta["backend"] == "python" and fast.meta["backend"] == "compiled"
    _same(py, fast)
    assert fast.meta["saturated_periods_any"] > 0
    assert np.all(np.isfinite(fast["u_applied"]))


def test_compiled_applied_torque_is_the_delayed_command(delayed):
    """The compiled record's applied torque is the command of 4 steps before (2 ms at dt 5e-4 s) clamped to the
    rating, exactly; read with the undelayed rule (the clamped command of the same step, what the callback records
    without a delay) it differs. Over the whole run the peak applied torque is the record's (every step recorded)."""
    plan, _, fast = delayed
    k = int(round(0.002 / plan.dt))
    assert k == 4
    u, ua, lim = np.asarray(fast["u"]), np.asarray(fast["u_applied"]), plan.robot.torque_limit
    np.testing.assert_array_equal(ua[k:], np.clip(u[:-k], -lim, lim))
    assert np.all(ua[:k] == 0)
    assert np.max(np.abs(ua - np.clip(u, -lim, lim))) > 1.0
    np.testing.assert_array_equal(fast.meta["peak_abs_u_applied"], np.max(np.abs(ua), axis=0))


def test_a_compiled_run_that_ignores_the_delay_is_caught(delayed):
    """The mutation: the compiled run without the delay differs from the delayed Python run far beyond the
    rounding bound (so the equality above is a statement about the delay)."""
    _, py, _ = delayed
    _, bare = _run("compiled", 0.0)
    assert np.max(np.abs(bare["q1"] - py["q1"])) > 1e3 * TOL
    assert np.max(np.abs(bare["u_applied"] - py["u_applied"])) > 1.0


def test_pd_gravity_delay_1ms_equals_python_to_rounding():
    """A model-based baseline, 1 ms delay (2 steps): the compiled record equals the Python loop's to the rounding
    of its RNEA (module docstring); the saturated counts are equal."""
    _, py = _run("python", 0.001, controller="pd_gravity")
    _, fast = _run("compiled", 0.001, controller="pd_gravity")
    assert fast.meta["backend"] == "compiled"
    _same(py, fast, TOL, RTOL)


def test_compiled_delay_under_rk4_equals_python():
    """Under RK4 (the callback holds the torque over the four stages; MuJoCo reads the delayed sample at each
    stage's time) the compiled run equals the Python loop's bit for bit too."""
    plan = plan_run(RunSpec.from_options(model=MODEL, controller="dsc", duration=0.2, actuator_delay=0.0015,
                                         record_rate=math.inf))
    out = []
    for backend in ("python", "compiled"):
        run = build_run(plan)
        robot = run.robot.with_timestep(plan.dt)
        robot.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        out.append(simulate(robot, run.controller, run.reference, duration=0.2, initial=plan.initial,
                            control_every=run.control_every, record_every=1, backend=backend))
    assert out[1].meta["backend"] == "compiled"
    _same(*out)


def test_batch_of_delayed_plants_equals_one_at_a_time(delayed):
    """A sweep steps its samples in a mujoco.batch: the delayed plant there gives the single run's record (the
    last step's applied torque settled from the batch's data)."""
    plan, _, fast = delayed
    runs = [build_run(plan), build_run(plan)]
    res = simulate_batch([r.robot for r in runs], [r.controller for r in runs], runs[0].reference,
                         duration=DURATION, initial=plan.initial, control_every=plan.control_every, record_every=1,
                         nthread=2)
    for r in res:
        _same(fast, r)


def test_delay_as_a_sweep_perturbation():
    """``"*".actuator_delay`` in a sweep spec: the sweep sizes the motors' history buffer for the spec's largest
    delay (DriveSpec.delay_buffer), each sample sets its delay on its model copy, and the samples step in one
    mujoco.batch. A fixed 2 ms on every joint gives the record of the run with --actuator-delay 0.002 exactly (the
    buffer's size does not change what MuJoCo applies); a drawn delay (0 or 2 ms a joint) differs from it where
    a joint draws 0; an unbounded distribution is refused."""
    from fjr_mujoco.sweep import SweepConfig, parse_spec, resolve
    from fjr_mujoco.sweep.runner import nominal_plan, run_samples

    run = RunSpec.from_options(model=MODEL, controller="dsc", duration=0.3)
    direct_plan = plan_run(run.with_options(actuator_delay=0.002))
    direct = build_run(direct_plan).simulate()

    def cfg(dist):
        spec = parse_spec({"parameters": {"*": {"actuator_delay": dist}}})
        return SweepConfig(run=run, spec=resolve(spec, plan_run(run).robot))

    fixed = cfg({"dist": "fixed", "value": 0.002})
    assert nominal_plan(fixed).spec.drive.delay_buffer == 0.002
    rec = run_samples(fixed, [0, 1])
    from fjr_mujoco.result import metrics
    want = metrics(direct, t_transient=direct_plan.transient)
    for r in rec:
        assert r["status"] == "ok"
        for k in ("max_abs_error", "peak_torque", "peak_torque_applied", "saturation_fraction"):
            assert r["metrics"][k] == want[k], k
    drawn = cfg({"dist": "choice", "values": [0.0, 0.002]})
    recs = run_samples(drawn, list(range(4)))
    for r in recs:
        delays = [r["values"][f"{j}.actuator_delay"] for j in direct_plan.robot.joint_names]
        same = r["metrics"]["max_abs_error"] == want["max_abs_error"]
        assert same == all(d == 0.002 for d in delays), delays
    with pytest.raises(ConfigError, match="has no largest value"):
        nominal_plan(cfg({"dist": "normal", "mean": 0.001, "std": 1e-4}))


def test_compare_and_sweep_pass_the_delay():
    """``fjr compare --actuator-delay`` reaches every pair's RunSpec (CompareConfig.actuator_delay), and
    ``fjr sweep --actuator-delay`` the sweep's run (the drive options are shared: cli/common.add_drive_options)."""
    from fjr_mujoco.cli import build_parser
    from fjr_mujoco.cli.common import run_options
    from fjr_mujoco.compare import CompareConfig, pair_spec

    cfg = CompareConfig(models=(MODEL,), controllers=("dsc", "pd_gravity"), spec=None, actuator_delay=0.002)
    for c in cfg.controllers:
        assert pair_spec(cfg, MODEL, c).drive.actuator_delay == 0.002
    p = build_parser()
    for argv in (["compare", "--models", MODEL, "--actuator-delay", "0.002"],
                 ["sweep", "spec.toml", "--model", MODEL, "--actuator-delay", "0.002"],
                 ["run", MODEL, "--actuator-delay", "0.002"]):
        assert run_options(p.parse_args(argv))["actuator_delay"] == 0.002
