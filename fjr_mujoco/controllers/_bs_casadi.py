"""The backstepping law's pieces for any n by automatic differentiation (CasADi), built at run time: the law's one
source, evaluated by :class:`fjr_mujoco.controllers.backstepping.BacksteppingLaw` (:class:`CasadiPieces`) and
written out as numba code by the compiled law (:mod:`fjr_mujoco.compiled.laws.backstepping`).

The same expressions as tools/gen_backstepping.py (sympy, shipped for n = 1..3 in ``_bs_generated.py``, an
independent derivation kept as the tests' oracle), in the same output order and layout:
``tests/test_backstepping_n.py`` checks that the two agree for n = 1..3 and the Jacobians against finite
differences for n = 4..7 (the x3* variants, parameters ff and w: also tests/test_backstepping_variants.py).
Building takes milliseconds (no symbolic expansion: CasADi's SX graph with its own
common subexpressions), where sympy took 3, 12, 38 s for n = 1, 2, 3 and about 10 min for n = 4
(docs/results/controller_complexity.md).
"""

from __future__ import annotations

from functools import cache

import numpy as np

from fjr_mujoco.errors import ConfigError

PARAMS = ("c1", "c2", "c3", "delta1", "k_omega1", "gamma", "sigma", "nu", "s", "ca2",
          "a0", "aq2", "asin2", "av2", "av4", "ff")  # then the n link weights w_0 .. w_{n-1}: params(n)
OUTPUTS = ("z1", "z2", "omega1", "x3s", "dx3s_dth", "J3_x1", "J3_x2", "J3_r0", "J3_r1", "A2", "psi1", "psi2",
           "Psi2", "z3", "x4s", "dx4s_dth", "J4_x1", "J4_x2", "J4_x3", "J4_r0", "J4_r1", "J4_r2", "A3", "Phi")


#: the deflection estimate's parameters (graph ``drive=True``, after the link weights): the leakage sigma_b, then
#: the per-joint gains gb_0 .. gb_{n-1}; the estimate b-hat itself is the input's last n words
DRIVE_PARAMS = ("sb",)


def params(n: int, drive: bool = False) -> tuple[str, ...]:
    """Parameter names for n joints, as tools/gen_backstepping.params: PARAMS, then the link weights w_0 .. w_{n-1}
    of the x3* variants (x3* = ff x1 - W (c2 + 1/2 + omega1 theta-hat) z2, W = diag(w)); with ``drive`` (the
    deflection estimate b-hat, :func:`build`) then sigma_b and the gains gb_0 .. gb_{n-1}."""
    out = PARAMS + tuple(f"w_{i}" for i in range(n))
    return out + DRIVE_PARAMS + tuple(f"gb_{i}" for i in range(n)) if drive else out


def available() -> bool:
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


def _casadi():
    try:
        import casadi
    except ImportError:
        raise ConfigError("backstepping for n > 3 needs CasADi (automatic differentiation): "
                          "pip install casadi (a dependency of fjr_mujoco)") from None
    return casadi


