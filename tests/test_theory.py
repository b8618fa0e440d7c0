"""Theorem 1 pieces checked numerically on the paper's single-link cases (true constants known for the check).

Lemma 2's (9)-(10) are pointwise inequalities in the state, so they are checked along a well-behaved closed-loop
trajectory (the DSC of Theorem 2, case a/b, initial="reference"); x2' is the true link acceleration of the plant.
"""

from __future__ import annotations

import numpy as np
import pytest

from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.controllers.backstepping import (
    BacksteppingController,
    BacksteppingGains,
    BacksteppingLaw,
    paper_case_constants,
)
from fjr_mujoco.controllers.base import Controller, Measurement
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.result import metrics
from fjr_mujoco.simulate import simulate
from fjr_mujoco.theory import SingleLinkPlant, backstepping_eq33, dsc_eq57

#: The unmutated DSC runs on the compiled loop: on the single link it is the Python loop's bit for bit
#: (tests/test_fastpath.py::test_dsc_single_link_2s_matches_python), so every number is unchanged, ~30x faster. The
#: mutated controllers (Python subclasses) run on the Python loop.
BACKEND = "compiled"
P = {"a": (1.0, 3.0, 5.0, 0.0), "b": (0.5, 1.5, 2.5, 0.5)}  # I, Mgl, K, f1 amplitude


@pytest.fixture(scope="module", params=["a", "b"])
def dsc_run(request):
    case = request.param
    pc = paper_case(case)
    ref = Sinusoid(1)
    r = simulate(pc.robot, DSCController(1, paper_bounds(case, "printed"), DSCGains()), ref, duration=6.0,
                 disturbance=pc.disturbance, backend=BACKEND)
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
    """kappa (Lemma 2) <= paper theta with the printed a, but not with a = k1^2/m2 (see docs/theory/derivations.md)."""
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
                 duration=12.0, disturbance=pc.disturbance, backend=BACKEND)
    return metrics(r, t_transient=5.0)["max_abs_error"]


@pytest.mark.parametrize("case", ["a", "b"])
def test_remark4_direction_dsc(case):
    """Remark 4: smaller delta gives smaller max|z1| over [5, 12] s. Measured (a / b): delta1 0.005 -> 0.01 raises
    it 0.0189 -> 0.0251 / 0.0248 -> 0.0309; delta2 0.04 -> 0.02 lowers it to 0.0173 / 0.0217 (differences of
    >= 8 %, far above the run-to-run spread of a deterministic simulation, which is 0). Not asserted because it
    does not hold at 1 kHz: delta1 = 0.0025, c2 = 6, c1 = 3 diverge in case a (docs/theory/derivations.md)."""
    base = _max_err(case)
    assert _max_err(case, delta1=0.01) > 1.2 * base
    assert _max_err(case, delta2=0.02) < 0.95 * base


# ---- Lyapunov inequalities (33) and (57), pointwise, along each law's own trajectory (fjr_mujoco.theory) ---------

class Mutated(Controller):
    """A controller with a wrong torque (``torque`` maps the law's u to the applied one) or filters integrated
    with wrong constants (``filter_tau``): the wrong laws the dissipation checks must reject."""

    def __init__(self, inner, torque=None, filter_tau=None):
        super().__init__(inner.n)
        self.inner, self.torque, self.filter_tau = inner, torque, filter_tau
        self.gains = inner.gains

    def reset(self, t, meas, ref):
        self.inner.reset(t, meas, ref)

    def compute(self, t, meas, ref):
        out = self.inner.compute(t, meas, ref)
        return out._replace(u=self.torque(np.asarray(out.u)) if self.torque else out.u)

    def advance(self, dt):
        if self.filter_tau is None:
            return self.inner.advance(dt)
        c, (tau3, tau4) = self.inner, self.filter_tau
        x3s, x4s, lam, _z2, _frozen = c._pending  # the printed law: no bias term, never frozen
        c.x3bar = x3s + (c.x3bar - x3s) * np.exp(-dt / tau3)
        c.x4bar = x4s + (c.x4bar - x4s) * np.exp(-dt / tau4)
        decay = np.exp(-c.gains.sigma * dt)
        c.theta_hat = float(c.theta_hat * decay + lam * (1 - decay) / c.gains.sigma)
        c._pending = None


DSC_MUTATIONS = {
    "law": {},
    "zero torque": {"torque": lambda u: 0 * u},
    "flipped torque": {"torque": lambda u: -u},
    "u = 5 N m": {"torque": lambda u: 0 * u + 5.0},
    "tau3 doubled in the filter": {"filter_tau": (0.002, 0.03)},
}
DELTA3, DELTA4 = 1.0, 1e6  # (57)'s free constants; the paper gives none (see dsc_along_own_trajectory)


