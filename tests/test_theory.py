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
