"""Backstepping for any n: the CasADi (automatic differentiation) pieces, the law's one source, against the sympy
code (n = 1..3; _bs_generated.py, an independent derivation kept as this oracle) and against finite differences
(n = 4..7, where no sympy code exists), and the controller on panda_flex."""

from __future__ import annotations

import numpy as np
import pytest

from fjr_mujoco.controllers import _bs_generated as gen
from fjr_mujoco.controllers.backstepping import (
    BacksteppingBounds,
    BacksteppingController,
    BacksteppingGains,
    BacksteppingLaw,
)
from fjr_mujoco.errors import ConfigError

casadi_pieces = pytest.importorskip("fjr_mujoco.controllers._bs_casadi")
if not casadi_pieces.available():
    pytest.skip("CasADi not installed (a dependency of fjr_mujoco: pip install casadi)", allow_module_level=True)
CasadiPieces = casadi_pieces.CasadiPieces

# c1, c2, c3, delta1, k_omega1, gamma, sigma, nu, s, ca2, a0, aq2, asin2, av2, av4 (all terms of phi active), ff
P0 = (1.5, 3.0, 2.5, 0.005, 30.0, 0.00055, 0.0004, 1.0, 1.0, 0.0, 0.1, 1.0, 0.5, 0.2, 0.01, 0.0)


def _with_weights(p, n):
    """The printed x3* (19): ff = 0 (in p) and the link weights W = I appended (params(n))."""
    return (*p, *([1.0] * n))


def _point(rng, n):
    return [rng.normal(size=n) for _ in range(8)], float(rng.uniform(0.05, 1.0))


def _split(flat, layout):
    out, i = {}, 0
    for name, size in layout:
        out[name] = np.asarray(flat[i:i + size], float)
        i += size
    return out


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("s, ca2", [(1.0, 0.0), (-1.0, 0.0), (1.0, 1.0)])
def test_casadi_matches_generated_sympy_code(n, s, ca2):
    """Same expressions, two independent constructions (sympy expansion + CSE vs CasADi AD): agreement to 1e-12
    relative (observed ~1e-14; the pieces reach 1e6 in magnitude, so round-off differs in the last digits)."""
    rng = np.random.default_rng(n)
    p = _with_weights((*P0[:8], s, ca2, *P0[10:]), n)
    c = CasadiPieces(n)
    assert tuple(c.layout) == tuple(gen.META[n]["layout"])
    for _ in range(5):
        a, th = _point(rng, n)
        want = np.array(gen.FUNCTIONS[n](*a, th, p), float)
        got = c(*a, th, p)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))


def _fd_jacobian(c, a, th, p, out_name, arg_index, h=1e-6):
    """Central difference of output ``out_name`` w.r.t. argument ``arg_index`` (0..7: x1..r3), (n, n)."""
    n = c.n
    J = np.empty((n, n))
    for j in range(n):
        ap, am = [v.copy() for v in a], [v.copy() for v in a]
        ap[arg_index][j] += h
        am[arg_index][j] -= h
        J[:, j] = (_split(c(*ap, th, p), c.layout)[out_name] - _split(c(*am, th, p), c.layout)[out_name]) / (2 * h)
    return J


