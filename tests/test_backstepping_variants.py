"""The backstepping x3* variants (BacksteppingOptions.x3_law; docs/theory/derivations.md, "Theorem 1 variants").

x3* = ff x1 - W (c2 + 1/2 + omega1 theta-hat) z2 (ff = 0, W = I: eq. 19). Checked here:
  * the pieces are the derived ones: x3*, dx3*/dtheta-hat, J3, A2 of a variant are ff x1 + W (printed piece) and
    its derivatives; psi1 bounds x2' with the spring deflection |x3 - ff x1|^2 (Lemma 2 without K x1 in phi0);
  * the sympy code (_bs_generated.py) and the CasADi builder agree for random weights, ff, s and ca2 (n = 1..3),
    and CasADi's Jacobians of a variant agree with finite differences (n = 4);
  * along closed-loop trajectories on two_link_planar (the rule's gains, tuning.suggest_backstepping), the step
    (19) -> (22) of each variant, (1/a) z2^T K W M^-1 K (x3* - ff x1) <= -G1 |z2|^2 with the variant's Lyapunov
    weight a, at every recorded sample; a mutated law (feed-forward with the wrong sign; a weight 1000 x smaller
    than the one a assumes) fails it;
  * the compiled loop (fjr_mujoco.compiled) equals the Python loop for every variant (n = 1, 2, 3);
  * option and rule validation name the option; the run builder's defaults on arms, and tracking there.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _models import IDEAL_DRIVE, unrated  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco import tuning
from fjr_mujoco.bounds import PolynomialBounds, polynomial_bounds
from fjr_mujoco.controllers import _bs_generated as gen
from fjr_mujoco.controllers.backstepping import (
    X3_LAWS,
    BacksteppingBounds,
    BacksteppingController,
    BacksteppingGains,
    BacksteppingLaw,
    BacksteppingOptions,
)
from fjr_mujoco.design import design_bounds
from fjr_mujoco.dynamics import LinkDynamics
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.result import metrics
from fjr_mujoco.robot import load_robot
from fjr_mujoco.simulate import simulate

ARGS = ("x1", "x2", "x3", "x4", "r0", "r1", "r2", "r3")
DT = 5e-4  # the run builder's step for two_link_planar (affordable_dt) [s]
TOL, RTOL = 1e-10, 1e-11  # compiled vs Python, as tests/test_fastpath.py (its module docstring says why)
TORQUES = ("u", "u_applied")  # commanded and applied (MuJoCo-clipped) torque: the gain-scaled tolerance


def _bounds():
    phi = PolynomialBounds(const=0.3, q2=1.0, sin2=1.0, v2=0.2, v4=0.05)  # every coefficient exercised
    return polynomial_bounds(phi, PolynomialBounds(const=1.0), PolynomialBounds(v2=1.0))


def _opts(x3_law, n, rng=None):
    w = None
    if "scaled" in x3_law:
        w = tuple(float(v) for v in (rng.uniform(0.2, 2.0, n) if rng is not None else np.full(n, 0.7)))
    return BacksteppingOptions(x3_law=x3_law, link_weight=w)


def _point(n, seed):
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(-0.8, 0.8, n) for k in ARGS}, float(rng.uniform(0.05, 0.5))


# ---- the pieces -------------------------------------------------------------------------------------------------
def test_default_is_the_printed_x3_law():
    """BacksteppingOptions() is eq. (19): ff = 0 and W = I in the generated parameters, and x3* is the printed
    formula (rtol 1e-14: the generated code's CSE reorders the few roundings of G1 z2)."""
    n = 2
    b, g = _bounds(), BacksteppingGains()
    L = BacksteppingLaw(n, b, BacksteppingBounds(b2=1.0), g)
    assert BacksteppingOptions().x3_law == "printed"
    assert L._p[15:] == (0.0, 1.0, 1.0)
    pt, th = _point(n, 1)
    P = L.pieces(*(pt[k] for k in ARGS), th)
    z2 = pt["x2"] - pt["r1"] + (g.c1 + 1) * (pt["x1"] - pt["r0"])
    om1 = (b.phi0(pt["x1"], pt["x2"]) + b.phi1(pt["x1"], pt["x2"])) / g.delta1 + g.k_omega1
    np.testing.assert_allclose(P["x3s"], -(g.c2 + 0.5 + om1 * th) * z2, rtol=1e-14, atol=0)


@pytest.mark.parametrize("x3_law", X3_LAWS[1:])
@pytest.mark.parametrize("n", [1, 3])
def test_variant_pieces_are_the_derived_ones(x3_law, n):
    """A variant's x3* = ff x1 + W x3*(printed); so dx3*/dtheta-hat = W (printed), J3_x1 = ff I + W J3_x1(printed),
    J3_x2 = W J3_x2(printed), A2 = ff x2 + W A2(printed), and psi1 = |J3_x2|_F^2 (|x3 - ff x1|^2 + Phi)/(2 nu).
    rtol 1e-12: both sides are the generated code, with the products rounded in another order (values up to 1e4)."""
    rng = np.random.default_rng(n)
    b, g, c = _bounds(), BacksteppingGains(), BacksteppingBounds(b2=1.0)
    opts = _opts(x3_law, n, rng)
    W, ff = opts.weights(n), float(opts.feedforward)
    Lp, Lv = BacksteppingLaw(n, b, c, g), BacksteppingLaw(n, b, c, g, options=opts)
    for seed in range(3):
        pt, th = _point(n, 10 * n + seed)
        a = [pt[k] for k in ARGS]
        P, V = Lp.pieces(*a, th), Lv.pieces(*a, th)
        close = lambda got, want: np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)  # noqa: E731
        close(V["x3s"], ff * pt["x1"] + W * P["x3s"])
        close(V["dx3s_dth"], W * P["dx3s_dth"])
        close(V["J3_x1"], ff * np.eye(n) + W[:, None] * P["J3_x1"])
        close(V["J3_x2"], W[:, None] * P["J3_x2"])
        close(V["A2"], ff * pt["x2"] + W * P["A2"])
        d = pt["x3"] - ff * pt["x1"]
        close(V["psi1"], float(np.sum(V["J3_x2"] ** 2)) * (float(d @ d) + V["Phi"]) / (2 * g.nu))
        # psi3 (evaluated by the controller) carries the same deflection
        ev = Lv.evaluate(tuple(a[:4]), tuple(a[4:]), th)
        close(ev["psi3"], float(np.sum(V["J4_x2"] ** 2)) * (float(d @ d) + V["Phi"]) / (2 * g.nu))


