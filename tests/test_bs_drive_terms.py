"""Backstepping's real-drive elements (issue 22 part 4; docs/theory/derivations.md, "Real-drive elements for
backstepping"): the spring-torque feed-forward, the per-joint deflection estimate b-hat in x3* with its known rate
b-hat' in x4*, b-hat(0) at the measured deflection (the start-up without a burst), adaptation held while the command
is at the rating. Each element is checked as an identity of the law or along a closed-loop trajectory, in both
loops, and shown to fail on a mutated law.

All runs are at a 1 kHz control rate (the arms' default, a 1 ms period) with the model's rating on
two_link_planar (physics dt 5e-4 s, 2 steps a period), from `fjr run`'s defaults, unless said otherwise.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fjr_mujoco.controllers._bs_casadi import build, params
from fjr_mujoco.controllers.backstepping import BacksteppingController, BacksteppingOptions
from fjr_mujoco.controllers.base import Measurement
from fjr_mujoco.errors import ConfigError, GainError
from fjr_mujoco.run import RunSpec, build_run, plan_run
from fjr_mujoco.simulate import simulate

MODEL = "two_link_planar"


def _plan(**kw):
    kw.setdefault("duration", 0.3)
    return plan_run(RunSpec.from_options(model=MODEL, controller="backstepping", **kw))


def _state(n, seed=0):
    rng = np.random.default_rng(seed)
    return Measurement(*(rng.uniform(-0.5, 0.5, n) for _ in range(4)))


def _controller(plan, options):
    return BacksteppingController(plan.robot.n, plan.bounds, build_run(plan).controller.law.constants, plan.gains,
                                  options=options)


def _bare(o: BacksteppingOptions) -> BacksteppingOptions:
    return replace(o, spring_feedforward=None, bias_gain=0.0, bias_bound=None, bias_init="zero",
                   saturation_freeze=None)


def test_default_on_a_real_drive_and_off_on_the_ideal_one():
    """The run builder's default for the rule's variant: spring_bias on the arms' real drive (1 kHz, rated), with the
    model's K and rating, gamma_b = kappa_b / (c1 + 1), |b-hat| <= max(rating / K) and b-hat(0) at the measured
    deflection; none on the ideal drive (every step, no rating: the compiled digests' setting) and with
    --drive-terms none; said in the notes with what the law reads. Refused where it has no meaning."""
    plan = _plan()
    o = plan.bs_options
    K, lim = plan.robot.stiffness, plan.robot.torque_limit
    assert o.spring_feedforward == tuple(K) and o.saturation_freeze == tuple(lim)
    assert o.bias_gain == pytest.approx(3.0 / (plan.gains.c1 + 1), rel=1e-15)
    assert o.bias_bound == pytest.approx(float(np.max(lim / K)), rel=1e-15) and o.bias_init == "deflection"
    assert any("drive terms: spring_bias" in n and "x4* += b-hat'" in n and "Law reads: K" in n for n in plan.notes)
    assert "K (spring torque feed-forward)" in build_run(plan).controller.knowledge()
    ideal = _plan(control_rate=math.inf, torque_limit="none")
    assert not ideal.bs_options.adds_drive_terms
    off = _plan(drive_terms="none")
    assert not off.bs_options.adds_drive_terms and off.bs_options.x3_law == o.x3_law
    assert _plan(bias_init="zero").bs_options.bias_init == "zero"
    with pytest.raises(ConfigError, match="no backstepping form"):
        _plan(drive_terms="spring_bias_gravity")
    with pytest.raises(ConfigError, match="apply to backstepping with its rule's gains"):
        _plan(x3_law="printed", drive_terms="spring_bias")
    with pytest.raises(ConfigError, match="bias init 'one'"):
        RunSpec.from_options(model=MODEL, controller="backstepping", bias_init="one")
    with pytest.raises(ConfigError, match="applies to the backstepping controller"):
        RunSpec.from_options(model=MODEL, controller="dsc", bias_init="zero")
    for bad in (dict(spring_feedforward=(-1.0,)), dict(bias_gain=-0.1), dict(bias_leakage=1.0),
                dict(saturation_freeze=(0.0,)), dict(bias_gain=1.0, bias_init="measured"), dict(rotor_gain=(0.0,))):
        with pytest.raises(GainError, match="BacksteppingOptions"):
            BacksteppingOptions(**bad)


def test_spring_feedforward_is_the_spring_torque_in_u():
    """Identity of the law: at any state, u with the element minus u without it is K^ (x3 - x1), to rounding
    (1e-12 relative: one addition of numbers of the size of u). A law that adds K^ (x1 - x3) (the sign of the
    paper's spring term) fails by 2 |K^ (x3 - x1)|."""
    plan = _plan()
    n = plan.robot.n
    base = _bare(plan.bs_options)
    K = tuple(plan.robot.stiffness)

    def du(options, flip=False):
        outs = []
        for o in (base, options):
            c = _controller(plan, o)
            if flip and c.law.k_spring is not None:
                c.law.k_spring = -c.law.k_spring  # the mutated law
            m, ref = _state(n), plan.reference.sample(0.1, 3)
            c.reset(0.0, m, ref)
            outs.append(c.compute(0.0, m, ref).u)
        return outs[1] - outs[0], m

    d, m = du(replace(base, spring_feedforward=K))
    want = np.asarray(K) * (m.q2 - m.q1)
    np.testing.assert_allclose(d, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))
    d_bad, _ = du(replace(base, spring_feedforward=K), flip=True)
    assert np.max(np.abs(d_bad - want)) > 1.0 * np.max(np.abs(want))


def _graph_point(n, seed):
    """A random input of the graph with the deflection estimate (parameters > 0, as tests/test_bs_numba.py)."""
    f, layout, _ = build(n, drive=True)
    rng = np.random.default_rng(seed)
    x = rng.normal(size=f.nnz_in(0)) * 0.3
    npar = len(params(n, drive=True))
    x[8 * n + 1:8 * n + 1 + npar] = rng.uniform(0.1, 2.0, size=npar)
    return f, layout, x


def _out(f, layout, x) -> dict:
    y, out, at = np.asarray(f(x)).ravel(), {}, 0
    for name, size in layout:
        out[name] = y[at:at + size]
        at += size
    return out


@pytest.mark.parametrize("n", [2, 4])
def test_bias_rate_is_a_known_term_of_x4_star(n):
    """Step 2 with b-hat in x3*: z3' contains -b-hat', which x4* cancels with the known rate b-hat' = -gb z2 -
    sb b-hat. (i) x4* minus the same graph's x4* with gb = sb = 0 (same b-hat) is exactly that rate (to 1e-12 of
    x4*'s scale); (ii) A3, the known part of x4*' in step 3, equals the central difference of x4* along (x2, x4,
    qd', qd'', qd''', b-hat') (step 1e-6: truncation ~1e-12, rounding ~1e-10 of the scale; tolerance 1e-7). The
    mutated law that takes b-hat as a constant in step 3 (A3 without b-hat's direction) fails (ii) by the size of
    dx4*/db-hat b-hat', at least 1000 times the tolerance at this point."""
    f, layout, x = _graph_point(n, 3)
    P = _out(f, layout, x)
    npar = len(params(n, drive=True))
    off = 8 * n + 1
    sb, gb = x[off + npar - n - 1], x[off + npar - n:off + npar]
    bh = x[off + npar:]
    rate = -gb * P["z2"] - sb * bh
    x0 = x.copy()
    x0[off + npar - n - 1:off + npar] = 0.0
    P0 = _out(f, layout, x0)
    atol = 1e-12 * np.max(np.abs(P["x4s"]))
    np.testing.assert_allclose(P["x4s"] - P0["x4s"], rate, rtol=0, atol=atol)
    assert np.max(np.abs(rate)) > 1e6 * atol  # the term is far above the tolerance: the check is not vacuous

    def x4s_at(h, with_bias=True):  # x1 += x2 h, x3 += x4 h, r0..r2 += r1..r3 h, b-hat += b-hat' h
        y = x.copy()
        for k, dk in ((0, 1), (2, 3), (4, 5), (5, 6), (6, 7)):
            y[k * n:(k + 1) * n] += h * x[dk * n:(dk + 1) * n]
        if with_bias:
            y[off + npar:] += h * rate
        return _out(f, layout, y)["x4s"]

    h = 1e-6
    fd = (x4s_at(h) - x4s_at(-h)) / (2 * h)
    tol = 1e-7 * max(1.0, np.max(np.abs(fd)))
    np.testing.assert_allclose(P["A3"], fd, rtol=0, atol=tol)
    fd_const = (x4s_at(h, False) - x4s_at(-h, False)) / (2 * h)  # the mutated law's A3
    assert np.max(np.abs(fd_const - P["A3"])) > 1e3 * tol


def test_graph_without_the_estimate_is_unchanged():
    """The graph with drive=False is the one built before the real-drive elements: same inputs, same outputs;
    with b-hat = 0 and gb = sb = 0 the drive graph gives the same values to rounding (1e-13 relative)."""
    n = 2
    f0, layout0, _ = build(n)
    f, layout, x = _graph_point(n, 5)
    assert layout0 == layout and f0.nnz_in(0) == f.nnz_in(0) - 2 * n - 1
    x[8 * n + 1 + len(params(n)):] = 0.0
    a, b = _out(f, layout, x), _out(f0, layout0, x[:f0.nnz_in(0)])
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-13, atol=1e-13, err_msg=k)


