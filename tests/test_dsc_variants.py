"""The DSC law variants (DSCOptions.law) and the gain rule tuning.suggest, checked on the arms.

Theory checks along closed-loop trajectories on two_link_planar and three_link (docs/theory/derivations.md, "Theorem 2
variants"), each shown to fail on a mutated law:
  * the step (41) -> (42) of each variant: with the variant's Lyapunov weight a, the feedback part of x3* makes
    (1/a) z2^T K M^-1 K (x3* - [x1]) <= -G1 |z2|^2 at every sample (true M(q1) and K of the plant);
  * Assumption 3's (4) for the feed-forward laws: |C q1' + h|^2 <= theta0 phi0 with the refitted phi0, which no
    longer covers K q1 (the term the feed-forward cancels).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _models import unrated  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco import tuning
from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.controllers.base import Measurement
from fjr_mujoco.controllers.dsc import LAWS, DSCOptions
from fjr_mujoco.design import design_bounds
from fjr_mujoco.dynamics import LinkDynamics
from fjr_mujoco.errors import GainError
from fjr_mujoco.reference import RefSample, Sinusoid
from fjr_mujoco.result import metrics
from fjr_mujoco.robot import load_robot
from fjr_mujoco.simulate import simulate

DT = 1e-4  # the affordable step for two_link_planar [s]


@pytest.fixture(scope="module")
def arm():
    robot = unrated(load_robot("two_link_planar"))
    d = design_bounds(robot)
    return robot, d, tuning.feedforward_design(robot, d)


def _meas(rng, n):
    return Measurement(*(rng.normal(size=n) for _ in range(4)))


def _ref(rng, n):
    return RefSample(rng.normal(size=n), rng.normal(size=n), rng.normal(size=n))


def test_printed_default_is_the_printed_formula_bit_for_bit(arm):
    """Default options keep eq. (41) exactly (== on floats): x3* = -(c2 + 1/2 + omega1 theta-hat) z2."""
    _, d, _ = arm
    b, g = d.bounding_functions(), DSCGains()
    rng = np.random.default_rng(0)
    for _ in range(20):
        m, r = _meas(rng, 2), _ref(rng, 2)
        c = DSCController(2, b, g)
        c.reset(0.0, m, r)
        out = c.compute(0.0, m, r)
        z1 = m.q1 - r.qd
        z2 = (m.dq1 - r.dqd) + (g.c1 + 1) * z1
        om1 = (b.phi0(m.q1, m.dq1) + b.phi1(m.q1, m.dq1)) / g.delta1 + 1 / (2 * g.delta2) + g.c1 \
            + (g.c1 + 1) ** 4 / 2 + 2
        assert np.array_equal(out.signals["x3_star"], -(g.c2 + 0.5 + om1 * g.theta_hat0) * z2)
        c2 = DSCController(2, b, g, DSCOptions(law="printed"))
        c2.reset(0.0, m, r)
        assert np.array_equal(c2.compute(0.0, m, r).u, out.u)


@pytest.mark.parametrize("law", LAWS[1:])
def test_variant_x3_star_is_the_derived_form(arm, law):
    """x3*(variant) = [x1] + W x3*(printed) at the same state (rtol 1e-14: one rounding of the product)."""
    _, d, _ = arm
    b, g = d.bounding_functions(), DSCGains()
    W = 3.7e-4
    opts = DSCOptions(law=law, link_weight=W if "scaled" in law else None)
    rng = np.random.default_rng(1)
    for _ in range(10):
        m, r = _meas(rng, 2), _ref(rng, 2)
        ref_c, var_c = DSCController(2, b, g), DSCController(2, b, g, opts)
        ref_c.reset(0.0, m, r)
        var_c.reset(0.0, m, r)
        x3p = ref_c.compute(0.0, m, r).signals["x3_star"]
        x3v = var_c.compute(0.0, m, r).signals["x3_star"]
        want = (W if opts.scaled else 1.0) * x3p + (m.q1 if opts.feedforward else 0.0)
        np.testing.assert_allclose(x3v, want, rtol=1e-14, atol=1e-14)


def test_options_are_validated():
    with pytest.raises(GainError, match="law must be one of"):
        DSCOptions(law="fast")
    with pytest.raises(GainError, match="needs link_weight > 0"):
        DSCOptions(law="scaled")
    with pytest.raises(GainError, match="needs link_weight > 0"):
        DSCOptions(law="feedforward_scaled", link_weight=-1.0)
    with pytest.raises(GainError, match="link_weight is used only by the scaled laws"):
        DSCOptions(law="feedforward", link_weight=1e-3)


def test_suggest_refuses_bad_input_and_unreachable_bandwidth(arm):
    _, d, dff = arm
    with pytest.raises(GainError, match="exactly one of dt"):
        tuning.suggest(d, law="scaled")
    with pytest.raises(GainError, match="dt must be > 0"):
        tuning.suggest(d, law="scaled", dt=-1.0)
    with pytest.raises(GainError, match="law must be one of"):
        tuning.suggest(d, law="nope", dt=1e-4)
    # the unscaled laws' floor: G1 >= c2 + 1/2 = 1 s, so w_c >= 1 s * 2263 1/s^2; dt = 1e-4 s asks for 2222 rad/s
    with pytest.raises(GainError, match="cannot have a link bandwidth"):
        tuning.suggest(dff, law="feedforward", dt=DT)


def test_suggest_dt_and_bandwidth_are_inverse(arm):
    _, _, dff = arm
    s = tuning.suggest(dff, law="feedforward_scaled", dt=DT)
    assert s.dt == pytest.approx(DT, rel=1e-12)
    s2 = tuning.suggest(dff, law="feedforward_scaled", bandwidth=s.bandwidth)
    assert s2.dt == pytest.approx(DT, rel=1e-12)
    assert s2.gains == s.gains
    assert s.options.link_weight == pytest.approx(1.0 / dff.spring_mode_sq)


def _run(robot, design, law, duration, *, mutate=None, modes=None):
    s = tuning.suggest(design, law=law, dt=DT, modes=modes)
    opts = s.options if mutate is None else mutate(s.options)
    ref = Sinusoid(robot.n, amplitude=0.5, omega=1.0, phase=np.arange(robot.n) * np.pi / 4)
    r = simulate(robot.with_timestep(DT), DSCController(robot.n, design.bounding_functions(), s.gains, opts), ref,
                 duration=duration, initial="reference", record_every=10)
    return s, r


def _runs(robot, d, dff):
    """feedforward_scaled with the per-joint weight of link_modes, scaled with the scalar weight (0.5 s each)."""
    return {"feedforward_scaled": _run(robot, dff, "feedforward_scaled", 0.5, modes=tuning.link_modes(robot, dff)),
            "scaled": _run(robot, d, "scaled", 0.5)}


@pytest.fixture(scope="module")
def runs(arm):
    return _runs(*arm)


@pytest.fixture(scope="module", params=["two_link_planar", "three_link"])
def arm_runs(request, arm):
    if request.param == "two_link_planar":
        robot, d, dff = arm
    else:
        robot = unrated(load_robot(request.param))
        d = design_bounds(robot, q_range=(-1.0, 1.0))
        dff = tuning.feedforward_design(robot, d)
    return robot, d, dff, _runs(robot, d, dff)


def _weight(s, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(s.options.link_weight if s.options.scaled else 1.0, float), (n,))


def _step41_margin(robot, design, r, s, *, feedforward: bool) -> np.ndarray:
    """Samples of (1/a) z2^T K W M^-1 K (x3* - [x1]) + G1 |z2|^2 (must be <= 0): U1's z2 weight is K W / a with
    a = (k1 min W)^2 / m2 (docs/theory/derivations.md, "scaled"; for a scalar W this is the printed weight K / a with
    a = W k1^2 / m2)."""
    dyn = LinkDynamics(robot)
    K = np.diag(robot.stiffness)
    W = _weight(s, robot.n)
    a = (design.k1 * W.min()) ** 2 / design.m2
    g = s.gains
    out = []
    for i in range(len(r.time)):
        z2 = r["z2"][i]
        x3fb = r["x3_star"][i] - (r["q1"][i] if feedforward else 0.0)
        G1 = g.c2 + 0.5 + r["omega1"][i] * r["theta_hat"][i]
        lhs = float((W * z2) @ K @ np.linalg.solve(dyn.M(r["q1"][i]), K @ x3fb)) / a
        out.append(lhs + G1 * float(z2 @ z2))
    return np.array(out)


@pytest.mark.parametrize("law", ["feedforward_scaled", "scaled"])
def test_step41_holds_along_trajectory(arm_runs, law):
    robot, d, dff, runs = arm_runs
    s, r = runs[law]
    assert not r.diverged
    m = _step41_margin(robot, dff if law.startswith("feedforward") else d, r, s, feedforward=s.options.feedforward)
    # Rayleigh: (K W z2)^T M^-1 (K W z2) >= (k1 min W)^2 / m2 |z2|^2 exactly for the true plant (K, W diagonal);
    # k1, m2 carry the design's 20 % margins, so the inequality holds with room; 1e-9 relative covers the sums.
    assert np.max(m) <= 1e-9 * np.max(np.abs(m))


def test_step41_fails_on_mutated_laws(arm):
    """Feed-forward with the wrong sign (x3* = -x1 - W G1 z2) and a scaled law whose weight is 1000 x smaller than
    the one its Lyapunov weight a assumes both violate the step on a 0.2 s trajectory. (1000: the step's slack
    lambda_min(K M^-1 K) / (k1^2 / m2) is at most (k2^2 / m1) / (k1^2 / m2) = 149 on this design, so any scalar
    weight smaller by more than that must fail wherever z2 != 0; a 10 x smaller weight passes, measured.)"""
    robot, d, dff = arm
    assert (d.k2**2 / d.m1) / (d.k1**2 / d.m2) < 1000
    flip = DSCOptions(law="scaled", link_weight=1.0 / dff.spring_mode_sq)  # law run with x3* negated x1 below

    class FlippedFeedforward(DSCController):
        def _first_stage(self, meas, ref, theta_hat):
            z1, z2, om, x3s = super()._first_stage(meas, ref, theta_hat)
            return z1, z2, om, x3s - meas.q1

    s = tuning.suggest(dff, law="feedforward_scaled", dt=DT)
    ref = Sinusoid(robot.n, amplitude=0.5, omega=1.0, phase=np.arange(robot.n) * np.pi / 4)
    r = simulate(robot.with_timestep(DT), FlippedFeedforward(robot.n, dff.bounding_functions(), s.gains, flip), ref,
                 duration=0.2, initial="reference", record_every=10)
    m = _step41_margin(robot, dff, r, s, feedforward=True)
    assert np.max(m) > 0
    _, r2 = _run(robot, d, "scaled", 0.2, mutate=lambda o: replace(o, link_weight=o.link_weight / 1000))
    s2 = tuning.suggest(d, law="scaled", dt=DT)
    assert np.max(_step41_margin(robot, d, r2, s2, feedforward=False)) > 0


def test_feedforward_phi0_bounds_c_and_h_but_not_the_spring(arm_runs):
    """Assumption 3 (4) without K q1 holds along the feed-forward trajectory (the fit has a 20 % margin; ratio <= 1
    on states inside the design box); the printed left-hand side |C q1' + h + K q1|^2 breaks the refitted bound
    (the mutation: K q1 is what the feed-forward cancels, the new phi0 does not cover it)."""
    robot, _, dff, runs = arm_runs
    _, r = runs["feedforward_scaled"]
    dyn = LinkDynamics(robot)
    K = robot.stiffness
    inside = dff.box.contains(r["q1"], r["dq1"])
    assert inside.sum() > 0.9 * len(inside)
    ok, bad = [], []
    for q, v in zip(r["q1"][inside], r["dq1"][inside], strict=True):
        rhs = dff.theta0 * dff.phi0(q, v)
        c_h = dyn.bias(q, v)
        ok.append(float(c_h @ c_h) / max(rhs, 1e-300))
        full = c_h + K * q
        bad.append(float(full @ full) / max(rhs, 1e-300))
    assert max(ok) <= 1.0
    assert max(bad) > 1.0


def test_feedforward_scaled_tracks_two_link_planar_at_1e4(arm):
    """Target of issue 14 on two_link_planar: max |z1| <= 0.01 rad at dt = 1e-4 s with the rule's gains
    (per-joint weight, c1 = 400; measured over [1, 2] s: 2.9e-4 rad, over [1, 20] s: 2.9e-4 rad); the rule's
    estimate is above the measurement here (2.4e-3 rad predicted; it is no guaranteed bound)."""
    robot, _, dff = arm
    s, r = _run(robot, dff, "feedforward_scaled", 2.0, modes=tuning.link_modes(robot, dff))
    m = metrics(r, t_transient=1.0)
    assert not r.diverged
    assert m["max_abs_error"] <= 0.01
    assert m["max_abs_error"] <= s.predicted_error


def test_link_modes_normalise_the_weighted_loop(arm):
    """lambda(W M^-1 K) <= 1 at every box sample (the margin only lowers it) and >= lam_min; the per-joint
    weight narrows the spread of the scalar one (two_link_planar: 1 / lam_min = 37 against 100, margins included; 
    lambda(M^-1 K) is in [34, 1509] 1/s^2 at q = 0)."""
    robot, _, dff = arm
    md = tuning.link_modes(robot, dff)
    sc = tuning.link_modes(robot, dff, diagonal=False)
    dyn = LinkDynamics(robot)
    W, K = np.asarray(md.weight), robot.stiffness
    rng = np.random.default_rng(5)
    q, _ = dff.box.sample(200, rng)
    lam = np.array([np.linalg.eigvals(W[:, None] * np.linalg.inv(dyn.M(x)) * K[None, :]).real for x in q])
    assert lam.max() <= 1.0
    assert lam.min() >= md.lam_min
    assert md.lam_min > sc.lam_min
    with pytest.raises(GainError, match="need a scaled law"):
        tuning.suggest(dff, law="feedforward", dt=1e-5, modes=md)
    with pytest.raises(GainError, match="link_weight has 3 entries"):
        DSCController(2, dff.bounding_functions(), DSCGains(), DSCOptions(law="scaled", link_weight=(1.0, 1.0, 1.0)))


def test_suggest_law_assembles_design_and_weight(arm):
    robot, d, dff = arm
    s = tuning.suggest_law(robot, d, dt=DT)
    assert s.law == tuning.ARM_LAW == "feedforward_scaled"
    assert s.design.theta0 == dff.theta0  # the feed-forward refit, same samples: deterministic
    assert isinstance(s.options.link_weight, tuple) and len(s.options.link_weight) == robot.n
    assert "feedforward_scaled" in s.summary()
    p = tuning.suggest_law(robot, d, law="printed", bandwidth=5000.0, projection=True)
    assert p.design is d and p.options.link_weight is None and p.options.theta_bounds is not None


def test_feedforward_scaled_tracks_three_link_at_1e4():
    """three_link (design box [-1, 1]^3 rad, the workspace of the 0.5 rad sinusoid), dt = 1e-4 s: max |z1| over
    [1, 2] s <= 0.01 rad (issue 14's target; measured over [1, 20] s: 6.8e-3 rad, c1 = 221)."""
    robot = unrated(load_robot("three_link"))
    s = tuning.suggest_law(robot, design_bounds(robot, q_range=(-1.0, 1.0)), dt=DT)
    ref = Sinusoid(3, amplitude=0.5, omega=1.0, phase=np.arange(3) * np.pi / 4)
    r = simulate(robot.with_timestep(DT), DSCController(3, s.bounds, s.gains, s.options), ref, duration=2.0,
                 initial="reference", record_every=10)
    assert not r.diverged
    assert metrics(r, t_transient=1.0)["max_abs_error"] <= 0.01