casadi = pytest.importorskip("fjr_mujoco.controllers._bs_casadi")


@pytest.mark.parametrize("n", [1, 2, 3])
def test_casadi_matches_generated_for_the_variants(n):
    """The two independent constructions (sympy expansion + CSE, CasADi AD) with ff in {0, 1}, random per-joint
    weights W in [1e-4, 2], s = +-1, ca2 in {0, 1}: 1e-12 relative, as tests/test_backstepping_n.py (observed
    ~1e-15)."""
    if not casadi.available():
        pytest.skip("CasADi not installed")
    rng = np.random.default_rng(100 + n)
    c = casadi.CasadiPieces(n)
    assert gen.PARAMS_N[n] == casadi.params(n)
    base = (1.5, 3.0, 2.5, 0.005, 30.0, 0.00055, 0.0004, 1.0)
    for ff in (0.0, 1.0):
        for s, ca2 in ((1.0, 0.0), (-1.0, 0.0), (1.0, 1.0)):
            p = (*base, s, ca2, 0.1, 1.0, 0.5, 0.2, 0.01, ff, *rng.uniform(1e-4, 2.0, n))
            a = [rng.normal(size=n) for _ in range(8)]
            th = float(rng.uniform(0.05, 1.0))
            want = np.array(gen.FUNCTIONS[n](*a, th, p), float)
            np.testing.assert_allclose(c(*a, th, p), want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))