@pytest.mark.parametrize("n", [4, 7])
def test_casadi_jacobians_match_finite_differences(n):
    """d x4*/d x2, d x4*/d x3, d x3*/d x1 and d x4*/d theta-hat against central differences (h = 1e-6; the
    truncation error h^2 |x'''| and round-off eps |x| / h leave ~1e-7 relative; tolerance 1e-5)."""
    rng = np.random.default_rng(10 + n)
    c = CasadiPieces(n)
    P = _with_weights(P0, n)
    a, th = _point(rng, n)
    a = [0.3 * v for v in a]  # moderate state: x4* reaches ~1e4 at unit-size points with these gains
    got = _split(c(*a, th, P), c.layout)
    for out_name, arg, jac in (("x4s", 1, "J4_x2"), ("x4s", 2, "J4_x3"), ("x3s", 0, "J3_x1")):
        fd = _fd_jacobian(c, a, th, P, out_name, arg)
        np.testing.assert_allclose(got[jac].reshape(n, n), fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)))
    h = 1e-6
    fdt = (_split(c(*a, th + h, P), c.layout)["x4s"] - _split(c(*a, th - h, P), c.layout)["x4s"]) / (2 * h)
    np.testing.assert_allclose(got["dx4s_dth"], fdt, rtol=1e-5, atol=1e-5 * np.max(np.abs(fdt)))
    # the check can fail: the x1-Jacobian in place of the x2-Jacobian is far off
    fd = _fd_jacobian(c, a, th, P, "x4s", 1)
    assert not np.allclose(got["J4_x1"].reshape(n, n), fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)))


@pytest.mark.parametrize("n", [4, 7])
def test_a3_is_the_known_part_of_x4_star_rate(n):
    """A3 = dx4*/dx1 x2 + dx4*/dx3 x4 + dx4*/dqd qd' + dx4*/dqd' qd'' + dx4*/dqd'' qd''' (F3 = A3 + J4_x2 x2'):
    the directional derivative of x4* along (x2, ., x4, ., qd', qd'', qd''') with x2 fixed, by central differences."""
    rng = np.random.default_rng(20 + n)
    c = CasadiPieces(n)
    P = _with_weights(P0, n)
    a, th = _point(rng, n)
    a = [0.3 * v for v in a]
    x1, x2, x3, x4, r0, r1, r2, r3 = a
    h = 1e-6

    def x4s(sign):
        d = sign * h
        return _split(c(x1 + d * x2, x2, x3 + d * x4, x4, r0 + d * r1, r1 + d * r2, r2 + d * r3, r3, th, P),
                      c.layout)["x4s"]

    fd = (x4s(1) - x4s(-1)) / (2 * h)
    got = _split(c(*a, th, P), c.layout)["A3"]
    np.testing.assert_allclose(got, fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)))


def test_backend_choice_and_errors():
    """CasADi for every n (the one source); the sympy code is this file's oracle, not a backend."""
    from fjr_mujoco.bounds import PolynomialBounds, polynomial_bounds

    b = polynomial_bounds(PolynomialBounds(q2=1.0), PolynomialBounds(), PolynomialBounds(v2=1.0))
    for n in (1, 2, 3, 5):
        assert BacksteppingLaw(n, b, BacksteppingBounds(b2=1.0), BacksteppingGains()).backend == "casadi"
    with pytest.raises(ConfigError, match="the tests' oracle"):
        BacksteppingLaw(2, b, BacksteppingBounds(b2=1.0), BacksteppingGains(), backend="generated")
    with pytest.raises(ConfigError, match="backend must be one of"):
        BacksteppingLaw(2, b, BacksteppingBounds(b2=1.0), BacksteppingGains(), backend="jax")


def test_backstepping_runs_on_panda_flex():
    """n = 7 end to end: a few steps on panda_flex give finite torques (stability at the paper's gains is not
    claimed: the arm needs the gain separation of docs/theory/derivations.md, see
    docs/results/controller_complexity.md)."""
    from fjr_mujoco.design import design_bounds
    from fjr_mujoco.reference import Sinusoid
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.simulate import simulate

    robot = load_robot("panda_flex")
    d = design_bounds(robot, n_samples=200)
    home = np.asarray(robot.keyframe_link_angles("home"))
    ref = Sinusoid(7, amplitude=0.1, omega=1.0, offset=home)
    ctl = BacksteppingController(7, d.bounding_functions(), BacksteppingBounds(b2=d.b2), reference=ref)
    assert ctl.law.backend == "casadi"
    r = simulate(robot, ctl, ref, duration=20 * float(robot.model.opt.timestep))
    assert r["u"].shape[1] == 7
    assert np.all(np.isfinite(r["u"]))
