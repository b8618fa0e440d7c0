"""The DSC's command limits (DSCOptions.deflection_limit, rotor_speed_limit, filter_rate_limit; derivation in
docs/theory/derivations.md, "Command limits").

Facts checked along trajectories of the Python loop (two_link_paper at fjr run's defaults: 1 kHz, rated 20 / 10 N m,
soft springs K = 5, where the default DSC saturates in every period and the limits act):

- the limited command never leaves its range: |x3c - x1| <= D at every sample; the rotor-speed command and the
  filter |x4bar| <= V (a first-order filter with held input inside [-V, V] and a start inside stays inside: its
  exact update is a convex combination); the filters' rates |x_bar(k+1) - x_bar(k)| / dt <= R; and the filter about
  the moving link, |x3bar - x1|, obeys the exact recursion e(k+1) <= (1 - a3) D + a3 e(k) + |x1(k+1) - x1(k)|
  (no rate limit);
- the compensated errors obey their equations: xi3(k+1) = xi3(k) e3 + (x4c - x4*)(1 - e3)/k3 (exact zero-order hold
  of xi3' = -k3 xi3 + (x4c - x4*)), and (xi1, xi2) the backward-Euler step of xi1' = -c xi1 + xi2,
  xi2' = -c^2 xi1 - (G1 - c) xi2 + W^-1 (x3c - x3*) with G1, c = c1 + 1 from the recorded signals; a law whose
  compensation has the wrong sign fails the second check;
- an inactive limit (inf, or one never reached) changes nothing: the law is the unlimited one bit for bit;
- the compiled law equals the Python law (bit for bit where measured; asserted to 1e-10 absolute plus 1e-11
  relative, tests/test_fastpath.py's bound for rounding-only differences).

Tolerances: the range checks allow 4 ulp of the compared magnitudes (x1 + sat(.) - x1 rounds); the equation checks
1e-9 of the largest term in each (the recorded values are the law's own doubles, so only the check's own
arithmetic rounds; a sign error leaves a residual of twice the limiting term, which is of order its magnitude).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fjr_mujoco.controllers.dsc as dsc_module
from fjr_mujoco.controllers.dsc import DSCOptions, limited_filter_step, xi_link_step
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.run import RunSpec, build_run, plan_run

MODEL = "two_link_paper"
DURATION = 1.0  # [s]: the deflection limit acts from t ~ 0.3 s on (the default saturates in every period)
V, R3, R4 = 20.0, 50.0, 2000.0  # [rad/s], [rad/s], [rad/s^2]: below what the law asks for here (asserted)
ULP = 4 * np.finfo(float).eps


def _plan(backend="python", duration=DURATION, **kw):
    # knobs "rule": the rule's 222 rad/s, at which the rated limits are active along the trajectory (the shipped
    # search's 44 rad/s seldom reaches them, and the checks below need them active)
    kw.setdefault("knobs", "rule")
    return plan_run(RunSpec.from_options(model=MODEL, controller="dsc", duration=duration, backend=backend,
                                         record_rate=1000.0, **kw))  # one row a control period


@pytest.fixture(scope="module")
def limited():
    plan = _plan(command_limits="rated", rotor_speed_limit=V)
    return plan, build_run(plan).simulate()


@pytest.fixture(scope="module")
def rated_rates():
    plan = _plan(command_limits="rated", rotor_speed_limit=V, filter_rate_limit=(R3, R4))
    return plan, build_run(plan).simulate()


def test_limited_commands_and_filters_stay_in_range(limited, rated_rates):
    plan, r = limited
    o = plan.dsc_options
    D = np.asarray(o.deflection_limit)
    np.testing.assert_allclose(D, plan.robot.torque_limit / plan.robot.stiffness)  # margin 1: rating / K
    q1, x3s, x3c, x4s, x4c = (np.asarray(r[k]) for k in ("q1", "x3_star", "x3_cmd", "x4_star", "x4_cmd"))
    x3b, x4b = np.asarray(r["x3_bar"]), np.asarray(r["x4_bar"])
    assert np.mean(np.abs(x3s - q1) > D) > 0.5 and np.mean(np.abs(x4s) > V) > 0.1  # the limits act
    assert np.all(np.abs(x3c - q1) <= D * (1 + ULP) + ULP * np.abs(q1))
    assert np.all(np.abs(x4c) <= V) and np.all(np.abs(x4b) <= V)
    # the filter about the moving link: e(k+1) <= (1 - a3) D + a3 e(k) + |dx1|
    a3 = math.exp(-plan.control_period / plan.gains.tau3)
    e = np.abs(x3b - q1)
    bound = (1 - a3) * D + a3 * e[:-1] + np.abs(np.diff(q1, axis=0))
    assert np.all(e[1:] <= bound * (1 + 1e-12) + ULP * np.abs(q1[1:]))
    # the unlimited law on the same plant leaves both ranges (the checks above are not vacuous)
    _, bare = _run_bare()
    assert np.max(np.abs(bare["x3_star"] - bare["q1"]) - D) > 1.0 and np.max(np.abs(bare["x4_bar"])) > 2 * V
    # the rate limits
    plan, r = rated_rates
    dt = plan.control_period
    x3b, x4b = np.asarray(r["x3_bar"]), np.asarray(r["x4_bar"])
    assert np.all(np.abs(np.diff(x3b, axis=0)) <= R3 * dt * (1 + 1e-12) + ULP * np.abs(x3b[1:]))
    assert np.all(np.abs(np.diff(x4b, axis=0)) <= R4 * dt * (1 + 1e-12))
    assert np.all(np.abs(x4b) <= V)
    ramps3 = np.abs((np.asarray(r["x3_cmd"]) - x3b) / plan.gains.tau3) > R3
    ramps4 = np.abs((np.asarray(r["x4_cmd"]) - x4b) / plan.gains.tau4) > R4
    assert np.mean(ramps3) > 0.05 and np.any(ramps4)  # the rate limits act (measured: 9.8 % and 0.65 % of periods)


def _run_bare():
    plan = _plan()
    return plan, build_run(plan).simulate()


def _xi_residuals(plan, r):
    """(residual of xi3's exact update, residual of (xi1, xi2)'s backward-Euler step), each relative to the
    largest term of its equation, over every period of the record."""
    g, dt = plan.gains, plan.control_period
    o = plan.dsc_options
    w = np.broadcast_to(np.asarray(o.link_weight, dtype=float), (plan.robot.n,))
    xi1, xi2, xi3 = (np.asarray(r[k]) for k in ("xi1", "xi2", "xi3"))
    d3 = np.asarray(r["x3_cmd"]) - np.asarray(r["x3_star"])
    d4 = np.asarray(r["x4_cmd"]) - np.asarray(r["x4_star"])
    G1 = (g.c2 + 0.5 + np.asarray(r["omega1"]) * np.asarray(r["theta_hat"]))[:-1, None]
    c, k3 = g.c1 + 1, 1.5 + g.c3
    e3 = np.exp(-k3 * dt)
    t3 = xi3[:-1] * e3 + d4[:-1] * (1 - e3) / k3
    res3 = np.max(np.abs(xi3[1:] - t3)) / max(np.max(np.abs(t3)), 1e-300)
    # backward Euler: (x(k+1) - x(k)) / dt = A x(k+1) + b, b = (0, W^-1 (x3c - x3*))
    lhs1 = (xi1[1:] - xi1[:-1]) / dt
    rhs1 = -c * xi1[1:] + xi2[1:]
    lhs2 = (xi2[1:] - xi2[:-1]) / dt
    rhs2 = -c * c * xi1[1:] - (G1 - c) * xi2[1:] + d3[:-1] / w
    scale = max(np.max(np.abs(lhs2)), np.max(np.abs(d3[:-1] / w)), np.max(np.abs(G1 * xi2[1:])), 1e-300)
    res12 = max(np.max(np.abs(lhs1 - rhs1)) / max(np.max(np.abs(lhs1)), 1e-300),
                np.max(np.abs(lhs2 - rhs2)) / scale)
    return res3, res12


def test_compensated_errors_obey_their_equations(limited):
    plan, r = limited
    assert np.max(np.abs(r["xi1"])) > 1e-3 and np.max(np.abs(r["xi3"])) > 1e-3  # the compensation acts
    res3, res12 = _xi_residuals(plan, r)
    assert res3 < 1e-9 and res12 < 1e-9
    # v2 = z2 - xi2 is what the adaptation reads
    np.testing.assert_array_equal(r["v2"], np.asarray(r["z2"]) - np.asarray(r["xi2"]))


def test_compensation_with_the_wrong_sign_fails(monkeypatch):
    """The mutated law: the limiting error enters xi2 with the wrong sign."""
    def wrong(xi1, xi2, w, g1, c, dt):
        return xi_link_step(xi1, xi2, -w, g1, c, dt)
    monkeypatch.setattr(dsc_module, "xi_link_step", wrong)
    plan = _plan(command_limits="rated", rotor_speed_limit=V)
    r = build_run(plan).simulate()
    assert np.any(np.asarray(r["x3_cmd"]) != np.asarray(r["x3_star"]))
    _, res12 = _xi_residuals(plan, r)
    assert res12 > 0.1


def test_an_inactive_limit_is_the_unlimited_law_bit_for_bit():
    """Limits the law never reaches (inf deflection, a rotor speed and rates far beyond the run's): every signal of
    the unlimited run is reproduced with ==, and xi stays 0."""
    plan0, r0 = _run_bare()
    o = plan0.dsc_options
    assert o.scaled and not o.limits_commands
    plan = _plan(rotor_speed_limit=1e300, filter_rate_limit=(math.inf, math.inf))
    r = build_run(plan).simulate()
    for k in r0.signals:
        np.testing.assert_array_equal(r0[k], r[k], err_msg=k)
    assert not np.any(r["xi1"]) and not np.any(r["xi2"]) and not np.any(r["xi3"])


def test_filter_step_is_exact():
    """limited_filter_step against a fine integration of x' = sat_R((c - x) / tau): the ramp, the ramp into the
    exponential, and the exponential alone (the unlimited filter's arithmetic, ==)."""
    tau, R, dt, c = 0.03, 10.0, 0.01, 1.0
    a = math.exp(-dt / tau)
    for x0 in (0.0, 0.85, 0.99, 1.5, 3.0):
        x, h = x0, dt / 200000
        for _ in range(200000):  # midpoint steps of the continuous filter
            k1 = min(max((c - x) / tau, -R), R)
            xm = x + 0.5 * h * k1
            x += h * min(max((c - xm) / tau, -R), R)
        assert abs(limited_filter_step(x0, c, a, tau, R, dt) - x) < 1e-9
    assert limited_filter_step(0.9, c, a, tau, math.inf, dt) == c + (0.9 - c) * a


def test_compiled_limited_law_equals_python(rated_rates):
    """Every limit on (deflection, rotor speed, both rates): the compiled law against the Python law."""
    _, py = rated_rates
    plan = _plan("compiled", command_limits="rated", rotor_speed_limit=V, filter_rate_limit=(R3, R4))
    fast = build_run(plan).simulate()
    assert fast.meta["backend"] == "compiled" and fast.signals.keys() == py.signals.keys()
    for k in py.signals:
        np.testing.assert_allclose(fast[k], py[k], rtol=1e-11, atol=1e-10, err_msg=k)


def test_bad_command_limits_are_refused():
    with pytest.raises(GainError, match="deflection_limit must be None or a tuple of per-joint values > 0"):
        DSCOptions(law="feedforward_scaled", link_weight=1.0, deflection_limit=(-1.0,))
    with pytest.raises(GainError, match="need a scaled law"):
        DSCOptions(law="printed", deflection_limit=(1.0,))
    with pytest.raises(GainError, match="filter_rate_limit must be None or"):
        DSCOptions(law="scaled", link_weight=1.0, filter_rate_limit=(1.0,))
    with pytest.raises(GainError, match="compensated=False applies only with a command limit"):
        DSCOptions(compensated=False)
    with pytest.raises(ConfigError, match="command limits 'bogus'"):
        RunSpec.from_options(model=MODEL, command_limits="bogus")
    with pytest.raises(ConfigError, match="deflection_margin"):
        RunSpec.from_options(model=MODEL, command_limits="rated", deflection_margin=0.0)
    with pytest.raises(ConfigError, match="need a rated motor on every joint"):
        plan_run(RunSpec.from_options(model=MODEL, command_limits="rated", torque_limit="none", duration=0.1))
    with pytest.raises(ConfigError, match="apply to the derived"):
        plan_run(RunSpec.from_options(model=MODEL, controller="pd_gravity", command_limits="rated", duration=0.1))
