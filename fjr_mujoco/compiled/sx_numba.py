"""CasADi ``SX`` functions written out as straight-line numba code, and the link dynamics evaluated on ``SX``.

Two tools the compiled laws share:

* :func:`numba_source`: a CasADi ``SX`` function's instruction list (``Function.instruction_id/input/output/
  constant``) as the text of one numba function ``name(X, Y)``, one Python statement per instruction in CasADi's
  order. ``X`` holds the function's inputs one after the other (each dense, column-major as CasADi stores them),
  ``Y`` its outputs likewise, structural zeros written as 0.0. Each statement is the IEEE operation CasADi
  performs, so the outputs are CasADi's bit for bit. Used for backstepping's pieces
  (:mod:`fjr_mujoco.compiled.laws.backstepping`)
  and for the model-based baselines' dynamics (:mod:`fjr_mujoco.compiled.laws.baselines`).
* :func:`rnea`, :func:`rnea_dir`, :func:`crba`: the functions of :mod:`fjr_mujoco.compiled.dynamics`, *the same code*
  (their Python bodies, with ``math.sin``/``cos`` bound to CasADi's), run on numpy object arrays of ``SX``
  elements. What they return is the expression graph of that recursion for one model: the model's structural
  entries (:func:`model_symbols`: zeros, and the 0 and +-1 of joint axes and aligned frames) stay numbers, so
  CasADi drops the products with zero and one that a generic loop computes; every other entry becomes a symbol,
  so one compiled function serves every model of the same structure (a perturbed mass, length or inertia changes
  values, not code). Written out by :func:`numba_source`, the RNEA of panda_flex takes 171 ns against the generic
  loop's 729 ns (this machine). The values are the generic loop's up to the order CasADi's common-subexpression
  elimination leaves (``tests/test_fast_baselines.py`` compares both with Pinocchio).
* :func:`factor`, :func:`solve`: L D L^T without pivoting on ``SX``, with reciprocal pivots (the mass matrix is
  symmetric positive definite, for which elimination without pivoting is backward stable).
"""

from __future__ import annotations

import types

import numpy as np

from fjr_mujoco.compiled import dynamics as fd
from fjr_mujoco.errors import ConfigError

_NS: dict | None = None


def _namespace() -> dict:
    """dynamics' globals with every jitted function replaced by its Python body bound to this namespace, and
    ``math`` by CasADi's sin and cos: calling ``ns['rnea']`` on object arrays of SX builds the graph."""
    global _NS
    if _NS is None:
        import casadi as ca
        ns = dict(vars(fd))
        ns["math"] = types.SimpleNamespace(sin=ca.sin, cos=ca.cos)
        for k, v in list(ns.items()):
            f = getattr(v, "py_func", None)
            if f is not None:
                ns[k] = types.FunctionType(f.__code__, ns, f.__name__, f.__defaults__, f.__closure__)
        _NS = ns
    return _NS


def _obj(x) -> np.ndarray:
    out = np.empty(len(x), dtype=object)
    out[:] = list(x)
    return out


def structure(dp: np.ndarray, *extra: np.ndarray) -> tuple[np.ndarray, tuple]:
    """(the values of the entries of dp and of each of ``extra`` (further parameter vectors of the law, e.g. K) that
    are not structural, in order; the structure signature: the structural entries' numbers, None for the others).
    Structural, kept as numbers: n, the parents and the permutation (indices); entries of the joint placements'
    rotations and of the axes that are exactly 0, 1 or -1 (the orientation of aligned frames); every other entry
    that is exactly 0 (an offset along no axis, a centre of mass on the axis, no damping). Physical values, a mass or
    a length of 1 included, are not. The signature is the same for every model the same code serves. Plain numpy:
    what a kernel needs when the code for its structure exists already."""
    n = int(dp[0])
    zero, unit = (0.0,), (0.0, 1.0, -1.0)
    kinds = {1: zero, 2: zero, 3: zero}
    for k in range(n):
        base = fd.HEAD + fd.JOINT * k
        for off in range(1, fd.JOINT):
            orientation = fd.ROT <= off < fd.ROT + 9 or fd.AXIS <= off < fd.AXIS + 3
            kinds[base + off] = unit if orientation else zero
    vals, sig = [], []
    for x, kind in ((dp, kinds), *((x, dict.fromkeys(range(np.size(x)), zero)) for x in extra)):
        for i, v in enumerate(np.asarray(x, dtype=float).ravel().tolist()):
            free = i in kind and v not in kind[i]
            sig.append(None if free else v)
            if free:
                vals.append(v)
    return np.array(vals, dtype=float), tuple(sig)