@cache
def build(n: int, outputs: tuple[str, ...] = OUTPUTS, drive: bool = False):
    """(function, layout, shapes): ``function(X)``, X = concatenation of x1, x2, x3, x4, r0, r1, r2, r3 (n each),
    th and p (len(params(n, drive))) [and b-hat (n) with ``drive``], returns the ``outputs`` (default: every output
    of OUTPUTS, in that order) flattened (matrices row-major, as the sympy code) into one vector; layout
    [(name, size)].

    ``drive``: the per-joint deflection estimate b-hat of the real-drive elements (docs/theory/derivations.md,
    "Real-drive elements for backstepping"): x3* += b-hat, and x4* += b-hat' with the known rate
    b-hat' = -gb z2 - sb b-hat (the estimate's update law, cancelled in x4* as the tuning term cancels theta-hat's;
    its dependence on z2 and b-hat then reaches J4 and A3 through the same automatic differentiation). Without it
    the graph is the one built before the real-drive elements, operation for operation (the compiled variants stay
    bit-identical).

    A2 and A3, the Jacobians' products with the known rates, are directional derivatives (``ca.jtimes``: one
    forward sweep) rather than the products of the full Jacobians (n sweeps each), which the outputs J3_* and
    J4_* still give: the same quantity summed in another order (7e-16 relative at n = 3, this machine). A function
    of fewer outputs computes only what they need: the compiled law (fjr_mujoco.compiled.laws.backstepping) asks for
    the pieces it
    reads, 4,534 instructions at n = 7 against 8,618 for every output."""
    ca = _casadi()
    SX = ca.SX
    x1, x2, x3, x4, r0, r1, r2, r3 = (SX.sym(k, n) for k in ("x1", "x2", "x3", "x4", "r0", "r1", "r2", "r3"))
    th = SX.sym("th")
    p = SX.sym("p", len(params(n, drive)))
    c1, c2, c3, delta1, kw1, gamma, sigma, nu, s, ca2, a0, aq2, asin2, av2, av4, ff = (p[i] for i in range(len(PARAMS)))
    w = p[len(PARAMS):len(PARAMS) + n]

    def sq(v):
        return ca.dot(v, v)

    def frob2(J):
        return ca.sumsqr(J)

    z1 = x1 - r0
    z2 = x2 - r1 + (c1 + 1) * z1
    Phi = a0 + aq2 * sq(x1) + asin2 * ca.sumsqr(ca.sin(x1)) + av2 * sq(x2) + av4 * sq(x2) ** 2
    omega1 = Phi / delta1 + kw1
    x3s = ff * x1 - w * ((c2 + 0.5 + omega1 * th) * z2)        # (19) for ff = 0, w = 1; its variants
    if drive:  # the deflection estimate: x3* += b-hat, its known rate b-hat' (cancelled in x4* below)
        sb, gb = p[len(PARAMS) + n], p[len(PARAMS) + n + 1:]
        bh = SX.sym("bh", n)
        x3s = x3s + bh
        bhdot = -gb * z2 - sb * bh
    J3 = {k: ca.jacobian(x3s, v) for k, v in (("x1", x1), ("x2", x2), ("r0", r0), ("r1", r1))}
    dx3 = ca.jacobian(x3s, th)
    A2 = ca.jtimes(x3s, ca.vertcat(x1, r0, r1), ca.vertcat(x2, r1, r2))  # J3_x1 x2 + J3_r0 r1 + J3_r1 r2
    psi1 = frob2(J3["x2"]) * (sq(x3 - ff * x1) + Phi) / (2 * nu)  # |x2'|^2 <= kappa (|x3 - ff x1|^2 + Phi)
    psi2 = sq(A2) / (2 * nu)
    z3 = x3 - x3s
    Psi2 = gamma * omega1 * sq(z2) + gamma * psi1 * sq(z3)
    x4s = -(c3 + 1 + (1 - ca2) * psi2 + psi1 * th) * z3 + s * dx3 * (Psi2 - sigma * th) + ca2 * A2   # (26)
    if drive:
        x4s = x4s + bhdot
    J4 = {k: ca.jacobian(x4s, v) for k, v in (("x1", x1), ("x2", x2), ("x3", x3), ("r0", r0), ("r1", r1),
                                              ("r2", r2))}
    dx4 = ca.jacobian(x4s, th)
    if drive:  # + dx4*/db-hat b-hat': the estimate's rate is known
        A3 = ca.jtimes(x4s, ca.vertcat(x1, x3, r0, r1, r2, bh), ca.vertcat(x2, x4, r1, r2, r3, bhdot))
    else:
        A3 = ca.jtimes(x4s, ca.vertcat(x1, x3, r0, r1, r2), ca.vertcat(x2, x4, r1, r2, r3))  # J4_x1 x2 + ... + J4_r2 r3
    out = {"z1": z1, "z2": z2, "omega1": omega1, "x3s": x3s, "dx3s_dth": dx3, "J3_x1": J3["x1"],
           "J3_x2": J3["x2"], "J3_r0": J3["r0"], "J3_r1": J3["r1"], "A2": A2, "psi1": psi1, "psi2": psi2,
           "Psi2": Psi2, "z3": z3, "x4s": x4s, "dx4s_dth": dx4, "J4_x1": J4["x1"], "J4_x2": J4["x2"],
           "J4_x3": J4["x3"], "J4_r0": J4["r0"], "J4_r1": J4["r1"], "J4_r2": J4["r2"], "A3": A3, "Phi": Phi}
    parts, layout, shapes = [], [], {}
    for k in outputs:
        e = out[k]
        if e.shape == (1, 1) and k in ("omega1", "psi1", "psi2", "Psi2", "Phi"):
            shapes[k] = ()
        else:
            shapes[k] = (n, n) if k.startswith("J") else (n, 1)
        parts.append(ca.vec(e.T))  # row-major, as sympy's Matrix flattening
        layout.append((k, int(e.numel())))
    # one packed input (x1 .. r3, th, p): CasADi's per-argument conversion costs ~25 us each from Python
    X = ca.vertcat(x1, x2, x3, x4, r0, r1, r2, r3, th, p, *((bh,) if drive else ()))
    # cse: CasADi merges identical subexpressions (the same operations on the same operands: same values, ~18 %
    # fewer instructions)
    f = ca.Function(f"bs_n{n}" + ("_drive" if drive else ""), [X], [ca.vertcat(*parts)], {"cse": True})
    return f, tuple(layout), shapes