def test_casadi_variant_jacobians_match_finite_differences():
    """n = 4 (no generated code): for feedforward_scaled, J4_x1 (x1 now enters psi1 through |x3 - x1|^2 and x3*
    through ff x1), J4_x2, J3_x1 and dx4*/dtheta-hat against central differences (h = 1e-6: truncation h^2 |f'''|
    and round-off eps |f| / h leave ~1e-7 relative; tolerance 1e-5, as tests/test_backstepping_n.py)."""
    if not casadi.available():
        pytest.skip("CasADi not installed")
    n, h = 4, 1e-6
    rng = np.random.default_rng(7)
    c = casadi.CasadiPieces(n)
    p = (1.5, 3.0, 2.5, 0.005, 30.0, 0.00055, 0.0004, 1.0, 1.0, 0.0, 0.1, 1.0, 0.5, 0.2, 0.01, 1.0,
         *rng.uniform(0.2, 2.0, n))
    a = [0.3 * rng.normal(size=n) for _ in range(8)]
    th = 0.3

    def split(flat):
        out, i = {}, 0
        for name, size in c.layout:
            out[name] = np.asarray(flat[i:i + size])
            i += size
        return out

    got = split(c(*a, th, p))
    for out_name, arg, jac in (("x4s", 0, "J4_x1"), ("x4s", 1, "J4_x2"), ("x3s", 0, "J3_x1")):
        fd = np.empty((n, n))
        for j in range(n):
            ap, am = [v.copy() for v in a], [v.copy() for v in a]
            ap[arg][j] += h
            am[arg][j] -= h
            fd[:, j] = (split(c(*ap, th, p))[out_name] - split(c(*am, th, p))[out_name]) / (2 * h)
        np.testing.assert_allclose(got[jac].reshape(n, n), fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)))
    fdt = (split(c(*a, th + h, p))["x4s"] - split(c(*a, th - h, p))["x4s"]) / (2 * h)
    np.testing.assert_allclose(got["dx4s_dth"], fdt, rtol=1e-5, atol=1e-5 * np.max(np.abs(fdt)))


# ---- validation ---------------------------------------------------------------------------------------------------
def test_options_are_validated():
    with pytest.raises(GainError, match="x3_law must be one of"):
        BacksteppingOptions(x3_law="fast")
    with pytest.raises(GainError, match="x3_law 'scaled' needs link_weight > 0"):
        BacksteppingOptions(x3_law="scaled")
    with pytest.raises(GainError, match="needs link_weight > 0"):
        BacksteppingOptions(x3_law="feedforward_scaled", link_weight=(1e-3, -1.0))
    with pytest.raises(GainError, match="link_weight is used only by the scaled x3 laws"):
        BacksteppingOptions(x3_law="feedforward", link_weight=1e-3)
    with pytest.raises(GainError, match="link_weight has 3 entries, the robot 2 joints"):
        BacksteppingLaw(2, _bounds(), BacksteppingBounds(b2=1.0), BacksteppingGains(),
                        options=BacksteppingOptions(x3_law="scaled", link_weight=(1.0, 1.0, 1.0)))


def test_rule_and_builder_refuse_with_the_option_named(arm):
    robot, d = arm
    with pytest.raises(GainError, match="x3_law must be one of"):
        tuning.suggest_backstepping(robot, d, dt=DT, x3_law="nope")
    with pytest.raises(GainError, match="dt must be > 0"):
        tuning.suggest_backstepping(robot, d, dt=-1.0)
    with pytest.raises(GainError, match="stage3 must be > 0"):
        tuning.suggest_backstepping(robot, d, dt=DT, stage3=0.0)
    from fjr_mujoco.run import RunSpec, plan_run
    with pytest.raises(ConfigError, match=r"x3 law 'fast' \(--x3-law\) is unknown"):
        RunSpec.from_options(**IDEAL_DRIVE, model="two_link_planar", controller="backstepping", x3_law="fast")
    with pytest.raises(ConfigError, match=r"x3 law \(--x3-law\) applies to the backstepping controller"):
        RunSpec.from_options(**IDEAL_DRIVE, model="two_link_planar", controller="dsc", x3_law="feedforward")
    with pytest.raises(ConfigError, match="takes its gains from its own rule"):
        plan_run(RunSpec.from_options(**IDEAL_DRIVE, model="two_link_planar", controller="backstepping",
                                      x3_law="feedforward_scaled", gains="printed", duration=0.1))