def model_symbols(dp: np.ndarray, *extra: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], list, np.ndarray, tuple]:
    """(dp as an object array with a symbol for each entry that is not structural (:func:`structure`), each of
    ``extra`` likewise, the symbols, their values, the structure signature)."""
    import casadi as ca
    vals, sig = structure(dp, *extra)
    syms, at, out = [], 0, []
    for x in (dp, *extra):
        o = _obj(np.asarray(x, dtype=float).ravel())
        for i in range(o.size):
            if sig[at + i] is None:
                o[i] = ca.SX.sym(f"m{len(syms)}")
                syms.append(o[i])
        at += o.size
        out.append(o)
    return out[0], out[1:], syms, vals, sig


def _ws(n: int) -> np.ndarray:
    w = np.empty(fd.workspace_size(n), dtype=object)
    w[:] = 0.0
    return w


def rnea(dp, q, v, a, gravity: bool = True) -> list:
    """tau(q, v, a) (n SX) by :func:`fjr_mujoco.compiled.dynamics.rnea` on dp (from :func:`model_symbols`)."""
    n = int(dp[0])
    tau = np.empty(n, dtype=object)
    _namespace()["rnea"](dp, _ws(n), _obj(q), _obj(v), _obj(a), tau, gravity)
    return list(tau)


def rnea_dir(dp, q, v, a, dq, dv, da) -> tuple[list, list]:
    """(tau, its directional derivative) (n SX each) by :func:`fjr_mujoco.compiled.dynamics.rnea_dir`."""
    n = int(dp[0])
    tau, dtau = np.empty(n, dtype=object), np.empty(n, dtype=object)
    _namespace()["rnea_dir"](dp, _ws(n), _obj(q), _obj(v), _obj(a), _obj(dq), _obj(dv), _obj(da), tau, dtau)
    return list(tau), list(dtau)


def crba(dp, q) -> list[list]:
    """M(q) (n x n nested list of SX) by :func:`fjr_mujoco.compiled.dynamics.crba`."""
    n = int(dp[0])
    M = np.empty((n, n), dtype=object)
    _namespace()["crba"](dp, _ws(n), _obj(q), M)
    return [list(r) for r in M]


def factor(M: list[list]) -> tuple[list[list], list]:
    """M = L D L^T (M n x n symmetric, read from its lower triangle; no pivoting): (L's multipliers below the
    diagonal as rows of a nested list, 1 / D's entries). About half the multiply-adds of an LU (n^3/6 against
    n^3/3: 56 against 91 at n = 7), and one division per pivot instead of one per multiplier: the divisions lie on
    the chain from M to the solution, each ~13 cycles."""
    n = len(M)
    L = [[M[r][c] for c in range(r + 1)] for r in range(n)]  # working copy of the lower triangle
    inv = [None] * n
    for k in range(n):
        inv[k] = 1.0 / L[k][k]
        col = {r: L[r][k] for r in range(k + 1, n)}  # D_k L_rk
        for r in range(k + 1, n):
            L[r][k] = col[r] * inv[k]  # L_rk
        for r in range(k + 1, n):
            for c in range(k + 1, r + 1):
                L[r][c] = L[r][c] - L[r][k] * col[c]  # M_rc - L_rk D_k L_ck
    return L, inv


def solve(ld: tuple[list[list], list], b: list) -> list:
    """x = M^-1 b from :func:`factor`'s output (L y = b, z = D^-1 y, L^T x = z)."""
    L, inv = ld
    n = len(L)
    x = list(b)
    for r in range(n):
        s = x[r]
        for c in range(r):
            s = s - L[r][c] * x[c]
        x[r] = s
    for r in range(n):
        x[r] = x[r] * inv[r]
    for r in range(n - 1, -1, -1):
        s = x[r]
        for c in range(r + 1, n):
            s = s - L[c][r] * x[c]
        x[r] = s
    return x


