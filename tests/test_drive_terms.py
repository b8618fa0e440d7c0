"""The DSC variants' real-drive elements (issue 22 part 4; docs/theory/derivations.md, "Real-drive elements"):
the spring-torque feed-forward, the per-joint deflection estimate b-hat, adaptation held while the command is at
the rating, and the nominal gravity feed-forward. Each element is checked as an identity of the law, along a
closed-loop trajectory, in both loops, and shown to fail on a mutated law.

All runs are at a 1 kHz control rate (the arms' default, a 1 ms period) on two_link_planar (dt 1e-4 s, 10 physics
steps a period) unless said otherwise; durations are short (0.3-2 s).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fjr_mujoco.controllers import DSCController, DSCOptions
from fjr_mujoco.controllers.base import Measurement
from fjr_mujoco.controllers.nominal import NominalModel
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.run import RunSpec, build_run, plan_run
from fjr_mujoco.simulate import simulate
from fjr_mujoco.stepping import Disturbance, TorqueTerms

MODEL = "two_link_planar"


def _plan(**kw):
    kw.setdefault("duration", 0.3)
    return plan_run(RunSpec.from_options(model=MODEL, controller="dsc", **kw))


def _state(n, seed=0):
    rng = np.random.default_rng(seed)
    return Measurement(*(rng.uniform(-0.5, 0.5, n) for _ in range(4)))


def test_default_on_a_real_drive_and_off_on_the_ideal_one():
    """The run builder's default: spring_bias on the arms' real drive (1 kHz, rated), with the model's K and
    rating in the options and gamma_b = kappa_b / (c1 + 1); none on the ideal drive (every step, no rating), where
    the earlier results were measured; the element set is stated in the notes with what the law reads."""
    plan = _plan()
    o = plan.dsc_options
    assert o.spring_feedforward == tuple(plan.robot.stiffness)
    assert o.saturation_freeze == tuple(plan.robot.torque_limit)
    assert o.bias_gain == pytest.approx(plan.spec.dsc.kappa_b / (plan.gains.c1 + 1), rel=1e-15)  # kappa_b in force
    assert any("drive terms: spring_bias" in n and "Law reads: K" in n for n in plan.notes)
    ideal = _plan(control_rate=math.inf, torque_limit="none")
    assert not ideal.dsc_options.adds_drive_terms
    off = _plan(drive_terms="none")
    assert not off.dsc_options.adds_drive_terms and off.dsc_options.law == o.law


@pytest.mark.parametrize("bad, msg", [
    (dict(drive_terms="magic"), "drive terms 'magic'"),
    (dict(bias_rate=-1.0), "bias_rate"),
    (dict(link_bandwidth=0.0), "link_bandwidth"),
])
def test_bad_drive_settings_are_refused(bad, msg):
    with pytest.raises(ConfigError, match=msg):
        RunSpec.from_options(model=MODEL, **bad)


def test_drive_terms_refused_where_they_do_not_apply():
    with pytest.raises(ConfigError, match="apply to the derived DSC variants"):
        plan_run(RunSpec.from_options(model=MODEL, controller="pd_gravity", drive_terms="spring_bias", duration=0.1))
    for bad in (dict(spring_feedforward=(-1.0,)), dict(bias_gain=-0.1), dict(bias_leakage=1.0),
                dict(saturation_freeze=(0.0,)), dict(gravity_feedforward=1)):
        with pytest.raises(GainError):
            DSCOptions(**bad)


def test_spring_feedforward_is_the_spring_torque_in_u():
    """Identity of the law: at any state, u with the element minus u without it is K^ (x3 - x1), to rounding
    (1e-12 relative: one addition of numbers of the size of u). A law that adds K^ (x1 - x3) (the sign of the
    paper's spring term) fails by 2 |K^ (x3 - x1)|."""
    plan = _plan()
    n = plan.robot.n
    K = tuple(plan.robot.stiffness)
    base = replace(plan.dsc_options, spring_feedforward=None, bias_gain=0.0, bias_bound=None, saturation_freeze=None)

    def du(options, cls=DSCController):
        outs = []
        for o in (base, options):
            c = cls(n, plan.bounds, plan.gains, o)
            m = _state(n)
            ref = plan.reference(0.1)
            c.reset(0.0, m, ref)
            outs.append(c.compute(0.0, m, ref).u)
        return outs[1] - outs[0], m

    d, m = du(replace(base, spring_feedforward=K))
    want = np.asarray(K) * (m.q2 - m.q1)
    np.testing.assert_allclose(d, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))

    class Flipped(DSCController):  # the mutated law
        def compute(self, t, meas, ref):
            out = super().compute(t, meas, ref)
            if self._k_spring is None:
                return out
            return out._replace(u=out.u - 2 * self._k_spring * (meas.q2 - meas.q1))

    d_bad, _ = du(replace(base, spring_feedforward=K), Flipped)
    assert np.max(np.abs(d_bad - want)) > 1.0 * np.max(np.abs(want))


