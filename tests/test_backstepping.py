"""Backstepping law: generated partial derivatives against central finite differences; gains; reference."""

from __future__ import annotations

import numpy as np
import pytest
from _models import unrated  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco.bounds import BoundingFunctions, PolynomialBounds, paper_single_link_bounds, polynomial_bounds
from fjr_mujoco.controllers.backstepping import (
    BacksteppingBounds,
    BacksteppingController,
    BacksteppingGains,
    BacksteppingLaw,
    paper_case_constants,
)
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.reference import PointToPoint, Reference, RefSample, Sinusoid

ARGS = ("x1", "x2", "x3", "x4", "r0", "r1", "r2", "r3")


def _law(n, law="corrected"):
    phi = PolynomialBounds(const=0.3, q2=1.0, sin2=1.0, v2=0.2, v4=0.05)  # every coefficient exercised
    b = polynomial_bounds(phi, PolynomialBounds(const=1.0), PolynomialBounds(v2=1.0))
    return BacksteppingLaw(n, b, BacksteppingBounds(b2=1.0), BacksteppingGains(), law)


def _point(n, seed):
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(-0.8, 0.8, n) for k in ARGS}, float(rng.uniform(0.05, 0.5))


def _fd(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("law", ["corrected", "printed"])
def test_partial_derivatives_match_central_differences(n, law):
    """Central differences with h = 1e-5: truncation error ~h^2 |f'''|/6 ~ 1e-10 |f'''| and rounding ~1e-16 |f|/h
    ~ 1e-11 |f|, both far below rtol = 1e-6 for the O(1..1e3) values here (atol 1e-8 for entries that vanish)."""
    L = _law(n, law)
    pt, th = _point(n, 7 + n)
    h = 1e-5
    base = L.pieces(*(pt[k] for k in ARGS), th)
    ev = lambda p, t: L.pieces(*(p[k] for k in ARGS), t)  # noqa: E731
    for name, which in (("x3s", "dx3s_dth"), ("x4s", "dx4s_dth")):
        fd = (ev(pt, th + h)[name] - ev(pt, th - h)[name]) / (2 * h)
        np.testing.assert_allclose(base[which], fd, rtol=1e-6, atol=1e-8)
    for name, args in (("x3s", ("x1", "x2", "r0", "r1")), ("x4s", ("x1", "x2", "x3", "r0", "r1", "r2"))):
        for a in args:
            J = np.empty((n, n))
            for j in range(n):
                pp, pm = dict(pt), dict(pt)
                pp[a] = pt[a].copy(); pp[a][j] += h  # noqa: E702
                pm[a] = pt[a].copy(); pm[a][j] -= h  # noqa: E702
                J[:, j] = (ev(pp, th)[name] - ev(pm, th)[name]) / (2 * h)
            key = ("J3_" if name == "x3s" else "J4_") + a
            np.testing.assert_allclose(base[key], J, rtol=1e-6, atol=1e-8, err_msg=key)
    # x4* does not depend on x4 (it is not an argument of the virtual control)
    pp = dict(pt); pp["x4"] = pt["x4"] + 0.3  # noqa: E702
    assert np.array_equal(ev(pp, th)["x4s"], base["x4s"])


def test_known_parts_are_the_chain_rule():
    """A2 = dx3*/dx1 x2 + dx3*/dqd qd' + dx3*/dqd' qd'' equals d/dt x3* along a path with x2' = 0, theta fixed."""
    L = _law(1)
    pt, th = _point(1, 3)
    h = 1e-6
    def at(t):
        return L.pieces(pt["x1"] + pt["x2"] * t, pt["x2"], pt["x3"], pt["x4"], pt["r0"] + pt["r1"] * t,
                        pt["r1"] + pt["r2"] * t, pt["r2"], pt["r3"], th)["x3s"]
    np.testing.assert_allclose(L.pieces(*(pt[k] for k in ARGS), th)["A2"], (at(h) - at(-h)) / (2 * h),
                               rtol=1e-6)


def test_gains_validated():
    with pytest.raises(GainError, match="c1 must be a finite number > 0, got -1.0"):
        BacksteppingGains(c1=-1.0)
    with pytest.raises(GainError, match="nu"):
        BacksteppingGains(nu=0.0)
    with pytest.raises(GainError, match="b2"):
        BacksteppingBounds(b2=-1.0)


def test_reference_third_derivative():
    """Sinusoid and PointToPoint jerk against central differences of q_d'' (h = 1e-5: error ~1e-10)."""
    for ref in (Sinusoid(2, amplitude=[0.5, 0.2], omega=[0.5, 2.0]), PointToPoint([0.0, 1.0], [1.0, -1.0],
                                                                                   duration=2.0)):
        t, h = 0.7, 1e-5
        d = ref.derivatives(t, 3)
        np.testing.assert_allclose(d[2], ref(t).ddqd, rtol=1e-12)
        np.testing.assert_allclose(d[3], (ref(t + h).ddqd - ref(t - h).ddqd) / (2 * h), rtol=1e-6, atol=1e-9)


def test_reference_without_jerk_is_refused():
    class Bare(Reference):
        n = 1

        def __call__(self, t):
            z = np.zeros(1)
            return RefSample(z, z, z)

    with pytest.raises(ConfigError, match="needs q_d''' from its reference"):
        BacksteppingController(1, paper_single_link_bounds(), paper_case_constants("a"), reference=Bare())


def test_non_polynomial_phi_refused():
    b = BoundingFunctions(lambda q, v: 1.0, lambda q, v: 0.0, lambda q, v: 0.0)
    with pytest.raises(ConfigError, match="PolynomialBounds"):
        BacksteppingController(1, b, paper_case_constants("a"), reference=Sinusoid(1))


def test_theta_hat_integration_exact():
    """advance() is the exact ZOH solution of theta' = Psi - sigma theta: compare with the closed form."""
    c = BacksteppingController(1, paper_single_link_bounds(), paper_case_constants("a"), reference=Sinusoid(1))
    ref = Sinusoid(1)(0.3)
    from fjr_mujoco.controllers.base import Measurement
    m = Measurement(np.array([0.2]), np.array([0.1]), np.array([0.3]), np.array([0.0]))
    c.reset(0.0, m, ref)
    out = c.compute(0.3, m, ref)
    Psi, s, th0 = out.signals["Psi"], c.gains.sigma, c.theta_hat
    c.advance(0.5)
    assert c.theta_hat == pytest.approx(th0 * np.exp(-s * 0.5) + Psi / s * (1 - np.exp(-s * 0.5)), rel=1e-12)


# ---- documented finding: no configuration of Theorem 1 tracks (docs/theory/derivations.md, "Investigation") ----------

@pytest.mark.parametrize("case, t_div", [("a", 0.894), ("b", 1.058)])
def test_corrected_law_diverges_on_paper_cases(case, t_div):
    """Not a tracking bound: the corrected law at the paper gains, nu = 1, dt = 1 ms diverges (|u| > 1e8) at the
    documented time (+-10 ms: deterministic simulation, the margin only absorbs platform rounding near blow-up).
    If this starts to track, docs/theory/derivations.md and this test must be revised."""
    from fjr_mujoco.paper import paper_bounds, paper_case
    from fjr_mujoco.simulate import simulate
    pc, ref = paper_case(case), Sinusoid(1)
    c = BacksteppingController(1, paper_bounds(case, "printed"), paper_case_constants(case), reference=ref)
    r = simulate(pc.robot, c, ref, duration=2.0, disturbance=pc.disturbance)
    assert r.diverged and r.divergence["signal"] == "u"
    assert r.divergence["time"] == pytest.approx(t_div, abs=0.01)


def test_corrected_law_diverges_on_two_link_arm():
    """two_link_planar, bounds from design_bounds, b2 = max rotor inertia, paper gains: |u| > 1e8 within 10 ms
    (measured 3 ms); `fjr run two_link_planar --controller backstepping` shows the same (exit code 3)."""
    from fjr_mujoco.design import design_bounds
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.simulate import simulate
    robot = unrated(load_robot("two_link_planar"))
    ref = Sinusoid(2, phase=np.arange(2) * np.pi / 4)
    c = BacksteppingController(2, design_bounds(robot).bounding_functions(),
                               BacksteppingBounds(b2=float(max(robot.rotor_inertia))), reference=ref)
    r = simulate(robot, c, ref, duration=0.5)
    assert r.diverged and r.divergence["time"] < 0.01


def test_known_b_option_needs_b():
    with pytest.raises(ConfigError, match="knownB"):
        BacksteppingController(1, paper_single_link_bounds(), BacksteppingBounds(b2=1.0), reference=Sinusoid(1),
                               law="knownB")