def test_deflection_init_removes_the_start_up_burst():
    """From the "reference" start (the rotor at the static deflection K^-1 g(q1), x3*(0) = q1 + b-hat(0) with
    z2(0) = 0), dt 5e-4 s, 1 ms period: with b-hat(0) = the measured deflection, z3(0) = 0 and the first command is
    the spring torque K (x3 - x1) = g(q1) alone, within the rating; with b-hat(0) = 0 (the mutated start, the law
    before the element) z3(0) = K^-1 g and the first command is the burst c4 (c3 + 1) |z3(0)|, more than 10 times
    the rating (measured: 1.7 N m against about 1.7e3 N m on a 25 / 10 N m rating)."""
    plan = _plan(duration=0.002, backend="python", record_rate=math.inf)
    lim, K = plan.robot.torque_limit, plan.robot.stiffness
    assert plan.initial == "reference"
    first = {}
    for init in ("deflection", "zero"):
        o = replace(plan.bs_options, bias_init=init)
        r = simulate(plan.robot, _controller(plan, o), plan.reference, duration=0.002, initial=plan.initial,
                     control_every=plan.control_every, backend="python")
        first[init] = (np.asarray(r["u"])[0], np.asarray(r["z3"])[0],
                       np.asarray(r["q2"])[0] - np.asarray(r["q1"])[0])
    u, z3, defl = first["deflection"]
    assert np.max(np.abs(defl)) > 1e-3  # the arm is held against gravity: the check is not vacuous
    np.testing.assert_allclose(z3, 0.0, atol=1e-15)
    np.testing.assert_allclose(u, K * defl, rtol=1e-9)  # the spring torque only
    assert np.all(np.abs(u) <= lim)
    u0, z30, _ = first["zero"]
    np.testing.assert_allclose(z30, defl, rtol=1e-9)
    assert np.any(np.abs(u0) > 10 * lim)