def _disturbed_runs(bias: bool, mutate: bool = False, duration: float = 2.0):
    """two_link_planar, 1 kHz, rated, a constant 0.3 N m load torque on each link (a payload's gravity the
    bounds do not know), from the reference; the bias element on or off (or with the wrong sign)."""
    plan = _plan(duration=duration, backend="python")
    o = plan.dsc_options if bias else replace(plan.dsc_options, bias_gain=0.0, bias_bound=None)
    c = DSCController(plan.robot.n, plan.bounds, plan.gains, o)
    if mutate:
        c._gamma_b = -c._gamma_b  # b-hat' = +gamma_b z2: the wrong sign
    z = np.zeros(plan.robot.n)
    load = TorqueTerms(a=z, c=np.full(plan.robot.n, 0.3), s=z, w=z, ph=z)
    dist = Disturbance(f1=load, description="constant link load 0.3 N m")
    r = simulate(plan.robot, c, plan.reference, duration=duration, control_every=plan.control_every,
                 disturbance=dist, backend="python")
    late = r.time >= 1.0
    z1 = np.asarray(r["z1"])[late]
    return r, float(np.max(np.abs(z1))) if z1.size else math.inf


def test_deflection_estimate_removes_a_constant_load():
    """Along a closed-loop trajectory at a 1 ms period: under a constant link load the estimate b-hat settles at
    the deflection the load needs, and max |z1| over t in [1, 2] s falls at least 2 times against the law without
    it (measured: 6.0e-3 against 1.9e-2 rad, a factor 3.2; 2 leaves margin for a CPU's rounding and is far from
    1, what an element that does nothing gives). With the wrong sign of the update (b-hat' = +gamma_b z2) the
    error is larger than without the element, or the run diverges. (With a 1 N m load neither law holds the link
    at this rate and rating: 1.5 rad, measured.)"""
    r_on, e_on = _disturbed_runs(True)
    r_off, e_off = _disturbed_runs(False)
    assert r_on.divergence is None and r_off.divergence is None
    assert e_on < e_off / 2
    r_bad, e_bad = _disturbed_runs(True, mutate=True)
    assert r_bad.divergence is not None or e_bad > e_off


def test_adaptation_is_held_while_the_command_is_at_the_rating():
    """From rest without the soft start (a start-up that reaches the rating), theta-hat and b-hat do not change
    over a period whose command reached the rating (the row is flagged adaptation_frozen) and do change over most
    other periods; a law that keeps adapting (the freeze off) changes them in the flagged periods."""
    plan = plan_run(RunSpec.from_options(model="three_link", controller="dsc", duration=0.3, initial="rest", blend=0.0,
                            record_rate=1000.0, backend="python"))  # no soft start: 29 % of the periods rated
    r = build_run(plan).simulate()
    frozen = np.asarray(r["adaptation_frozen"]) > 0.5
    assert 0 < frozen.sum() < frozen.size - 1
    th, b = np.asarray(r["theta_hat"]), np.asarray(r["bias_hat"])
    held = frozen[:-1]
    assert np.all(th[1:][held] == th[:-1][held]) and np.all(b[1:][held] == b[:-1][held])
    moved = np.any(b[1:] != b[:-1], axis=1)
    assert moved[~held].mean() > 0.9
    free = build_run(replace(plan, dsc_options=replace(plan.dsc_options, saturation_freeze=None))).simulate()
    bf = np.asarray(free["bias_hat"])
    first = np.flatnonzero(held)[0]
    assert np.any(bf[first + 1] != bf[first])


def test_both_loops_agree_with_every_element_on():
    """The compiled law is the Python law element by element in the same order of operations: same record to
    rounding (1e-9 of each signal's scale; measured bit-identical on this machine) over 0.3 s from rest (so that
    the freeze is exercised), with leakage and a bound on b-hat as well."""
    plan = _plan(duration=0.3, initial="rest", blend=0.0)
    o = replace(plan.dsc_options, bias_leakage=0.5, bias_bound=5e-4)
    res = []
    for backend in ("python", "compiled"):
        c = DSCController(plan.robot.n, plan.bounds, plan.gains, o)
        res.append(simulate(plan.robot, c, plan.reference, duration=0.3, control_every=plan.control_every,
                            initial="rest", backend=backend))
    a, b = res
    for k in ("q1", "u", "bias_hat", "theta_hat", "adaptation_frozen", "x3_star"):
        x, y = np.asarray(a[k]), np.asarray(b[k])
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-9 * max(np.max(np.abs(x)), 1e-300), err_msg=k)
    assert np.asarray(a["adaptation_frozen"]).any()
    assert np.max(np.abs(np.asarray(a["bias_hat"]))) == pytest.approx(5e-4, abs=1e-18)  # the bound is reached