# ---- along trajectories -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def arm():
    robot = unrated(load_robot("two_link_planar"))
    return robot, design_bounds(robot, q_range=(-1.0, 1.0))


def _controller(robot, s, options=None, ff_param=None):
    ctl = BacksteppingController(robot.n, s.bounds, BacksteppingBounds(b2=float(max(robot.rotor_inertia))), s.gains,
                                 options=options or s.options)
    if ff_param is not None:  # a mutated law: the generated parameter ff set directly (no option gives it)
        p = list(ctl.law._p)
        p[15] = ff_param
        ctl.law._p = tuple(p)
    return ctl


def _run(robot, ctl, duration, *, backend="auto", dt=DT):
    ref = Sinusoid(robot.n, amplitude=0.5, omega=0.5, phase=np.arange(robot.n) * np.pi / 4)
    return simulate(robot.with_timestep(dt), ctl, ref, duration=duration, initial="reference", backend=backend,
                    record_rate=np.inf if duration * 1 / dt <= 2000 else 2000.0)


@pytest.fixture(scope="module")
def rules(arm):
    robot, d = arm
    return {law: tuning.suggest_backstepping(robot, d, dt=DT, x3_law=law) for law in ("feedforward_scaled", "scaled")}


def _step19_margin(robot, design, r, s, W, *, feedforward: bool) -> np.ndarray:
    """Samples of (1/a) z2^T K W M^-1 K (x3* - ff x1) + G1 |z2|^2 (must be <= 0), U1's z2 weight K W / a with
    a = (k1 min W)^2 / m2 (docs/theory/derivations.md, "Theorem 1 variants": step 1 is the DSC's)."""
    dyn = LinkDynamics(robot)
    K = np.diag(robot.stiffness)
    a = (design.k1 * W.min()) ** 2 / design.m2
    g = s.gains
    out = []
    for i in range(len(r.time)):
        z2 = r["z2"][i]
        x3fb = r["x3_star"][i] - (r["q1"][i] if feedforward else 0.0)
        G1 = g.c2 + 0.5 + r["omega1"][i] * r["theta_hat"][i]
        out.append(float((W * z2) @ K @ np.linalg.solve(dyn.M(r["q1"][i]), K @ x3fb)) / a + G1 * float(z2 @ z2))
    return np.array(out)


@pytest.mark.parametrize("x3_law", ["feedforward_scaled", "scaled"])
def test_step19_holds_along_trajectory_and_fails_on_mutated_laws(arm, rules, x3_law):
    """0.2 s at the rule's gains (dt = 5e-4 s): the step holds at every sample (Rayleigh with the true M(q1), K:
    (K W z2)^T M^-1 (K W z2) >= (k1 min W)^2 / m2 |z2|^2 exactly, k1, m2 carry the design's 20 % margins; 1e-9
    relative covers the sums). Mutations: a weight 1000 x smaller than the one a assumes (the step's slack is at
    most (k2^2 / m1) / (k1^2 / m2) < 1000 on this design, asserted) and, for the feed-forward law, x3* = -x1 - ...
    (the generated ff parameter set to -1)."""
    robot, d = arm
    s = rules[x3_law]
    des = s.design
    W = s.options.weights(robot.n)
    ff = s.options.feedforward
    r = _run(robot, _controller(robot, s), 0.2)
    assert not r.diverged
    m = _step19_margin(robot, des, r, s, W, feedforward=ff)
    assert np.max(m) <= 1e-9 * np.max(np.abs(m))
    assert (des.k2**2 / des.m1) / (des.k1**2 / des.m2) < 1000
    small = replace(s.options, link_weight=tuple(w / 1000 for w in W))
    r2 = _run(robot, _controller(robot, s, options=small), 0.2)
    assert np.max(_step19_margin(robot, des, r2, s, W, feedforward=ff)) > 0
    if ff:
        r3 = _run(robot, _controller(robot, s, ff_param=-1.0), 0.05)
        assert np.max(_step19_margin(robot, des, r3, s, W, feedforward=True)) > 0