class CasadiPieces:
    """Callable ``(x1, x2, x3, x4, r0, r1, r2, r3, th, p) -> flat``: every output of :func:`build` for n joints,
    dense, in its layout. Evaluated through CasADi's function buffer (``Function.buffer``: the packed input and the
    nonzeros of the output are numpy arrays the virtual machine reads and writes in place), the same instructions
    as ``function(X)`` without its conversions to and from ``DM`` (about 100 us a call from Python)."""

    def __init__(self, n: int, drive: bool = False):
        self.n, self.drive = n, drive
        self.function, self.layout, self.shapes = build(n, drive=drive)
        sp = self.function.sparsity_out(0)
        self._rows = np.asarray(sp.row(), dtype=np.intp)  # a column: the nonzeros' places in the dense output
        self._size = int(sp.numel())
        self._buffer = None

    def _bind(self):
        self._X = np.empty(self.function.nnz_in(0))
        self._nz = np.empty(self.function.nnz_out(0))
        buf, self._eval = self.function.buffer()
        buf.set_arg(0, memoryview(self._X))
        buf.set_res(0, memoryview(self._nz))
        self._buffer = buf  # holds the views: the arrays must live as long as it

    def __getstate__(self):  # the buffer holds raw views: rebuilt on first use after a copy or pickle
        return {k: v for k, v in self.__dict__.items() if k not in ("_buffer", "_eval", "_X", "_nz")} | {
            "_buffer": None}

    def __call__(self, x1, x2, x3, x4, r0, r1, r2, r3, th, p, bh=None) -> np.ndarray:
        """bh: the deflection estimate b-hat (n,), required for a ``drive`` graph and refused otherwise."""
        if (bh is not None) != self.drive:
            raise ConfigError(f"backstepping pieces: b-hat {'missing for' if self.drive else 'given to'} a graph "
                              f"{'with' if self.drive else 'without'} the deflection estimate")
        if self._buffer is None:
            self._bind()
        parts = (x1, x2, x3, x4, r0, r1, r2, r3, (th,), p) + ((bh,) if self.drive else ())
        np.concatenate(parts, out=self._X)
        self._eval()
        out = np.zeros(self._size)
        out[self._rows] = self._nz
        return out