def test_gravity_feedforward_is_the_nominal_deflection_in_x3_star():
    """Identity of the law: with gravity_feedforward, x3* grows by K^-1 h(qd) of the nominal model; the compiled
    loop refuses it with the reason (Python loop only)."""
    plan = _plan()
    nom = NominalModel(plan.robot)
    n = plan.robot.n
    base = replace(plan.dsc_options, spring_feedforward=None, bias_gain=0.0, bias_bound=None, saturation_freeze=None)
    m, ref = _state(n, 1), plan.reference(0.2)
    xs = []
    for o in (base, replace(base, gravity_feedforward=True)):
        c = DSCController(n, plan.bounds, plan.gains, o, nominal=nom)
        c.reset(0.0, m, ref)
        xs.append(c.compute(0.0, m, ref).signals["x3_star"])
    want = nom.dyn.h(ref.qd) / nom.K
    np.testing.assert_allclose(xs[1] - xs[0], want, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(want)) > 1e-3  # a vertical arm: the check is not vacuous
    with pytest.raises(GainError, match="needs the nominal model"):
        DSCController(n, plan.bounds, plan.gains, replace(base, gravity_feedforward=True))
    c = DSCController(n, plan.bounds, plan.gains, replace(base, gravity_feedforward=True), nominal=nom)
    with pytest.raises(ConfigError, match="no compiled form"):
        simulate(plan.robot, c, plan.reference, duration=0.01, backend="compiled")


def test_blended_reference_derivatives_are_those_of_its_position():
    """The soft start's rows are the time derivatives of its position: central differences of row k (step 1e-5 s)
    match row k + 1 to 1e-6 of the row's scale (the difference error is O(h^2) times the next derivative: about
    1e-9 here); a blend that drops Leibniz' cross terms (q_b' = p q_d' only) fails by the e p' term, of order
    |q_d(0) - q_start| / T. From T on the task's rows are returned unchanged."""
    from fjr_mujoco.reference import Blended, Sinusoid, blend_rows

    inner = Sinusoid(2, amplitude=[0.5, 0.3], omega=[0.5, 2.0], phase=[0.3, 1.0], offset=[0.2, -0.4])
    ref = Blended(inner, [0.0, 0.5], 2.0)
    h = 1e-5
    for t in (0.3, 1.0, 1.7):
        rows = ref.derivatives(t, 4)
        for k in range(4):
            fd = (ref.derivatives(t + h, 4)[k] - ref.derivatives(t - h, 4)[k]) / (2 * h)
            np.testing.assert_allclose(fd, rows[k + 1], rtol=0, atol=1e-6 * max(1.0, np.max(np.abs(rows[k + 1]))))
        np.testing.assert_array_equal(ref(t).qd, rows[0])
    assert np.array_equal(ref.derivatives(2.0, 3)[3], inner.derivatives(2.0, 3)[3])
    np.testing.assert_array_equal(ref(0.0).qd, [0.0, 0.5])
    np.testing.assert_array_equal(ref(0.0).dqd, [0.0, 0.0])

    def no_cross_terms(rows, q_start, w):
        out = blend_rows(rows, q_start, w)
        out[1] = w[0] * rows[1]
        return out

    import fjr_mujoco.reference as reference_module
    saved = reference_module.blend_rows
    reference_module.blend_rows = no_cross_terms
    try:
        t = 1.0
        fd = (ref(t + h).qd - ref(t - h).qd) / (2 * h)
        assert np.max(np.abs(fd - ref(t).dqd)) > 0.1
    finally:
        reference_module.blend_rows = saved


