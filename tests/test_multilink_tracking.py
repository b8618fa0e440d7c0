"""Tracking of the DSC law on the two- and three-link arms: printed gains (a finding) and the tuning rule.

Short runs: the tuning rule needs dt ~ 4e-5 s on the two-link arm. The three-link arm tracks with the rule when
its bounds are designed on the workspace box q in [-1, 1]^3 (dt 1.7e-6 s; on the whole box [-pi, pi]^3 the rule
asks for 3.4e-7 s): a fast 0.2 s test and a slow 2 s test.
"""

from __future__ import annotations

import numpy as np
import pytest
from _models import unrated  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.design import design_bounds
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.robot import load_robot
from fjr_mujoco.simulate import initial_state, simulate
from fjr_mujoco.tuning import linear_loop, suggest_gains

AMPLITUDE = 0.5  # reference amplitude [rad]
#: The tuned runs are on the compiled loop (one DSC kernel for every n, shared by the suite; ~30x faster than the
#: Python loop): tests/test_fastpath.py::test_dsc_arms_match_python and ::test_arm_default_law_matches_python hold it
#: to the Python loop within 1e-10 rad on these arms (numpy's BLAS sums in another order), far inside the bounds here
#: (0.3-0.6 A on the error, a 10-100 s window on the drift's divergence). The measured values are the Python loop's.
BACKEND = "compiled"


def _setup(name):
    robot = unrated(load_robot(name))
    design = design_bounds(robot, n_samples=1000)
    return robot, design


@pytest.fixture(scope="module")
def two_link():
    return _setup("two_link_planar")


def _ref(n, omega=1.0):
    return Sinusoid(n, amplitude=AMPLITUDE, omega=omega, phase=np.arange(n) * np.pi / 4)


@pytest.mark.parametrize("initial", ["reference", "consistent"])
def test_printed_gains_diverge_on_two_link(two_link, initial):
    """Finding: the printed gains diverge within 50 ms on two_link_planar, from either initial state."""
    robot, design = two_link
    r = simulate(robot, DSCController(robot.n, design.bounding_functions(), DSCGains()), _ref(robot.n),
                 duration=0.2, initial=initial)
    assert r.diverged
    assert r.divergence["time"] < 0.05  # measured 0.015 s (reference) and 0.023 s (consistent)


def test_printed_gains_linearised_loop_unstable(two_link):
    """Why: the linearised single-joint loop (I = m1, K = k2, J = b1) with the printed gains has an unstable
    eigenvalue (continuous time, so no time step cures it), and the suggested gains make it stable."""
    robot, design = two_link
    g = DSCGains()
    G1 = g.c2 + 0.5 + (1 / (2 * g.delta2) + g.c1 + (g.c1 + 1) ** 4 / 2 + 2) * g.theta_hat0
    k_u = 0.5 + 1 / (g.eps3 * g.tau4**2) + g.c4
    ev = linear_loop(design.m1, design.k2, design.b1, 0.0, g, G1, k_u)
    assert np.max(ev.real) > 10.0  # strongly unstable (hundreds of 1/s); 10 is far from the 0 threshold
    assert suggest_gains(design).report["linear_max_real"] < 0


def test_consistent_initial_state_holds_the_rotor(two_link):
    """'consistent': the controller's torque at t = 0 equals the spring torque K (q2 - q1) (rotor held)."""
    robot, design = two_link
    c = DSCController(robot.n, design.bounding_functions(), suggest_gains(design).gains)
    ref = _ref(robot.n)
    x0 = initial_state(robot, ref, "consistent", c)
    from fjr_mujoco.controllers.base import Measurement
    meas = Measurement(x0.q1, x0.dq1, x0.q2, x0.dq2)
    c.reset(0.0, meas, ref(0.0))
    u = c.compute(0.0, meas, ref(0.0)).u
    np.testing.assert_allclose(u, robot.stiffness * (x0.q2 - x0.q1), rtol=0, atol=1e-6)  # fsolve to 1e-12 rel.


def test_consistent_initial_state_on_the_stiff_panda():
    """panda_flex with the rule's gains (k_u ~ 7.6e6 N m s/rad): the residual at q1 = qd(0) is ~1e4 rad, where
    Powell's method stalls; the Newton-Krylov fallback must find the state. Checked as above: u(0) equals the
    spring torque to 1e-8 K (the solver's acceptance test is |residual| <= 1e-8 rad)."""
    robot = unrated(load_robot("panda_flex"))
    design = design_bounds(robot, n_samples=1000)
    c = DSCController(robot.n, design.bounding_functions(), suggest_gains(design).gains)
    home = np.array([0.0, 0.0, 0.0, -np.pi / 2, 0.0, np.pi / 2, np.pi / 4])
    ref = Sinusoid(robot.n, amplitude=0.2, omega=2.0, phase=np.arange(robot.n) * np.pi / 4, offset=home)
    x0 = initial_state(robot, ref, "consistent", c)
    from fjr_mujoco.controllers.base import Measurement
    meas = Measurement(x0.q1, x0.dq1, x0.q2, x0.dq2)
    c.reset(0.0, meas, ref(0.0))
    u = c.compute(0.0, meas, ref(0.0)).u
    np.testing.assert_allclose(u, robot.stiffness * (x0.q2 - x0.q1), rtol=0, atol=1e-8 * robot.stiffness.max())


