"""fjr_mujoco.compiled.sx_numba: the link dynamics evaluated on CasADi SX, and SX functions written out as numba code.

The graphs are fast_dynamics' own code run on SX, with the model's structural entries folded; what can differ from
the generic loops is the order CasADi's common-subexpression elimination leaves, i.e. rounding: the measured
difference on every shipped model is <= 4e-15 relative (this machine), asserted at TOL = 1e-12 of the largest
value, which a model parameter off by 1e-6 relative (the mutation test) misses by six orders of magnitude. The
written-out code must give CasADi's numbers bit for bit (the same IEEE operations in the same order), and so must
each lane of the code that evaluates a function at two points at once (fjr_mujoco.compiled.f64x2).
"""

from __future__ import annotations

import numpy as np
import pytest

casadi = pytest.importorskip("casadi")
ca = casadi

from fjr_mujoco.compiled import dynamics as fd  # noqa: E402
from fjr_mujoco.compiled import sx_numba as sxn  # noqa: E402
from fjr_mujoco.compiled.codegen import cached_module  # noqa: E402
from fjr_mujoco.controllers.nominal import NominalModel  # noqa: E402
from fjr_mujoco.robot import available_models, load_robot  # noqa: E402

TOL = 1e-12  # module docstring


def _nominal(name: str):
    nm = NominalModel(load_robot(name))
    return nm.n, fd.model_params(nm.dyn.model, nm.dyn._perm)


@pytest.fixture(scope="module", params=available_models())
def model(request):
    return _nominal(request.param)


def _graphs(n, dp0):
    """(CasADi function of q, v, a, dq, dv, da and the model's symbols -> rnea, rnea_dir's derivative, M row-major;
    the symbol values)."""
    dp, _, syms, vals, _ = sxn.model_symbols(dp0)
    x = [ca.SX.sym(k, n) for k in ("q", "v", "a", "dq", "dv", "da")]
    q, v, a, dq, dv, da = (ca.vertsplit(e) for e in x)
    tau = sxn.rnea(dp, q, v, a, True)
    _, dtau = sxn.rnea_dir(dp, q, v, a, dq, dv, da)
    M = sxn.crba(dp, q)
    P = ca.vertcat(*syms) if syms else ca.SX(0, 1)
    f = ca.Function("f", [*x, P], [ca.vertcat(*tau), ca.vertcat(*dtau), ca.vertcat(*[e for r in M for e in r])],
                    {"cse": True})
    return f, vals


def _generic(n, dp, args):
    ws = np.zeros(fd.workspace_size(n))
    tau, t2, dtau, M = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, n))
    fd.rnea(dp, ws, *args[:3], tau, True)
    fd.rnea_dir(dp, ws, *args, t2, dtau)
    fd.crba(dp, ws, args[0], M)
    return tau, dtau, M.ravel()


def test_graphs_are_the_generic_loops(model):
    """RNEA, its directional derivative and CRBA on SX equal fast_dynamics' loops at random states (TOL)."""
    n, dp = model
    f, vals = _graphs(n, dp)
    rng = np.random.default_rng(3)
    for _ in range(5):
        args = [rng.uniform(-2, 2, n) for _ in range(6)]
        got = [np.asarray(y).ravel() for y in f(*args, vals)]
        for g, w in zip(got, _generic(n, dp, args), strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=TOL * max(1.0, float(np.max(np.abs(w)))))


def test_wrong_symbol_value_is_caught():
    """The comparison can fail: a parameter off by 1e-6 relative, one at a time: the last link's mass, the I_o zz of
    every link and the length of link 2 (joint 3's placement). (Some parameters enter nothing here: the masses of
    links 1 and 2, whose joint frames' origins lie on the first, vertical axis, so only their h and I_o act, and the
    heights of joints 1 and 2 along that axis.)"""
    nm = NominalModel(load_robot("three_link"))
    n, dp = nm.n, fd.model_params(nm.dyn.model, nm.dyn._perm)
    f, vals = _graphs(n, dp)
    at = [i for i, s in enumerate(sxn.model_symbols(dp)[-1]) if s is None]
    row = [fd.HEAD + fd.JOINT * k for k in range(n)]
    picks = [row[2] + fd.MASS, *(r + fd.IO + 8 for r in row), row[2] + fd.POS]
    args = [np.full(n, 0.3) for _ in range(6)]
    want = _generic(n, dp, args)
    for i in picks:
        assert i in at, f"parameter {i} is not a symbol"
        bad = vals.copy()
        bad[at.index(i)] *= 1 + 1e-6
        got = [np.asarray(y).ravel() for y in f(*args, bad)]
        err = max(float(np.max(np.abs(g - w))) / max(1.0, float(np.max(np.abs(w)))) for g, w in
                  zip(got, want, strict=True))
        assert err > 100 * TOL, f"parameter {i} (value {dp[i]}) changed nothing"