def test_adaptation_is_held_while_the_command_is_at_the_rating():
    """From the reference start (the rotor at rest while the link moves at qd'(0): the rotor's catch-up reaches joint
    2's 10 N m rating for about 25 ms), theta-hat and b-hat do not change over a period whose command reached the
    rating (the row is flagged adaptation_frozen) and do change over most other periods; a law that keeps adapting
    (the freeze off, the mutated law) changes them in flagged periods."""
    plan = _plan(duration=0.3, record_rate=1000.0, backend="python")
    r = build_run(plan).simulate()
    frozen = np.asarray(r["adaptation_frozen"]) > 0.5
    assert 0 < frozen.sum() < frozen.size - 1
    th, b = np.asarray(r["theta_hat"]), np.asarray(r["bias_hat"])
    held = frozen[:-1]
    assert np.all(th[1:][held] == th[:-1][held]) and np.all(b[1:][held] == b[:-1][held])
    moved = np.any(b[1:] != b[:-1], axis=1)
    assert moved[~held].mean() > 0.9
    free = build_run(replace(plan, bs_options=replace(plan.bs_options, saturation_freeze=None))).simulate()
    bf = np.asarray(free["bias_hat"])
    first = np.flatnonzero(held)[0]
    assert np.any(bf[first + 1] != bf[first])


def test_deflection_estimate_tracks_and_its_sign_matters():
    """Along a closed-loop trajectory (2 s, the run builder's defaults, Python loop): max |z1| over [1, 2] s with
    every element on is below 5e-3 rad (measured 2.1e-3); with the wrong sign of the update (b-hat' = +gamma_b z2,
    the mutated law) it is at least 2 times larger (measured 8.1e-3, a factor 3.8; 2 leaves margin for a CPU's
    rounding and is far from 1, what a harmless mutation gives)."""
    plan = _plan(duration=2.0, backend="python")
    errs = []
    for sign in (1.0, -1.0):
        c = _controller(plan, plan.bs_options)
        c.law.gamma_b = sign * c.law.gamma_b
        r = simulate(plan.robot, c, plan.reference, duration=2.0, control_every=plan.control_every,
                     initial=plan.initial, backend="python")
        assert r.divergence is None
        errs.append(float(np.max(np.abs(np.asarray(r["z1"])[r.time >= 1.0]))))
    assert errs[0] < 5e-3
    assert errs[1] > 2 * errs[0]