def _tuned_run(robot, design, duration, omega):
    s = suggest_gains(design)
    rb = robot.with_timestep(s.dt_max)
    return simulate(rb, DSCController(robot.n, design.bounding_functions(), s.gains), _ref(robot.n, omega),
                    duration=duration, initial="consistent", backend=BACKEND)


def _check_tracking(r, t_transient, bound):
    assert not r.diverged
    z1 = np.abs(r["q1"] - r["qd"])[r.time >= t_transient]
    assert np.max(z1) < bound
    th = r["theta_hat"]
    assert np.all(th > 0) and np.all(np.isfinite(th))
    assert np.max(th) < 10 * th[0]  # bounded: measured growth about 40 % over the run
    return float(np.max(z1))


def test_two_link_tracks_with_suggested_gains(two_link):
    """Tuning rule on two_link_planar: no divergence; after 0.5 s, max|z1| < 0.3 A (A = 0.5 rad).

    Bound: the law's quasi-static error is about |q1 + K^-1 h| / (G1 (c1 + 1)) ~ A / (1.7 * 2.5) = 0.24 A;
    measured with an earlier variant of the rule 0.09 and 0.11 rad (0.18 A, 0.22 A)."""
    robot, design = two_link
    r = _tuned_run(robot, design, 1.0, 1.0)
    _check_tracking(r, 0.5, 0.3 * AMPLITUDE)


def test_three_link_printed_gains_diverge():
    """Finding: the printed gains diverge within 10 ms on three_link (measured 1.5 ms)."""
    robot, design = _setup("three_link")
    r = simulate(robot, DSCController(robot.n, design.bounding_functions(), DSCGains()), _ref(robot.n),
                 duration=0.05)
    assert r.diverged and r.divergence["time"] < 0.01


THREE_LINK_Q_RANGE = (-1.0, 1.0)  # workspace design box [rad]: twice the reference amplitude


@pytest.fixture(scope="module")
def three_link_ws():
    robot = unrated(load_robot("three_link"))
    return robot, design_bounds(robot, n_samples=1000, q_range=THREE_LINK_Q_RANGE)


def test_workspace_box_lowers_the_spring_mode(three_link_ws):
    """The rule's w_c uses max lambda(M^-1 K) on the design box: on [-1, 1]^3 it is 1.46e4 1/s^2 (elbow mode at
    q = 0) times the margin factor 1.2/0.8, far below k2/m1 = 1.07e5 of the whole box (base yaw, arm up)."""
    robot, d = three_link_ws
    full = design_bounds(robot, n_samples=1000)
    assert d.spring_mode_sq <= d.k2 / d.m1 * (1 + 1e-12)  # lambda_max(M^-1 K) <= k2 / m1 always
    assert d.spring_mode_sq < 0.3 * full.k2 / full.m1  # measured 2.2e4 vs 1.07e5 (ratio 0.20)


def _three_link_run(three_link_ws, duration):
    robot, d = three_link_ws
    s = suggest_gains(d)
    rb = robot.with_timestep(s.dt_max)
    return simulate(rb, DSCController(robot.n, d.bounding_functions(), s.gains), _ref(robot.n),
                    duration=duration, initial="consistent", backend=BACKEND), d


def _check_three_link(r, d, t_transient):
    # bound 0.3 A: quasi-static error A / (1 + G1 (c1 + 1)) ~ 0.5 / 5.3 = 0.095 rad plus gravity; measured
    # 0.11-0.12 rad (0.22-0.24 A) on every window up to 2 s
    _check_tracking(r, t_transient, 0.3 * AMPLITUDE)
    assert np.all(d.box.contains(r["q1"], np.zeros_like(r["q1"])))  # stays in the box the bounds hold on


def test_three_link_tracks_with_suggested_gains_short(three_link_ws):
    """Tuning rule on three_link (workspace box): 0.2 s at the rule's dt, no divergence, max|z1| < 0.3 A after
    0.1 s."""
    r, d = _three_link_run(three_link_ws, 0.2)
    _check_three_link(r, d, 0.1)


@pytest.mark.slow
def test_three_link_tracks_with_suggested_gains_long(three_link_ws):
    """Same claim over 2 s (about 2 min): theta-hat grows 0.010 -> 0.015, below the linear stability limit 0.031."""
    r, d = _three_link_run(three_link_ws, 2.0)
    _check_three_link(r, d, 0.5)
    assert r["theta_hat"][-1] < suggest_gains(d).report["theta_hat_linear_stable_max"]


