"""Baseline controllers: regulation, tracking on the exact model, degradation, two-time-scale and passivity claims.

Every closed-loop claim states its dt; each physics check is also shown to fail on a mutated law or input.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _models import unrated  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco.controllers import (
    BASELINES,
    CommandFilteredGains,
    CompositeController,
    CompositeGains,
    FeedbackLinearizationController,
    FeedbackLinearizationGains,
    PDGravityController,
    PDGravityGains,
    TorquePDController,
    TorquePDGains,
)
from fjr_mujoco.controllers.base import ControlOutput
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.perturb import apply_changes
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.robot import available_models, load_robot
from fjr_mujoco.simulate import InitialState, check_timestep, gravity, simulate


def _set_point_run(robot, controller, step: float, duration: float, **kw):
    """Start at rest in the static equilibrium at 'home' (or 0), set point 'home' + step on every joint."""
    home = robot.keyframe_link_angles("home")
    q0 = np.zeros(robot.n) if home is None else home
    z = np.zeros(robot.n)
    x0 = InitialState(q0, z, q0 + gravity(robot, q0) / robot.stiffness, z)
    qs = q0 + step
    res = simulate(robot, controller, Sinusoid(robot.n, amplitude=0.0, offset=qs), duration=duration, initial=x0,
                   **kw)
    assert res.divergence is None
    return res, qs


# duration [s] per shipped model: ~10 time constants of the slowest pole of the linearised per-joint loop under
# the default gains (two_link_paper's soft K = 5 N m/rad springs against M11 = 3.2 kg m^2 make it the slowest)
PD_DURATION = {"single_link": 20.0, "two_link_planar": 5.0, "two_link_paper": 70.0, "three_link": 3.0,
               "panda_flex": 0.5}


@pytest.mark.parametrize("name", available_models())
def test_pd_gravity_regulates_every_model(name):
    """Tomei's equilibrium q1 = qd exists for any gains: the error after a 0.1 rad step decays to < 1e-4 rad
    (1e-3 of the step). A wrong pre-deflection would leave a static error K^-1 h-sized (0.01-0.1 rad, see the
    mutation test below), orders above this tolerance. dt: the model's own, or 0.2/omega_max where that is
    smaller (check_timestep's limit; panda_flex: 2.5e-5 s, its model value)."""
    robot = unrated(load_robot(name))
    dt = min(robot.model.opt.timestep, 0.2 / robot.fastest_mode())
    robot = robot.with_timestep(dt)
    check_timestep(robot)
    c = PDGravityController.from_robot(robot)
    res, qs = _set_point_run(robot, c, 0.1, PD_DURATION[name], record_every=10)
    err = np.abs(res.signals["q1"][-1] - qs).max()
    assert err < 1e-4, f"{name}: steady-state error {err:.3g} rad at dt {dt:g} s"


def test_pd_gravity_without_predeflection_leaves_a_static_error():
    """The mutation: q2d = qd (no K^-1 h(qd)) on three_link (gravity ~ 8.6 N m on joint 2) leaves the static
    error the regulation test above would catch (> 1e-2 rad measured; the tolerance there is 1e-4)."""

    class NoPredeflection(PDGravityController):
        def compute(self, t, meas, ref):
            g = self.nominal.dyn.h(ref.qd)
            u = self.kp * (ref.qd - meas.q2) - self.kd * meas.dq2 + g
            return ControlOutput(u, {})

    robot = unrated(load_robot("three_link"))
    c = NoPredeflection.from_robot(robot)
    res, qs = _set_point_run(robot, c, 0.1, 3.0, record_every=10)
    assert np.abs(res.signals["q1"][-1] - qs).max() > 1e-2


def _standard_reference(robot):
    home = robot.keyframe_link_angles("home")
    return Sinusoid(robot.n, phase=np.arange(robot.n) * np.pi / 4, offset=0.0 if home is None else home)


def _max_error_after(res, t0):
    m = res.time >= t0
    return float(np.abs(res.signals["q1"][m] - res.signals["qd"][m]).max())


@pytest.fixture(scope="module")
def planar():
    return unrated(load_robot("two_link_planar"))


def test_feedback_linearization_exact_model_and_perturbed(planar):
    """two_link_planar, dt = 1e-3 s (the model's), standard sinusoid, initial state on the reference at rest
    in the static deflection. Exact nominal model: the error dynamics are linear with four poles at -lambda
    (lambda = 7.7 rad/s), so after 2 s (15 time constants) only the sampling (zero-order hold at 1 ms) and the
    O(h^2) second-order term remain: max |z1| < 1e-4 rad (measured 4.2e-5). +-20% link mass (nominal model
    kept): the mismatch enters the snap through K/M (the spring mode squared), measured 0.39 and 0.18 rad:
    the error grows by more than a factor 100 both ways."""
    c = FeedbackLinearizationController.from_robot(planar)
    ref = _standard_reference(planar)
    nominal = _max_error_after(simulate(planar, c, ref, duration=4.0, initial="reference"), 2.0)
    assert nominal < 1e-4
    for scale in (1.2, 0.8):
        plant = apply_changes(planar, {f"{j}.link_mass_scale": scale for j in planar.joint_names})
        res = simulate(plant, c, ref, duration=4.0, initial="reference")
        assert res.divergence is None
        assert res.meta["controller"]["nominal_model"] == planar.source
        assert _max_error_after(res, 2.0) > 100 * nominal, scale


def test_feedback_linearization_needs_the_snap(planar):
    c = FeedbackLinearizationController.from_robot(planar)
    ref = _standard_reference(planar)
    from fjr_mujoco.controllers.base import Measurement

    z = np.zeros(2)
    with pytest.raises(ConfigError, match="4th derivative"):
        c.reset(0.0, Measurement(z, z, z, z), ref(0.0))
    assert ref.sample(0.0, 4).d4qd is not None


def _taylor(q, v, a, j, s4, t):
    return (q + v * t + a * t**2 / 2 + j * t**3 / 6 + s4 * t**4 / 24, v + a * t + j * t**2 / 2 + s4 * t**3 / 6,
            a + j * t + s4 * t**2 / 2)


def test_feedback_linearization_derivatives_match_finite_differences():
    """tau(t) = RNEA(q(t), q'(t), q''(t)) along a quartic path (three_link, random seeded state): its first
    derivative T_q v + T_v a + M j (analytical) and its second N2 + M q'''' (the controller's) against 5-point
    central differences of the plain RNEA with h = 1e-3 s (truncation ~h^4 |tau^(6)| ~ 1e-12, roundoff
    ~1e-16 |tau| / h^2 ~ 1e-9 N m/s^2): agreement to 1e-6 relative. The same check with the path's jerk
    dropped from N2 (a wrong input) misses by orders of magnitude more."""
    robot = unrated(load_robot("three_link"))
    c = FeedbackLinearizationController.from_robot(robot)
    dyn = c.nominal.dyn
    rng = np.random.default_rng(3)
    q, v, a, j, s4 = (rng.uniform(-1, 1, 3) * s for s in (1.0, 2.0, 5.0, 20.0, 50.0))

    def tau(t):
        return dyn.inverse_dynamics(*_taylor(q, v, a, j, s4, t))

    h = 1e-3
    f = [tau(k * h) for k in (-2, -1, 0, 1, 2)]
    d1 = (f[0] - 8 * f[1] + 8 * f[3] - f[4]) / (12 * h)
    d2 = (-f[0] + 16 * f[1] - 30 * f[2] + 16 * f[3] - f[4]) / (12 * h**2)
    Tq, Tv, M = dyn.inverse_dynamics_derivatives(q, v, a)
    np.testing.assert_allclose(Tq @ v + Tv @ a + M @ j, d1, rtol=1e-6, atol=1e-6 * np.abs(d1).max())
    n2 = c.snap_free_term(q, v, a, j)
    np.testing.assert_allclose(n2 + M @ s4, d2, rtol=1e-6, atol=1e-6 * np.abs(d2).max())
    wrong = c.snap_free_term(q, v, a, np.zeros(3))
    assert np.abs(wrong + M @ s4 - d2).max() > 1e-3 * np.abs(d2).max()


def test_feedback_linearization_state_derivatives_match_the_plant(planar):
    """q1'' and q1''' the law infers from (q1, q1', q2, q2') on the nominal model against central differences
    of a recorded MuJoCo trajectory (two_link_planar, dt = 1e-5 s, open loop u = 0 from a deflected state):
    the plant is the nominal model, so they agree to the differencing error (h = 1e-4 s: ~1e-5 relative)."""
    robot = planar.with_timestep(1e-5)
    c = FeedbackLinearizationController.from_robot(robot)

    class Zero(PDGravityController):
        def compute(self, t, meas, ref):
            return ControlOutput(np.zeros(2), {})

    z = np.zeros(2)
    x0 = InitialState(np.array([0.3, -0.2]), np.array([0.5, -1.0]), np.array([0.35, -0.1]), z)
    res = simulate(robot, Zero.from_robot(robot, PDGravityGains()), Sinusoid(2, amplitude=0.0), duration=0.03,
                   initial=x0, record_rate=np.inf)
    S, k, s = res.signals, 1500, 10  # sample index, central-difference half-width in steps (h = 1e-4 s)
    h = s * 1e-5
    acc = (S["dq1"][k + s] - S["dq1"][k - s]) / (2 * h)
    jerk = (S["dq1"][k + s] - 2 * S["dq1"][k] + S["dq1"][k - s]) / h**2
    a, j, _, _ = c.link_derivatives(S["q1"][k], S["dq1"][k], S["q2"][k], S["dq2"][k])
    np.testing.assert_allclose(a, acc, rtol=1e-3, atol=1e-3 * np.abs(acc).max())
    np.testing.assert_allclose(j, jerk, rtol=1e-2, atol=1e-2 * np.abs(jerk).max())


def _composite_errors(robot, factors, gains0, *, mutate=None, duration=8.0):
    out = []
    ref = _standard_reference(robot)
    for s in factors:
        changes = {f"{j}.stiffness": s * k for j, k in zip(robot.joint_names, robot.stiffness, strict=True)}
        r = apply_changes(robot, changes)
        r = r.with_timestep(min(robot.model.opt.timestep, 0.1 / r.fastest_mode()))
        g = dataclasses.replace(gains0, kv=CompositeGains.for_robot(r).kv)
        c = CompositeController.from_robot(r, g)
        if mutate:
            mutate(c)
        res = simulate(r, c, ref, duration=duration, initial="reference")
        assert res.divergence is None
        out.append(_max_error_after(res, duration / 2))
    return np.array(out)


def test_composite_error_shrinks_with_stiffness(planar):
    """Spong's composite law: tracking error O(eps), eps = 1/sqrt(K). two_link_planar with K scaled 1, 4, 16
    (dt = 1e-3 s, 0.1/omega_max when smaller), slow gains fixed, fast damping re-scaled to the same damping
    ratio (default gains: slow loop at 0.1 x the slowest spring mode): measured max |z1| over 4-8 s 0.085, 0.043,
    0.022 rad: each quadrupling of K halves the error
    (ratio 0.4-0.6 asserted; O(eps) predicts 0.5)."""
    g0 = CompositeGains.for_robot(planar)
    e = _composite_errors(planar, (1, 4, 16), g0)
    ratios = e[1:] / e[:-1]
    assert np.all((ratios > 0.4) & (ratios < 0.6)), e


def test_composite_wrong_slow_model_does_not_converge_with_stiffness(planar):
    """The mutation: the slow model without the rotor inertia (u_s with M instead of M + J). The error is then
    set by the slow-model mismatch, not by eps, and quadrupling K no longer halves it."""
    g0 = CompositeGains.for_robot(planar)

    def drop_rotor(c):
        c.nominal.J = np.zeros_like(c.nominal.J)

    e = _composite_errors(planar, (1, 4), g0, mutate=drop_rotor)
    assert not (0.4 < e[1] / e[0] < 0.6), e


def _energy_run(robot, controller, qd, duration):
    z = np.zeros(robot.n)
    res = simulate(robot, controller, Sinusoid(robot.n, amplitude=0.0, offset=qd), duration=duration,
                   initial=InitialState(z.copy(), z.copy(), z.copy(), z.copy()), record_rate=np.inf)
    S = res.signals
    c = controller
    V = np.array([TorquePDController.storage(c, S["q1"][k], S["dq1"][k], S["q2"][k], S["dq2"][k], qd)
                  for k in range(len(res.time))])
    D = np.array([TorquePDController.dissipation(c, S["dq1"][k], S["dq2"][k]) for k in range(len(res.time))])
    W = np.concatenate([[0.0], np.cumsum(0.5 * (D[1:] + D[:-1]) * np.diff(res.time))])
    return res, V, W


def test_torque_pd_regulates_and_is_passive():
    """three_link, free motion (no external torque), from rest at q = 0 to the set point 0.3 rad on every joint,
    dt = 1.25e-4 s (1/4 of the model's, so that the energy balance is resolved). The storage function V of
    torque_pd.py never increases (per-step rise <= 1e-9 V(0): roundoff on ~50 J), and the balance
    V(t) + int_0^t dissipation = V(0) holds to 1e-3 of the energy dissipated (semi-implicit Euler: first
    order in dt, measured 0.027 J of 31 J). The set point is reached (< 1e-5 rad after 3 s, measured 8e-8)."""
    robot = unrated(load_robot("three_link")).with_timestep(1.25e-4)
    c = TorquePDController.from_robot(robot)
    qd = np.full(3, 0.3)
    res, V, W = _energy_run(robot, c, qd, 3.0)
    assert np.max(np.diff(V)) <= 1e-9 * V[0]
    assert np.abs(V + W - V[0]).max() <= 1e-3 * (V[0] - V[-1])
    assert np.abs(res.signals["q1"][-1] - qd).max() < 1e-5


def test_torque_pd_mutated_feedback_breaks_the_balance():
    """The mutation: the torque feedback with the wrong sign (u = (1 + kt) u_theta + kt tau_J). The storage
    balance of the passivity test then fails by far more than its 1e-3 tolerance."""

    class WrongSign(TorquePDController):
        def compute(self, t, meas, ref):
            out = super().compute(t, meas, ref)
            return ControlOutput(out.u + 2 * self.kt * out.signals["tau_J"], out.signals)

    robot = unrated(load_robot("three_link")).with_timestep(1.25e-4)
    c = WrongSign.from_robot(robot)
    res, V, W = _energy_run(robot, c, np.full(3, 0.3), 0.5)
    n = len(V)
    assert np.abs(V[:n] + W[:n] - V[0]).max() > 1e-2 * max(V[0] - V[:n].min(), 1e-9)


def test_torque_pd_shapes_the_rotor_inertia():
    robot = load_robot("single_link")
    c = TorquePDController.from_robot(robot, TorquePDGains(kp=5.0, kd=1.0, kt=3.0))
    np.testing.assert_allclose(c.shaped_rotor_inertia, robot.rotor_inertia / 4)


@pytest.mark.parametrize(("cls", "kw", "msg"), [
    (PDGravityGains, {"kp": -1.0}, r"PDGravityGains: kp must be > 0, got -1.0"),
    (PDGravityGains, {"kd": float("nan")}, r"PDGravityGains: kd must be > 0"),
    (CompositeGains, {"kv": (1.0, 0.0)}, r"CompositeGains: kv must be > 0, got \(1.0, 0.0\)"),
    (TorquePDGains, {"kt": "x"}, r"TorquePDGains: kt must be a number"),
    (CommandFilteredGains, {"wn": (1.0, 2.0)}, r"CommandFilteredGains: wn must be a single number"),
    (FeedbackLinearizationGains, {"bandwidth": (1.0, 2.0)}, r"bandwidth must be a single number"),
    (FeedbackLinearizationGains, {"bandwidth": 0.0}, r"bandwidth must be > 0, got 0.0"),
])
def test_gain_validation_messages(cls, kw, msg):
    with pytest.raises(GainError, match=msg):
        cls(**kw)


def test_per_joint_gain_length_is_checked(planar):
    with pytest.raises(GainError, match="kp has 3 values but the robot has 2 joints"):
        PDGravityController.from_robot(planar, PDGravityGains(kp=(1.0, 2.0, 3.0)))


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_builders_and_describe(name, planar):
    """What a run builder needs: XGains.for_robot, dataclasses.replace, X.from_robot; describe() says whether
    the law is model-based and, if so, which nominal model it keeps."""
    cls, gains_cls = BASELINES[name]
    g = gains_cls.for_robot(planar)
    first = dataclasses.fields(g)[0].name
    g2 = dataclasses.replace(g, **{first: getattr(g, first)})
    c = cls.from_robot(planar, g2)
    d = c.describe()
    assert d["name"] == name == c.name
    if name == "dsc_nonadaptive":
        assert d["model_based"] is False
    else:
        assert d["model_based"] is True and d["nominal_model"] == planar.source


def test_dsc_nonadaptive_keeps_theta_hat(planar):
    """theta-hat stays at theta_hat0 over a run (the adaptive law would move it: Lambda > 0 whenever z != 0)."""
    cls, gains_cls = BASELINES["dsc_nonadaptive"]
    c = cls.from_robot(planar)
    r = planar.with_timestep(1e-5)
    res = simulate(r, c, _standard_reference(r), duration=0.01, initial="reference")
    th = res.signals["theta_hat"]
    assert np.all(th == c.gains.theta_hat0)
    from fjr_mujoco.controllers import DSCController

    a = DSCController(planar.n, c.bounds, c.gains)
    res_a = simulate(r, a, _standard_reference(r), duration=0.01, initial="reference")
    assert res_a.signals["theta_hat"][-1] != c.gains.theta_hat0