def dsc_along_own_trajectory(case: str, mutation: dict):
    """(57) along the trajectory of the (possibly mutated) DSC law, case a/b from the reference, 2 s at 1 ms,
    every 5th step. delta3 = 1 and delta4 = 1e6 are fixed design inputs, the same for every law (chosen once so
    that the tau conditions hold along the printed law's trajectories from the reference, |eta2| <= 7.1e3 in case
    b; the old test fitted them from each run, which made every run pass)."""
    pc, ref = paper_case(case), Sinusoid(1)
    law = DSCController(1, paper_bounds(case, "printed"), DSCGains())
    r = simulate(pc.robot, Mutated(law, **mutation), ref, duration=2.0, disturbance=pc.disturbance)
    k = np.arange(0, r.time.size, 5)
    states = np.column_stack([r[n][k, 0] for n in ("q1", "dq1", "q2", "dq2", "x3_bar", "x4_bar")]
                             + [r["theta_hat"][k]])
    m = dsc_eq57(DSCController(1, paper_bounds(case, "printed"), DSCGains()), SingleLinkPlant.paper(case),
                 paper_case_constants(case), ref, r.time[k], states, delta3=DELTA3, delta4=DELTA4,
                 torque=mutation.get("torque"), filter_tau=mutation.get("filter_tau"))
    return r, m


def test_u3_dissipation_dsc_holds_for_the_law():
    """(57) holds at every state of the printed DSC law's trajectory (a and b, from the reference, dt = 1 ms) and
    the trajectory never leaves the region where the tau conditions hold (coverage 1): the semi-global claim.
    Measured min margin 5.0e5 (a) / 5.0e5 (b): d0 is dominated by delta4/2 = 5e5. Tolerance 0 on the margin: the
    central difference along the field (h = 1e-7 s) is accurate to ~1e-6 of U3' ~ 1e3."""
    for case in ("a", "b"):
        _, m = dsc_along_own_trajectory(case, DSC_MUTATIONS["law"])
        assert m.along_trajectory(), (case, m.coverage, m.min_margin())


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the wrong laws overflow on the way out, by design
@pytest.mark.parametrize("name", [k for k in DSC_MUTATIONS if k != "law"])
def test_u3_dissipation_dsc_fails_for_a_wrong_law(name):
    """Mutation tests, case a: zero torque, flipped torque, u = 5 N m and the x3bar filter integrated with tau3
    doubled each drive the trajectory out of the region where (57) is claimed (coverage 0.55 / 0.90 / 0.88 /
    0.994 measured), so the check fails. What it does not catch (measured, stated in fjr_mujoco.theory): tau4
    doubled in the filter (case a and b) and tau3 doubled in case b keep the loop inside the region at these
    delta's; the margin itself stays >= 0 because d0 ~ delta4/2 is large."""
    r, m = dsc_along_own_trajectory("a", DSC_MUTATIONS[name])
    assert not m.along_trajectory(), (name, m.coverage, m.min_margin())


def backstepping_along_own_trajectory(case: str, bounds: str, law: str = "corrected", torque=None):
    pc, ref, c, g = paper_case(case), Sinusoid(1), paper_case_constants(case), BacksteppingGains()
    ctrl = BacksteppingController(1, paper_bounds(case, bounds), c, g, reference=ref, law=law)
    r = simulate(pc.robot, Mutated(ctrl, torque=torque), ref, duration=1.2, disturbance=pc.disturbance)
    k = np.arange(0, r.time.size, 5)
    states = np.column_stack([r[n][k, 0] for n in ("q1", "dq1", "q2", "dq2")] + [r["theta_hat"][k]])
    return backstepping_eq33(BacksteppingLaw(1, paper_bounds(case, bounds), c, g, law), SingleLinkPlant.paper(case),
                             c, ref, r.time[k], states, torque=torque)


def test_v3_dissipation_backstepping_holds_case_a():
    """(33) with a = k1^2/m2 (the tight admissible a) and theta = max(theta_paper, kappa) = 102 holds at every
    state of the corrected law's case-a trajectory up to where it stops (|u| > 1e8 at 0.894 s, dt = 1 ms); min
    margin 1.94 (~2 nu, the Lemma 2 floor)."""
    m = backstepping_along_own_trajectory("a", "printed")
    assert m.holds, m.min_margin()


def test_v3_dissipation_backstepping_detects_bounds_outside_assumption3():
    """Case b with the printed phi1 = 0, phi2 = q2'^2, which do not bound f1 = -0.5 cos q1 (Assumption 3 fails):
    (33) fails along the corrected law's trajectory (measured min margin -3.7 at t = 10 ms) -- the check sees an
    input that is outside the theorem. Known limit (fjr_mujoco.theory): in case a a zero, flipped or constant
    torque is NOT detected by (33): theta = 102 times Lemma 2's psi's (~1e8 at nu = 1) dominates whatever the
    torque does while theta-hat << theta, so the DSC check (57) is the one with mutation power."""
    m = backstepping_along_own_trajectory("b", "printed")
    assert not m.holds and m.min_margin() < -1.0, m.min_margin()