def test_both_loops_agree_with_every_element_on():
    """The compiled law is the Python law element by element in the same order of operations: the same record to
    rounding (1e-9 of each signal's scale; measured bit-identical on this machine) over 0.3 s from the reference
    (whose start-up exercises the freeze), with leakage and a bound on b-hat as well, and per-joint rotor gains."""
    plan = _plan(duration=0.3)
    o = replace(plan.bs_options, bias_leakage=0.5, bias_bound=5e-4, rotor_gain=(300.0, 200.0))
    res = []
    for backend in ("python", "compiled"):
        res.append(simulate(plan.robot, _controller(plan, o), plan.reference, duration=0.3,
                            control_every=plan.control_every, initial=plan.initial, backend=backend))
    a, b = res
    for k in ("q1", "u", "bias_hat", "theta_hat", "adaptation_frozen", "x3_star", "x4_star"):
        x, y = np.asarray(a[k]), np.asarray(b[k])
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-9 * max(np.max(np.abs(x)), 1e-300), err_msg=k)
    assert np.asarray(a["adaptation_frozen"]).any()
    assert np.max(np.abs(np.asarray(a["bias_hat"]))) == pytest.approx(5e-4, abs=1e-18)  # the bound is reached


def test_zero_order_hold_check_is_the_substepped_loop():
    """tuning.linear_loop_backstepping(hold="zoh"): the sampled loop with the plant integrated exactly over the
    control period, u held. Its eigenvalues equal those of 2000 semi-implicit Euler sub-steps of the same loop with
    u computed once a period (what the simulation does with many physics steps a period; the sub-steps' error is
    O(dt / 2000), 1e-3 relative leaves a factor ~10); the one-step Euler map (hold="euler", a period of one physics
    step) does not, by far more, for a link spring mode of 1400 rad/s at dt = 1 ms (panda_flex's joint 1 at the
    design box's lightest link)."""
    from fjr_mujoco.tuning import linear_loop_backstepping
    I, K, J, W, G1, a1, k3, k4 = 0.012, 2.5e4, 0.6, 4.8e-7, 75.0, 3.3, 250.0, 606.0
    dt, N = 1e-3, 2000
    for spring in (False, True):
        z = linear_loop_backstepping(I, K, J, W, G1, a1, k3, k4, dt=dt, hold="zoh", spring_feedforward=spring)
        e = np.eye(4)
        x3s = e[0] - W * G1 * (e[1] + a1 * e[0])
        u = -k4 * (e[3] + k3 * (e[2] - x3s))  # u = -k4 z4, z4 = q2' - x4*, x4* = -k3 z3
        kspring = 0.0 if spring else K
        h = dt / N
        P = np.eye(4)  # the map from the period's start state, u = u @ x0 held
        for _ in range(N):
            v1 = P[1] + h * K / I * (P[2] - P[0])
            v2 = P[3] + h * (u - kspring * (P[2] - P[0])) / J
            P = np.array([P[0] + h * v1, v1, P[2] + h * v2, v2])
        want = np.sort_complex(np.linalg.eigvals(P))
        np.testing.assert_allclose(np.sort_complex(z), want, rtol=0, atol=1e-3 * np.max(np.abs(want)))
        euler = linear_loop_backstepping(I, K, J, W, G1, a1, k3, k4, dt=dt, hold="euler", spring_feedforward=spring)
        assert np.max(np.abs(np.sort_complex(euler) - want)) > 0.1
    with pytest.raises(GainError, match="hold"):
        linear_loop_backstepping(I, K, J, W, G1, a1, k3, k4, dt=dt, hold="rk4")


def test_soft_start_from_rest_keeps_the_command_within_the_rating():
    """From rest (q = 0, rotors aligned: the arm not held against gravity) with the run builder's default 2 s soft
    start (--blend), the peak command over the first 1 s stays below the 25 / 10 N m rating on each joint and no
    period saturates (measured over 10 s: peak 10.6 N m on joint 1, 0 % saturated, max |z1| 5.0e-3 rad after
    2.5 s); without the soft start (--blend 0, the mutated start) the law commands more than the rating."""
    soft = _plan(duration=1.0, initial="rest")
    assert any("soft start" in n for n in soft.notes)
    r = build_run(soft).simulate()
    lim = soft.robot.torque_limit
    assert r.divergence is None
    assert np.all(np.asarray(r.meta["peak_abs_u"]) < lim) and r.meta["saturated_periods_any"] == 0
    rh = build_run(_plan(duration=1.0, initial="rest", blend=0.0)).simulate()
    assert np.any(np.asarray(rh.meta["peak_abs_u"]) > lim)
