"""Theorem 1 pieces checked numerically on the paper's single-link cases (true constants known for the check).

Lemma 2's (9)-(10) are pointwise inequalities in the state, so they are checked along a well-behaved closed-loop
trajectory (the DSC of Theorem 2, case a/b, initial="reference"); x2' is the true link acceleration of the plant.
"""

from __future__ import annotations

import numpy as np
import pytest

from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.controllers.backstepping import BacksteppingGains, BacksteppingLaw, paper_case_constants
from fjr_mujoco.controllers.base import Measurement
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.result import metrics
from fjr_mujoco.simulate import simulate

P = {"a": (1.0, 3.0, 5.0, 0.0), "b": (0.5, 1.5, 2.5, 0.5)}  # I, Mgl, K, f1 amplitude


@pytest.fixture(scope="module", params=["a", "b"])
def dsc_run(request):
    case = request.param
    pc = paper_case(case)
    ref = Sinusoid(1)
    r = simulate(pc.robot, DSCController(1, paper_bounds(case, "printed"), DSCGains()), ref, duration=6.0,
                 disturbance=pc.disturbance)
    assert not r.diverged
    return case, r, ref


def test_eq21_needs_a_at_most_k1sq_over_m2():
    """(21) needs (1/a) K M^-1 K >= I, i.e. a <= k1^2/m2; the printed a = m2/k1^2 satisfies it iff m2 <= k1^2."""
    for case, ratio in (("a", 625.0), ("b", 156.25)):
        c = paper_case_constants(case)
        lam = c.k1**2 / c.m2  # lambda_min(K M^-1 K) of the single link, exact
        assert lam / c.a_printed() == pytest.approx(ratio)  # margin factor with the printed a (exact arithmetic)
        assert lam / c.a_max() == pytest.approx(1.0)


def test_theta_covers_lemma2_constant():
    """kappa (Lemma 2) <= paper theta with the printed a, but not with a = k1^2/m2 (see docs/derivations.md)."""
    for case in ("a", "b"):
        c = paper_case_constants(case)
        assert c.kappa() <= c.theta_paper(c.a_printed())
        assert c.kappa() > c.theta_paper(c.a_max())


def test_lemma2_inequalities_along_trajectory(dsc_run):
    case, r, ref = dsc_run
    I, Mgl, K, f1a = P[case]
    c = paper_case_constants(case)
    theta = c.theta()
    g = BacksteppingGains()
    law = BacksteppingLaw(1, paper_bounds(case, "assumption3"), c, g)
    m9, m10 = [], []
    for k in range(0, r.time.size, 50):
        t = r.time[k]
        meas = Measurement(r["q1"][k], r["dq1"][k], r["q2"][k], r["dq2"][k])
        d = ref.derivatives(t, 3)
        ev = law.evaluate(meas, d, float(r["theta_hat"][k]))
        x2dot = (K * (meas.q2 - meas.q1) - Mgl * np.sin(meas.q1) + f1a * np.cos(meas.q1)) / I
        F2 = ev["A2"] + ev["J3_x2"] @ x2dot
        z3 = ev["z3"]
        m9.append(float(z3 @ z3) * (ev["psi1"] * theta + ev["psi2"]) + g.nu - float(-z3 @ F2))
        thdot = ev["Psi"] - g.sigma * r["theta_hat"][k]
        F3 = ev["A3"] + ev["J4_x2"] @ x2dot + ev["dx4s_dth"] * thdot
        z4 = ev["z4"]
        m10.append(float(z4 @ z4) * (ev["psi3"] * theta + ev["psi4"]) + g.nu - float(-z4 @ (c.b2 * F3)))
    # margins (RHS - LHS) are >= 0 up to rounding; nu = 1 is their floor when the z's vanish
    assert min(m9) >= -1e-9, min(m9)
    assert min(m10) >= -1e-9, min(m10)


def _max_err(case, **gains):
    pc = paper_case(case)
    r = simulate(pc.robot, DSCController(1, paper_bounds(case, "printed"), DSCGains(**gains)), Sinusoid(1),
                 duration=12.0, disturbance=pc.disturbance)
    return metrics(r, t_transient=5.0)["max_abs_error"]