def test_structure_is_kept_and_values_are_not():
    """A mass of exactly 1 is a symbol (perturbable without new code); a zero offset and a unit axis are folded."""
    nm = NominalModel(load_robot("two_link_planar"))
    dp = fd.model_params(nm.dyn.model, nm.dyn._perm)
    *_, vals, sig = sxn.model_symbols(dp)
    mass = fd.HEAD + fd.JOINT * (nm.n - 1) + fd.MASS
    assert dp[mass] == 1.0 and sig[mass] is None
    axis = dp[fd.HEAD + fd.AXIS:fd.HEAD + fd.AXIS + 3]
    assert all(s == a for s, a in zip(sig[fd.HEAD + fd.AXIS:fd.HEAD + fd.AXIS + 3], axis, strict=True))
    heavier = dp.copy()
    heavier[mass] = 1.3
    assert sxn.model_symbols(heavier)[-1] == sig


def test_numba_source_is_casadi_bit_for_bit(model):
    """The written-out function gives CasADi's outputs exactly, every output (structural zeros included)."""
    n, dp = model
    f, vals = _graphs(n, dp)
    text = "import math\n\nfrom numba import njit\n\n\n" + sxn.numba_source(f, "g")
    mod = cached_module(text, "fjr_test_sx", "laws")
    nx, ny = sxn.sizes(f)
    rng = np.random.default_rng(5)
    for _ in range(3):
        args = [rng.uniform(-2, 2, n) for _ in range(6)]
        X = np.concatenate([*args, vals])
        assert X.size == nx
        Y = np.full(ny, np.nan)
        mod.g(X, Y)
        want = np.concatenate([np.asarray(y).ravel() for y in f(*args, vals)])
        np.testing.assert_array_equal(Y, want)


def test_paired_source_is_two_scalar_calls_bit_for_bit(model):
    """numba_source(paired=...): both lanes give CasADi's outputs at their own point exactly (the lane-wise vector
    arithmetic is the scalar IEEE arithmetic), with the paired inputs (here all of q and dv) differing between the
    points and the others shared. A lane reading the wrong point's input fails this at the first output."""
    n, dp = model
    f, vals = _graphs(n, dp)
    paired = (*range(n), *range(4 * n, 5 * n))  # q and dv
    text = "import math\n\nfrom numba import njit\n\n" + sxn.PAIRED_IMPORTS + "\n\n\n" + sxn.numba_source(
        f, "g2", paired=paired)
    mod = cached_module(text, "fjr_test_sx_paired", "laws")
    nx, ny = sxn.sizes(f)
    assert sxn.sizes(f, paired) == (nx + 2 * n, 2 * ny)
    rng = np.random.default_rng(6)
    for _ in range(3):
        args = [rng.uniform(-2, 2, n) for _ in range(6)]
        other = [rng.uniform(-2, 2, n), args[4] + 0.5]  # q and dv of the second point
        X = np.concatenate([*args, vals, *other])
        Y = np.full(2 * ny, np.nan)
        mod.g2(X, Y)
        second = [other[0], *args[1:4], other[1], args[5]]
        for lane, point in ((0, args), (1, second)):
            want = np.concatenate([np.asarray(y).ravel() for y in f(*point, vals)])
            np.testing.assert_array_equal(Y[lane::2], want)


@pytest.fixture(scope="module", params=[m for m in available_models() if m != "panda_flex"])
def small_model(request):
    """The shipped models but panda_flex, whose contracted graphs cost 12 s of cold compile here (its contracted
    feedback linearisation is held to the Python law in tests/test_fast_baselines.py)."""
    return _nominal(request.param)