def test_soft_start_from_rest_keeps_the_command_within_the_rating():
    """The start-up has no burst: two_link_planar from rest (q = 0, the reference starting 0.35 rad away on joint
    2) at 1 kHz with its 25 / 10 N m rating. With the default 2 s soft start the peak command over the first 1 s
    stays below the rating (measured: 0.41 / 0.37 of it) and no period saturates; without it (--blend 0, the
    mutated start) the law commands more than the rating (measured: 99.7 % of the periods at the rating). Both
    loops give the same soft-start record (the compiled blend is the Python one, operation by operation)."""
    spec = dict(duration=1.0, initial="rest")
    soft = _plan(**spec, backend="python")
    assert any("soft start" in n for n in soft.notes)
    r = build_run(soft).simulate()
    lim = soft.robot.torque_limit
    assert np.all(np.asarray(r.meta["peak_abs_u"]) < lim) and r.meta["saturated_periods_any"] == 0
    hard = _plan(**spec, blend=0.0, backend="python")
    rh = build_run(hard).simulate()
    assert np.any(np.asarray(rh.meta["peak_abs_u"]) > lim)
    rc = build_run(_plan(**spec, backend="compiled")).simulate()
    for k in ("qd", "dqd", "ddqd", "u", "q1"):
        x = np.asarray(r[k])
        np.testing.assert_allclose(np.asarray(rc[k]), x, rtol=0, atol=1e-9 * max(np.max(np.abs(x)), 1e-300),
                                   err_msg=k)
    with pytest.raises(ConfigError, match="consistent"):
        _plan(duration=0.1, initial="consistent", blend=1.0)


def test_actuator_delay_applies_the_command_late():
    """MuJoCo's actuator delay as a drive setting (RunSpec.actuator_delay): two_link_planar, dt 5e-4 s, a 2 ms
    delay = 4 physics steps. The applied torque of step k is the command of step k - 4, clamped to the rating,
    exactly (MuJoCo copies ctrl into its history buffer; zero-order interpolation); read 3 or 5 steps late it
    differs (the check would pass a wrong delay otherwise). The run says so in its notes; it runs on the compiled
    loop, which equals the Python loop's there (tests/test_delay_compiled.py)."""
    plan = _plan(duration=0.05, actuator_delay=0.002, record_rate=math.inf)
    assert any("actuator delay" in n for n in plan.notes)
    r = build_run(plan).simulate()
    assert r.meta["backend"] == "compiled"
    u, ua = np.asarray(r["u"])[:-1], np.asarray(r["u_applied"])[:-1]
    lim = plan.robot.torque_limit
    k = int(round(0.002 / plan.dt))
    assert k == 4
    np.testing.assert_array_equal(ua[k:], np.clip(u[:-k], -lim, lim))
    assert np.all(ua[:k] == 0)  # nothing commanded before t = 0
    # the saturation count sees the limit, not the lag (a delayed applied torque differs from the command always)
    assert r.meta["saturated_periods_any"] < r.meta["control_periods"] / 2
    for wrong in (k - 1, k + 1):
        assert np.max(np.abs(ua[wrong:] - np.clip(u[:-wrong], -lim, lim))) > 1e-3
    with pytest.raises(ConfigError, match="paper case"):
        RunSpec.from_options(model="single_link", case="a", actuator_delay=0.001)


def test_panda_at_franka_rate_and_rating_tracks_without_a_burst():
    """issue 22's principal target, as a physical claim at the real drive: panda_flex at `fjr run`'s defaults
    (Franka's 1 kHz, 87 / 12 N m enforced by MuJoCo, dt 1e-5 s, from the reference), the default DSC with the
    real-drive elements. Over 2 s: no period saturates, the peak command on every joint stays below its rating
    from the first step (no start-up burst; measured 42 / 76 / 27 / 46 / 5.1 / 4.9 / 0.8 N m), and max |z1| over
    t in [1, 2] s is below 2e-3 rad (measured 4.7e-4; 0.01 rad is the issue's target, 2e-3 leaves a factor 4 for a
    CPU's rounding while staying far below what the variant alone gives). The same variant without the elements
    (--drive-terms none, the mutated law) commands 440 N m and is off by more than 0.5 rad."""
    plan = plan_run(RunSpec.from_options(model="panda_flex", controller="dsc", duration=2.0))
    assert plan.control_every == 100 and plan.dsc_options.adds_drive_terms
    r = build_run(plan).simulate()
    lim = plan.robot.torque_limit
    assert r.divergence is None and r.meta["saturated_periods_any"] == 0
    assert np.all(np.asarray(r.meta["peak_abs_u"]) < lim)
    late = r.time >= 1.0
    assert np.max(np.abs(r["z1"][late])) < 2e-3
    bare = build_run(plan_run(RunSpec.from_options(model="panda_flex", controller="dsc", duration=2.0,
                                                   drive_terms="none"))).simulate()
    assert np.max(np.abs(bare["z1"][bare.time >= 1.0])) > 0.5
    assert np.any(np.asarray(bare.meta["peak_abs_u"]) > lim)
