"""The MuJoCo closed loop (simulate + DSCController) converges to the continuous-time loop as dt -> 0.

The reference is :mod:`fjr_mujoco.ode_reference`: the single-link plant ODE plus the DSC law's own states (x3bar,
x4bar, theta-hat), re-written from eqs. (36)-(54) and integrated by solve_ivp (DOP853, rtol 1e-11). The MuJoCo
loop is semi-implicit Euler with a zero-order hold of u, of the filters' inputs and of case b's disturbances: a
first-order method, so its error e(dt) = max over the common record times of |q1_mujoco - q1_ode| must fall like
dt^p with p = 1. The order is estimated from successive halvings, p = log2(e(dt) / e(dt/2)).

Claims, each on the dt range it was measured on (2 cores, December 2026):
- from the reference (q1 = qd(0), eq. 37 filters), cases a and b, T = 0.5 s, dt = 5e-4 .. 1.25e-4 s: p = 1;
- from rest, case a, T = 10 ms (through the start-up burst), dt = 2e-6 .. 5e-7 s: p = 1. At dt = 4e-6 s the
  sampled loop already diverges in the burst (at ~7 ms) while the continuous loop does not: the divergence
  from rest at larger dt is a sampling effect (the report's dt sweep shows where); measured 1.004, 1.002;
- from rest, case b, T = 10 ms, dt = 4e-6 .. 1e-6 s: p = 1 (measured 0.999, 0.999).
"""

from __future__ import annotations

import numpy as np
import pytest

from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.ode_reference import LoopSpec, integrate
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.simulate import simulate

# (case, initial): (horizon [s], dts [s] coarsest first, each half the one before, bound on C = e/dt [rad/s]).
# C measured (2 cores, Dec 2026): 8.6 (a, reference), 81 (b, reference), 1640 (a, rest: the start-up burst drives
# the rotor at ~1e2 rad/s), 60 (b, rest); the bound is twice that, so a first-order error with a larger constant
# (a loop that converges, but to a different solution near the start) fails.
SETUPS = {
    ("a", "reference"): (0.5, (5e-4, 2.5e-4, 1.25e-4), 17.0),
    ("b", "reference"): (0.5, (5e-4, 2.5e-4, 1.25e-4), 160.0),
    ("a", "rest"): (0.01, (2e-6, 1e-6, 5e-7), 3300.0),
    ("b", "rest"): (0.01, (4e-6, 2e-6, 1e-6), 120.0),
}
#: The MuJoCo DSC loop runs compiled: on the single link it is the Python loop's bit for bit
#: (tests/test_fastpath.py::test_dsc_single_link_2s_matches_python), so every number here is unchanged, ~30x faster.
BACKEND = "compiled"
_cache: dict = {}


def mujoco_q1(case: str, initial: str, dt: float, horizon: float):
    """(time (N,), q (N, 2) = (q1, q2) [rad], diverged) of the MuJoCo DSC loop, printed gains and bounds, eq. 37
    filters."""
    key = (case, initial, dt, horizon)
    if key not in _cache:
        pc = paper_case(case)
        r = simulate(pc.robot.with_timestep(dt), DSCController(1, paper_bounds(case, "printed"), DSCGains()),
                     Sinusoid(1), duration=horizon, initial=initial, disturbance=pc.disturbance, record_rate=np.inf,
                     backend=BACKEND)
        _cache[key] = (r.time, np.column_stack([r["q1"][:, 0], r["q2"][:, 0]]), r.diverged)
    return _cache[key]


def errors_against(spec: LoopSpec, horizon: float, dts: tuple[float, ...]) -> np.ndarray:
    """e(dt) [rad] for each dt: max |q_mujoco - q_ode| over q1 and q2 on the coarsest dt's grid (shared by every
    finer dt, whose records are subsampled). A MuJoCo run that diverged, or whose record is shorter than the
    ODE's, counts as e = inf (it did not converge), as does an ODE that escapes before the horizon."""
    grid = np.arange(int(round(horizon / dts[0]))) * dts[0]
    ode = integrate(spec, horizon, t_eval=grid)
    out = []
    for dt in dts:
        t, q12, diverged = mujoco_q1(spec.case, spec.initial, dt, horizon)
        stride = int(round(dts[0] / dt))
        q = q12[::stride][: grid.size]
        bad = diverged or ode.t_diverged is not None or len(q) < grid.size
        out.append(np.inf if bad else float(np.max(np.abs(q - ode.s[:, [0, 2]]))))
    return np.array(out)