def test_contracted_source_is_casadi_to_rounding_and_its_lanes_are_one_function(small_model):
    """numba_source(contract=True): LLVM may fuse a product and the sum it feeds, so the outputs are CasADi's to
    rounding (each fused pair saves one rounding of <= 2^-53 relative; the graphs stay within TOL of the largest
    value), for the scalar and the paired form. Scalar and paired code are different graphs to LLVM and may fuse
    different pairs (seen: 1 ulp apart on single_link), but each packed operation treats both lanes alike, so the
    paired form is one function of each lane's point: the points swapped, the lanes swap, bit for bit (what the
    central difference over its two ends needs)."""
    n, dp = small_model
    f, vals = _graphs(n, dp)
    paired = (*range(n), *range(4 * n, 5 * n))
    text = ("import math\n\nfrom numba import njit\n\n" + sxn.PAIRED_IMPORTS + "\n\n\n"
            + sxn.numba_source(f, "g", contract=True) + "\n\n" + sxn.numba_source(f, "g2", paired=paired,
                                                                                    contract=True))
    mod = cached_module(text, "fjr_test_sx_contract", "laws")
    nx, ny = sxn.sizes(f)
    rng = np.random.default_rng(7)
    for _ in range(3):
        args = [rng.uniform(-2, 2, n) for _ in range(6)]
        other = [rng.uniform(-2, 2, n), args[4] + 0.5]
        second = [other[0], *args[1:4], other[1], args[5]]
        Y2, Ys = np.full(2 * ny, np.nan), np.full(2 * ny, np.nan)
        mod.g2(np.concatenate([*args, vals, *other]), Y2)
        mod.g2(np.concatenate([*second, vals, args[0], args[4]]), Ys)  # the points swapped
        np.testing.assert_array_equal(Ys[0::2], Y2[1::2])
        np.testing.assert_array_equal(Ys[1::2], Y2[0::2])
        for lane, point in ((0, args), (1, second)):
            Y = np.full(ny, np.nan)
            mod.g(np.concatenate([*point, vals]), Y)
            want = np.concatenate([np.asarray(y).ravel() for y in f(*point, vals)])
            scale = max(1.0, float(np.max(np.abs(want))))
            assert float(np.max(np.abs(Y - want))) <= TOL * scale
            assert float(np.max(np.abs(Y2[lane::2] - want))) <= TOL * scale
    assert 'fastmath={"contract"}' in text and 'fastmath={"contract"}' not in sxn.numba_source(f, "g")


def test_contract_licenses_contraction_only():
    """The LLVM IR of a contracted function carries the 'contract' flag on its floating-point operations and no
    other fast-math flag (reassociation, no-NaN, ... would change results beyond one rounding per fused pair)."""
    x = ca.SX.sym("x", 3)
    f = ca.Function("f", [x], [x[0] * x[1] + x[2]])
    ns: dict = {}
    exec("import math\nfrom numba import njit\n" + sxn.numba_source(f, "g", cache=False, contract=True), ns)
    g = ns["g"]
    Y = np.zeros(1)
    g(np.array([3.0, 5.0, 7.0]), Y)
    assert Y[0] == 22.0
    ir = g.inspect_llvm(g.signatures[0])
    ops = [ln for ln in ir.splitlines() if " fmul " in ln or " fadd " in ln]
    assert ops and all(" contract double" in ln for ln in ops), ops
    assert not any(flag in ln for ln in ops for flag in (" fast ", " reassoc", " nnan", " ninf", " nsz", " arcp",
                                                        " afn"))


def test_paired_positions_are_checked():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [x * 2])
    for bad in ((0, 0), (2,), (-1,)):
        with pytest.raises(Exception, match="paired input positions"):
            sxn.numba_source(f, "f", paired=bad)


def test_unknown_instruction_is_refused():
    x = ca.SX.sym("x")
    with pytest.raises(Exception, match="no compiled form"):
        sxn.numba_source(ca.Function("f", [x], [ca.atan2(x, 2.0)]), "f")