@pytest.mark.parametrize("case", ["a", "b"])
def test_remark4_direction_dsc(case):
    """Remark 4: smaller delta gives smaller max|z1| over [5, 12] s. Measured (a / b): delta1 0.005 -> 0.01 raises
    it 0.0189 -> 0.0251 / 0.0248 -> 0.0309; delta2 0.04 -> 0.02 lowers it to 0.0173 / 0.0217 (differences of
    >= 8 %, far above the run-to-run spread of a deterministic simulation, which is 0). Not asserted because it
    does not hold at 1 kHz: delta1 = 0.0025, c2 = 6, c1 = 3 diverge in case a (docs/derivations.md)."""
    base = _max_err(case)
    assert _max_err(case, delta1=0.01) > 1.2 * base
    assert _max_err(case, delta2=0.02) < 0.95 * base


# ---- Lyapunov inequalities (35) and (58) along simulated trajectories ------------------------------------------

def _sq(x):
    x = np.asarray(x, float)
    return np.sum(x.reshape(x.shape[0], -1) ** 2, axis=1)


def _theta_part_rate(thh, theta, gamma, dt):
    """d/dt (theta-hat - theta)^2/(2 gamma) by differences, written as a product (no cancellation at 1e11)."""
    tt = thh - theta
    return np.diff(thh) * (tt[1:] + tt[:-1]) / (2 * gamma * dt)


def bs_v3_margins(case: str, duration: float, nu: float = 1.0):
    """margin_k = (-c V3 + d) - V3' on each step (midpoint of the RHS, forward difference of V3), eq. (35)
    corrected: c = min{2c1, 2a c2/k2, 2c3, 2c4/b2, sigma}, d = delta1/2 + delta2 sup|qd''|^2/2 + 2 nu
    + (eps1 + eps2)/2 + sigma theta^2/(2 gamma), a printed (admissible: a <= k1^2/m2), theta = c.theta(a)."""
    from fjr_mujoco.controllers.backstepping import BacksteppingController
    pc, ref, c, g = paper_case(case), Sinusoid(1), paper_case_constants(case), BacksteppingGains(nu=nu)
    r = simulate(pc.robot, BacksteppingController(1, paper_bounds(case, "printed"), c, g, reference=ref), ref,
                 duration=duration, disturbance=pc.disturbance)
    a = c.a_printed()
    theta = c.theta(a)
    dt = r.time[1] - r.time[0]
    zp = 0.5 * _sq(r["z1"]) + c.k1 * _sq(r["z2"]) / (2 * a) + 0.5 * _sq(r["z3"]) + c.b2 * _sq(r["z4"]) / 2
    V = zp + (r["theta_hat"] - theta) ** 2 / (2 * g.gamma)
    dV = np.diff(zp) / dt + _theta_part_rate(r["theta_hat"], theta, g.gamma, dt)
    cc = min(2 * g.c1, 2 * a * g.c2 / c.k2, 2 * g.c3, 2 * g.c4 / c.b2, g.sigma)
    d = g.delta1 / 2 + g.delta2 * 0.125**2 / 2 + 2 * g.nu + (g.eps1 + g.eps2) / 2 + g.sigma * theta**2 / (2 * g.gamma)
    return r, -cc * 0.5 * (V[1:] + V[:-1]) + d - dV, cc, d


@pytest.mark.parametrize("case", ["a", "b"])
def test_v3_dissipation_backstepping_until_divergence(case):
    """(35) holds at every step of the backstepping run, up to the step where |u| > 1e8 stops it (0.894 s case a,
    1.058 s case b): min margin 2.06 (a) / 1.86 (b), at t = 1 ms. The run "diverges" *inside* the theorem's
    bound: d/c = 2.6e14 (a) / 1.0e12 (b) allows |z4| up to ~2e7 / 1.4e6 (measured max |z4| 4.8e3 / 2.1e3).
    Tolerance 0: the margin is >= nu-sized slack; rounding of -c V3 + d (~1e11) is ~1e-5."""
    r, m, cc, d = bs_v3_margins(case, 1.2)
    assert r.diverged and r.meta["divergence"]["time"] == pytest.approx({"a": 0.894, "b": 1.058}[case], abs=0.01)
    assert m.min() > 0.0, m.min()
    assert d / cc > 1e12  # the ultimate bound the theorem gives is vacuous at these gains