def _x2_bound_ratio(robot, design, r, *, feedforward: bool, k_factor: float = 1.0) -> float:
    """min over the recorded states of (3 / m1^2)(k2^2 |x3 - ff x1|^2 + theta0 phi0 + theta1 phi1) / |x2'|^2, x2' from
    the plant's link equation M x2' = K (x3 - x1) - C x2 - h (stiffness times ``k_factor``: a wrong plant)."""
    dyn = LinkDynamics(robot)
    K = k_factor * robot.stiffness
    ff = 1.0 if feedforward else 0.0
    worst = np.inf
    for i in range(len(r.time)):
        q1, v1, q2 = r["q1"][i], r["dq1"][i], r["q2"][i]
        acc = np.linalg.solve(dyn.M(q1), K * (q2 - q1) - dyn.bias(q1, v1))
        d3 = q2 - ff * q1
        rhs = 3 / design.m1**2 * (design.k2**2 * float(d3 @ d3) + design.theta0 * design.phi0(q1, v1)
                                  + design.theta1 * design.phi1(q1, v1))
        worst = min(worst, rhs / float(acc @ acc))
    return worst


@pytest.mark.parametrize("x3_law", ["feedforward_scaled", "scaled"])
def test_lemma2_x2_bound_holds_along_trajectory(arm, rules, x3_law):
    """Lemma 2's bound on the unknown x2' as the variants use it (docs/theory/derivations.md, "Theorem 1 variants"):
    |x2'|^2 <= (3 / m1^2)(k2^2 |x3 - ff x1|^2 + theta0 phi0 + theta1 phi1) (<= kappa (|x3 - ff x1|^2 + phi0 + phi1)),
    phi0 without K x1 for the feed-forward law (tuning.feedforward_design), at every recorded state of 0.2 s at the
    rule's gains (dt = 5e-4 s), x2' from the plant's link equation (two_link_planar has no link damping and no
    disturbance here, asserted). Measured margins: 608 (feedforward_scaled) and 24 (scaled). The check can fail: the
    same states with a plant whose K is 30 times what the design's k2 allows give 0.21 and 0.029."""
    robot, _ = arm
    assert not np.any(robot.model.dof_damping[robot.link_dof])
    s = rules[x3_law]
    r = _run(robot, _controller(robot, s), 0.2)
    assert not r.diverged
    ff = s.options.feedforward
    assert _x2_bound_ratio(robot, s.design, r, feedforward=ff) > 1.0
    assert _x2_bound_ratio(robot, s.design, r, feedforward=ff, k_factor=30.0) < 1.0


# ---- compiled against Python ---------------------------------------------------------------------------------------
def _assert_same(a, b, gain: float):
    """Every signal within TOL absolute + RTOL relative, except the torque: u = -(c4 + ...) z4 turns the last-bit
    differences of x4* (built from terms ~1e4 x larger than itself, measured 1.6e-12 on |x4*| <= 0.57 on the single
    link) into gain x that, so u gets atol = TOL x gain [N m s/rad x rad/s]: a rate difference of TOL through the
    rotor gain (measured 2.6e-9 N m at c4 = 1600, against 1.6e-7); the applied torque u_applied likewise."""
    assert a.signals.keys() == b.signals.keys()
    np.testing.assert_array_equal(a.time, b.time)
    for k in a.signals:
        np.testing.assert_allclose(a[k], b[k], rtol=RTOL, atol=TOL * gain if k in TORQUES else TOL, err_msg=k)
    assert a.diverged == b.diverged


@pytest.mark.parametrize("x3_law", X3_LAWS[1:])
def test_compiled_variants_match_python_two_link(arm, x3_law):
    """Every variant compiled (n = 2), 400 steps at dt = 5e-4 s with the rule's gains for feedforward_scaled (the
    weights reused as given for the other variants: only the arithmetic is compared), corrected law, every step
    recorded: <= 1e-10 absolute plus 1e-11 relative on every signal (tests/test_fastpath.py's bound)."""
    robot, d = arm
    s = tuning.suggest_backstepping(robot, d, dt=DT)
    opts = replace(s.options, x3_law=x3_law, link_weight=s.options.link_weight if "scaled" in x3_law else None)
    a = _run(robot, _controller(robot, s, options=opts), 400 * DT, backend="python")
    b = _run(robot, _controller(robot, s, options=opts), 400 * DT, backend="compiled")
    assert b.meta["backend"] == "compiled"
    _assert_same(a, b, s.gains.c4)