def numba_source(f, name: str, *, cache: bool = True, paired: tuple[int, ...] = (), contract: bool = False) -> str:
    """The text of ``@njit def name(X, Y)`` evaluating the CasADi SX function ``f`` (see the module docstring).

    ``paired``: evaluate ``f`` at two points at once, on two-lane vectors (:mod:`fjr_mujoco.compiled.f64x2`): the
    inputs at
    these flat positions of X differ between the points, lane 1's values following f's inputs (X[nx + k] for the
    k-th position, nx = f's input words); every other input is the same for both. Output word r of point 0 goes to
    Y[2 r], of point 1 to Y[2 r + 1]. Each lane is the scalar function's arithmetic, bit for bit.

    ``contract``: let LLVM fuse a product and the sum it feeds into one fused multiply-add where the CPU has it
    (numba's ``fastmath={"contract"}``, no other fast-math licence): the same operations, each fused pair rounded
    once instead of twice, so the outputs are CasADi's to rounding, not bit for bit. Paired and scalar code are
    different graphs to LLVM and may fuse different pairs; each packed operation still treats both lanes alike, so
    the paired form stays one function of each lane's point."""
    import casadi as ca
    at_in = np.cumsum([0] + [f.numel_in(i) for i in range(f.n_in())])
    at_out = np.cumsum([0] + [f.numel_out(i) for i in range(f.n_out())])
    lane1 = {int(x): int(at_in[-1]) + k for k, x in enumerate(paired)}
    if len(lane1) != len(paired) or any(not 0 <= x < at_in[-1] for x in lane1):
        raise ConfigError(f"{name}: paired input positions {paired} are not distinct positions of X (0 .. "
                          f"{at_in[-1] - 1})")
    if not paired:  # scalars: each instruction one Python statement
        unary = {ca.OP_NEG: "-{0}", ca.OP_SQ: "{0} * {0}", ca.OP_TWICE: "2.0 * {0}", ca.OP_SIN: "math.sin({0})",
                 ca.OP_COS: "math.cos({0})", ca.OP_ASSIGN: "{0}", ca.OP_INV: "1.0 / {0}",
                 ca.OP_SQRT: "math.sqrt({0})"}
        binary = {op: "{0} " + sym + " {1}" for op, sym in ((ca.OP_ADD, "+"), (ca.OP_SUB, "-"), (ca.OP_MUL, "*"),
                                                            (ca.OP_DIV, "/"))}

        def load(x: int) -> str:
            return f"X[{x}]"

        def const(c: float) -> str:
            return repr(c)

        def store(y: int, w: str) -> list[str]:
            return [f"    Y[{y}] = {w}"]
    else:  # the same operations on vectors: packed where SSE2 has the operation, lane by lane otherwise
        def lanewise(fn: str) -> str:
            return f"_pair({fn}(_lo({{0}})), {fn}(_hi({{0}})))"
        unary = {ca.OP_NEG: "_neg({0})", ca.OP_SQ: "_mul({0}, {0})", ca.OP_TWICE: "_mul(_splat(2.0), {0})",
                 ca.OP_SIN: lanewise("math.sin"), ca.OP_COS: lanewise("math.cos"), ca.OP_ASSIGN: "{0}",
                 ca.OP_INV: "_div(_splat(1.0), {0})", ca.OP_SQRT: lanewise("math.sqrt")}
        binary = {ca.OP_ADD: "_add({0}, {1})", ca.OP_SUB: "_sub({0}, {1})", ca.OP_MUL: "_mul({0}, {1})",
                  ca.OP_DIV: "_div({0}, {1})"}

        def load(x: int) -> str:
            return f"_pair(X[{x}], X[{lane1[x]}])" if x in lane1 else f"_splat(X[{x}])"

        def const(c: float) -> str:
            return f"_splat({c!r})"

        def store(y: int, w: str) -> list[str]:
            return [f"    Y[{2 * y}] = _lo({w})", f"    Y[{2 * y + 1}] = _hi({w})"]
    for i in range(f.n_in()):
        if f.sparsity_in(i).nnz() != f.numel_in(i):
            raise ConfigError(f"{name}: input {i} of the CasADi function is sparse; a dense input is expected")
    rows = [[int(r) for r in f.sparsity_out(k).find()] for k in range(f.n_out())]
    zeros = [at_out[k] + r for k in range(f.n_out()) for r in sorted(set(range(f.numel_out(k))) - set(rows[k]))]
    body = [f"    Y[{y}] = 0.0" for z in zeros for y in ((2 * z, 2 * z + 1) if paired else (z,))]  # structural
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            body.append(f"    w{o[0]} = {load(int(at_in[i[0]] + i[1]))}")
        elif op == ca.OP_OUTPUT:
            body += store(at_out[o[0]] + rows[o[0]][o[1]], f"w{i[0]}")
        elif op == ca.OP_CONST:
            body.append(f"    w{o[0]} = {const(float(f.instruction_constant(k)))}")
        elif op in binary:
            body.append(f"    w{o[0]} = " + binary[op].format(f"w{i[0]}", f"w{i[1]}"))
        elif op in unary:
            body.append(f"    w{o[0]} = " + unary[op].format(f"w{i[0]}"))
        else:
            raise ConfigError(f"{name}: CasADi instruction {op} has no compiled form")
    if not body:
        body = ["    pass"]
    opts = 'cache=True, error_model="numpy"' if cache else 'error_model="numpy"'
    if contract:
        opts += ', fastmath={"contract"}'
    return f"@njit({opts})\ndef {name}(X, Y):\n" + "\n".join(body) + "\n"


#: the import line a module holding :func:`numba_source`'s paired functions needs
PAIRED_IMPORTS = ("from fjr_mujoco.compiled.f64x2 import add as _add, div as _div, hi as _hi, lo as _lo, mul as _mul, "
                  "neg as _neg, pair as _pair, splat as _splat, sub as _sub")


def sizes(f, paired: tuple[int, ...] = ()) -> tuple[int, int]:
    """(words of X, words of Y) of :func:`numba_source`'s function for ``f`` (with ``paired``)."""
    nx, ny = sum(f.numel_in(i) for i in range(f.n_in())), sum(f.numel_out(i) for i in range(f.n_out()))
    return (nx + len(paired), 2 * ny) if paired else (nx, ny)