def orders(errs: np.ndarray, dts: tuple[float, ...]) -> np.ndarray:
    """Observed orders between successive dts, log(e_i / e_{i+1}) / log(dt_i / dt_{i+1}); NaN where e is inf."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.log(errs[:-1] / errs[1:]) / np.log(np.asarray(dts[:-1]) / np.asarray(dts[1:]))


def first_order(errs: np.ndarray, dts) -> bool:
    """The convergence claim: every observed order within 0.85..1.15 and the error finite.

    Tolerance: for a first-order method e = C dt (1 + D dt + ...), so the observed order is 1 + O(D dt) and
    approaches 1 (measured 0.96 .. 1.004 over the setups; with q1 alone case b gave 0.82 between 1e-3 and 5e-4 s,
    which is why the range starts at 5e-4 s). +-0.15 holds every measured setup and rejects an error that stalls
    at a model difference (order ~ 0) or a diverged run (inf)."""
    p = orders(errs, dts)
    return bool(np.all(np.isfinite(errs)) and np.all((p > 0.85) & (p < 1.15)))


@pytest.mark.parametrize("case, initial", list(SETUPS))
def test_mujoco_loop_converges_to_continuous_loop_first_order(case, initial):
    horizon, dts, c_max = SETUPS[(case, initial)]
    errs = errors_against(LoopSpec(case=case, initial=initial), horizon, dts)
    assert first_order(errs, dts), (errs, orders(errs, dts))
    assert errs[-1] < c_max * dts[-1], errs  # e = C dt with C within twice the measured constant


def test_sampled_loop_diverges_from_rest_where_continuous_loop_does_not():
    """Case a from rest, 10 ms: the continuous loop passes the start-up burst (no escape, |q1| < 0.01 rad) but
    the zero-order-hold loop at dt = 4e-6 s diverges inside it (measured at ~7 ms): a sampling effect."""
    ode = integrate(LoopSpec(case="a", initial="rest"), 0.01)
    assert ode.t_diverged is None and np.max(np.abs(ode.q1)) < 0.01
    t, _, diverged = mujoco_q1("a", "rest", 4e-6, 0.01)
    assert diverged and t[-1] < 0.01


@pytest.mark.parametrize("gain, value", [("c1", 1.5 * 1.05), ("tau3", 0.002), ("tau4", 0.06)])
def test_convergence_check_fails_on_a_mutated_ode(gain, value):
    """The same check (case a from rest, the most sensitive setup) with one gain of the ODE changed: c1 by 5 %,
    the filter constants tau3, tau4 doubled. The error then stalls at the law difference (measured 0.15, 0.36,
    0.57 rad; observed orders |p| < 0.02) instead of halving with dt, so the first-order claim must fail: the
    check is not one that passes whatever the reference says. (From the reference a doubled tau3 is nearly
    invisible, orders 0.92 / 0.87: the filters barely matter on a smooth start.)"""
    horizon, dts, _ = SETUPS[("a", "rest")]
    errs = errors_against(LoopSpec(case="a", initial="rest").with_gains(**{gain: value}), horizon, dts)
    assert not first_order(errs, dts), (errs, orders(errs, dts))


@pytest.mark.parametrize("spec", [LoopSpec(case="a"),
                                  LoopSpec(case="b", bounds="assumption3", theta_bounds=(1e-3, 0.2))],
                         ids=["a", "b_assumption3_projected"])
def test_compiled_right_hand_side_is_the_plain_law(spec):
    """The ODE's right-hand side runs compiled (numba) from the same source as the plain-float law: at 200 random
    states (theta-hat on both sides of the projection interval) every output agrees to 1e-13 relative (both compute
    the same operations in the same order; the compiler may round x**2 as x*x, a last-bit difference), and a wrong
    constant (c3 one index off into the constants array) is seen."""
    from fjr_mujoco import ode_reference as ode
    k = ode._constants(spec)
    kt = tuple(k.tolist())
    rng = np.random.default_rng(5)
    for _ in range(200):
        t = float(rng.uniform(0, 20))
        s = rng.normal(size=7) * [1, 2, 1, 5, 1, 5, 0.1]
        s[6] = rng.choice([5e-4, 0.1, 0.3])
        np.testing.assert_allclose(ode._law(t, s, k), ode._law_of(t, s, kt), rtol=1e-13, atol=1e-300)
    wrong = k.copy()
    wrong[ode._C3] = k[ode._C3 - 1]
    assert not np.allclose(ode._law(1.0, s, wrong), ode._law_of(1.0, s, kt), rtol=1e-6)
    rhs = ode._make_rhs(spec)(1.0, s)
    u = ode._law_of(1.0, s, kt)[0]
    assert rhs[3] == pytest.approx((u - k[ode._B] * s[3] - k[ode._K] * (s[2] - s[0]) - k[ode._DIST] * np.cos(s[2]))
                                   / k[ode._J], rel=1e-13)