# -- two_link_paper: two copies of the paper's Sec. 5 link and drive; every run at the model's dt = 1 ms --------

@pytest.fixture(scope="module")
def two_link_paper():
    return _setup("two_link_paper")


def test_two_link_paper_printed_gains_diverge(two_link_paper):
    """Finding: the paper's printed gains do not carry over to two links even at the paper's own dynamic scale
    (measured: diverges at 0.25 s on the sinusoid 0.5 sin(0.5 t + j pi/4)); asserted within 1 s."""
    robot, design = two_link_paper
    r = simulate(robot, DSCController(robot.n, design.bounding_functions(), DSCGains()),
                 Sinusoid(robot.n, amplitude=AMPLITUDE, omega=0.5, phase=np.arange(robot.n) * np.pi / 4),
                 duration=2.0)
    assert r.diverged and r.divergence["time"] < 1.0


def test_two_link_paper_tracks_over_20_s_with_suggested_gains(two_link_paper):
    """Tuning rule on two_link_paper, the paper's 20 s and reference frequency: no divergence, max|z1| over
    [5, 20] s < 0.6 A = 0.3 rad and theta-hat < 0.1.

    Bounds: the quasi-static error |q1 + K^-1 h| / (G1 (c1 + 1)) is large on this arm, whose joint 1 carries
    both links on a 5 N m/rad spring (static deflection 1.15 rad at q1 = 0.5 rad): measured 0.167 rad = 0.33 A;
    0.6 A leaves room for a different but equivalent design sample set, and fails if the loop loses its
    damping. theta-hat: measured 0.069 at 20 s; the long run diverges only once theta-hat reaches ~0.1
    (test below), so < 0.1 says the run ended inside the stable regime."""
    robot, design = two_link_paper
    sug = suggest_gains(design)
    assert sug.dt_max >= robot.model.opt.timestep  # the rule accepts the model's own 1 ms step
    ref = Sinusoid(robot.n, amplitude=AMPLITUDE, omega=0.5, phase=np.arange(robot.n) * np.pi / 4)
    r = simulate(robot, DSCController(robot.n, design.bounding_functions(), sug.gains), ref, duration=20.0,
                 initial="consistent", backend=BACKEND)
    assert not r.diverged
    z1 = np.abs(r["q1"] - r["qd"])[r.time >= 5.0]
    assert np.max(z1) < 0.6 * AMPLITUDE
    assert np.all(np.isfinite(r["theta_hat"])) and np.max(r["theta_hat"]) < 0.1


def test_theta_hat_drift_diverges_and_projection_holds(two_link_paper):
    """The slow drift of theta-hat under the printed adaptation law eventually destabilises the tuned loop;
    projecting theta-hat onto [theta_hat0 / 10, theta_hat_linear_stable_max] (DSCOptions.theta_bounds, a
    departure from the printed law) keeps it bounded. Same reference as experiments/theta_drift.py
    (0.5 sin(t + j pi/4)); measured: divergence at 58.7 s with theta-hat ~ 0.1, projection bounded for 300 s.
    Asserted over 100 s: divergence after the first 10 s (it is the drift, not the start) and before 100 s; the
    projected run finishes with theta-hat inside its box."""
    from fjr_mujoco.controllers.dsc import DSCOptions
    robot, design = two_link_paper
    sug = suggest_gains(design)
    box = sug.theta_projection
    runs = {}
    for name, opts in (("printed", DSCOptions()), ("projection", DSCOptions(theta_bounds=box))):
        runs[name] = simulate(robot, DSCController(robot.n, design.bounding_functions(), sug.gains, opts),
                              _ref(robot.n), duration=100.0, initial="consistent", record_every=10,
                              backend=BACKEND)
    dv = runs["printed"].divergence
    assert dv is not None and 10.0 < dv["time"] < 100.0
    proj = runs["projection"]
    assert not proj.diverged and proj.time[-1] > 99.9
    assert box[0] - 1e-15 <= np.min(proj["theta_hat"]) and np.max(proj["theta_hat"]) <= box[1] + 1e-15


def test_rest_start_lies_on_the_joint_ranges():
    """'rest' starts every joint at 0 or, where 0 is outside a link joint's range, at the range's nearest end:
    panda_flex joint 4 is limited to [-3.0718, -0.0698] rad (Franka's), so it starts at -0.0698 rad, link and
    rotor aligned, every rate zero; the other joints' ranges contain 0. Exact: a clip, no arithmetic."""
    robot = load_robot("panda_flex")
    x0 = initial_state(robot, Sinusoid(robot.n), "rest")
    lo, hi = robot.ranges().T
    assert np.all(x0.q1 >= lo) and np.all(x0.q1 <= hi)
    expected = np.zeros(robot.n)
    expected[3] = hi[3]
    assert hi[3] < 0 and np.array_equal(x0.q1, expected) and np.array_equal(x0.q2, x0.q1)
    assert not np.any(x0.dq1) and not np.any(x0.dq2)