def dsc_u3(case: str, r, tau3_star: float = 1.0, tau4_star: float = 1.0):
    """U3 of Theorem 2 and (58) along a DSC run. eta1 = rho1' + rho1/tau3, eta2 = rho2' + rho2/tau4 (eq. 47) by
    differences; eta-bar = sup over the run; delta3, delta4 (not given in the paper) are the smallest that satisfy
    the tau conditions for tau3* = tau4* = 1: delta3 = eta1bar^2/(2(1/tau3 - 1/2 - tau3*)), likewise delta4."""
    c, g = paper_case_constants(case), DSCGains()
    a = c.a_printed()
    theta = c.theta_paper(a)
    dt = r.time[1] - r.time[0]
    eta1 = np.diff(r["rho1"], axis=0).ravel() / dt + r["rho1"][:-1].ravel() / g.tau3
    eta2 = np.diff(r["rho2"], axis=0).ravel() / dt + r["rho2"][:-1].ravel() / g.tau4
    e1, e2 = float(np.max(np.abs(eta1))), float(np.max(np.abs(eta2)))
    room3 = 1 / g.tau3 - 0.5 - tau3_star
    room4 = 1 / g.tau4 - 1 - g.eps3 * c.b2**2 / 4 - tau4_star
    delta3, delta4 = e1**2 / (2 * room3), e2**2 / (2 * room4)
    zp = (0.5 * _sq(r["z1"]) + c.k1 * _sq(r["z2"]) / (2 * a) + 0.5 * _sq(r["z3"]) + c.b2 * _sq(r["z4"]) / 2
          + 0.5 * _sq(r["rho1"]) + 0.5 * _sq(r["rho2"]))
    U = zp + (r["theta_hat"] - theta) ** 2 / (2 * g.gamma)
    dU = np.diff(zp) / dt + _theta_part_rate(r["theta_hat"], theta, g.gamma, dt)
    cc = 2 * min(g.c1, a * g.c2 / c.k2, g.c3, g.c4 / c.b2, g.sigma / 2, tau3_star, tau4_star)
    dbar = (g.delta1 / 2 + g.delta2 * 0.125**2 / 2 + g.eps1 / 2 + g.eps2 / 2 + delta3 / 2 + delta4 / 2
            + g.sigma * theta**2 / (2 * g.gamma))
    return {"margin": -cc * 0.5 * (U[1:] + U[:-1]) + dbar - dU, "eta1bar": e1, "eta2bar": e2, "delta3": delta3,
            "delta4": delta4, "room3": room3, "room4": room4, "c": cc, "d": dbar, "t": r.time[1:]}


def test_u3_dissipation_dsc(dsc_run):
    """(58) along the DSC run (6 s, every step). The tau conditions hold for the printed tau3 = 0.001,
    tau4 = 0.03 with tau* = 1 once delta3 >= eta1bar^2/(2 room3), delta4 >= eta2bar^2/(2 room4); measured
    (a / b) eta1bar 0.80 / 11.2, eta2bar 22.4 / 7071, so delta3 = 3.2e-4 / 0.062, delta4 = 8.6 / 8.1e5, which
    enter d-bar. Min margin 1.71 (a, t = 11 ms) / 3.8e5 (b); tolerance 0 (rounding of -c U3 + d ~ 1e-5)."""
    case, r, _ = dsc_run
    u = dsc_u3(case, r)
    assert u["room3"] > 0 and u["room4"] > 0  # 1/tau3 = 1000 and 1/tau4 = 33.3 leave room for tau* = 1
    assert u["margin"].min() > 0.0, u["margin"].min()
    assert u["d"] / u["c"] > 1e12  # c = sigma = 4e-4 and sigma theta^2/(2 gamma) in d: the bound is vacuous