@pytest.mark.parametrize("name, law", [("single_link", "printed"), ("three_link", "knownB")])
def test_compiled_variant_matches_python_n1_n3(name, law):
    """feedforward_scaled compiled for n = 1 (printed u-law) and n = 3 (knownB, B from the model), 300 steps at the
    rule's dt, tolerances as above."""
    robot = unrated(load_robot(name))
    dt = 5e-4 if robot.n == 1 else 1e-4
    s = tuning.suggest_backstepping(robot, design_bounds(robot, q_range=(-1.0, 1.0), n_samples=500), dt=dt)
    opts = replace(s.options, rotor_inertia=tuple(float(b) for b in robot.rotor_inertia))

    def make():
        return BacksteppingController(robot.n, s.bounds, BacksteppingBounds(b2=float(max(robot.rotor_inertia))),
                                      s.gains, law=law, options=opts)

    a = _run(robot, make(), 300 * dt, backend="python", dt=dt)
    b = _run(robot, make(), 300 * dt, backend="compiled", dt=dt)
    _assert_same(a, b, s.gains.c4)


def test_compiled_catches_a_mutated_variant(arm):
    """The comparison can fail: the compiled kernel with the feed-forward parameter switched off (the printed x3*)
    against the Python feedforward_scaled law differs far beyond the tolerance within 100 steps."""
    robot, d = arm
    s = tuning.suggest_backstepping(robot, d, dt=DT)
    a = _run(robot, _controller(robot, s), 100 * DT, backend="python")
    b = _run(robot, _controller(robot, s, ff_param=0.0), 100 * DT, backend="compiled")
    assert np.max(np.abs(a["q1"] - b["q1"])) > 1e3 * TOL


# ---- the run builder: defaults on arms, tracking -------------------------------------------------------------------
def test_run_builder_defaults(arm):
    from fjr_mujoco.run import RunSpec, plan_run
    p = plan_run(RunSpec.from_options(**IDEAL_DRIVE, model="two_link_planar", controller="backstepping", duration=0.1))
    assert p.bs_options.x3_law == tuning.ARM_LAW and isinstance(p.bs_options.link_weight, tuple)
    assert p.dt == DT and p.initial == "reference"
    assert p.gains.c4 == pytest.approx(p.design.b1 / DT) and p.gains.nu == 1e8
    assert any("a derived variant of Theorem 1" in n for n in p.notes)
    printed = plan_run(RunSpec.from_options(**IDEAL_DRIVE, model="two_link_planar", controller="backstepping",
                                            x3_law="printed", duration=0.1))
    assert printed.bs_options is None and printed.gains == BacksteppingGains()
    assert any("--x3-law feedforward_scaled" in n for n in printed.notes)
    single = plan_run(RunSpec.from_options(**IDEAL_DRIVE, model="single_link", controller="backstepping", duration=0.1))
    assert single.bs_options is None and single.gains == BacksteppingGains()  # the paper's setting, unchanged


@pytest.mark.parametrize("model, window", [("two_link_planar", 0.5), ("three_link", 0.5)])
def test_default_backstepping_tracks_the_arms(model, window):
    """Issue 14's target for the paper family on the arms, with fjr run's backstepping defaults (2 s here; 20 s is
    measured in docs/theory/derivations.md): max |z1| after the transient <= 0.01 rad at the default step
    (two_link_planar
    5e-4 s, three_link 1e-4 s: dt >= 1e-4 s as the target asks)."""
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    p = plan_run(RunSpec.from_options(**IDEAL_DRIVE, model=model, controller="backstepping", duration=2.0))
    assert p.dt >= 1e-4
    r = build_run(p).simulate()
    assert not r.diverged
    assert metrics(r, t_transient=window)["max_abs_error"] <= 0.01
