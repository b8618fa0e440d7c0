"""Backstepping's pieces for any n in compiled form: the CasADi graph written out as straight-line numba code.

:func:`fjr_mujoco.controllers._bs_casadi.build` gives the law's pieces (z1 .. A3, Phi; the same outputs and layout as
the sympy code of ``_bs_generated.py``) as a CasADi ``SX`` function, which the Python path evaluates with CasADi's
virtual machine. Here the same function is written out by :func:`fjr_mujoco.compiled.sx_numba.numba_source` (one Python
statement per instruction, in CasADi's order) into a module in the cache folder (``FJR_CACHE_DIR``, default
``~/.cache/fjr_mujoco``, under a name hashed from its text), and compiled by numba with its on-disk cache: the first
run for a given n compiles it (about 12 s for n = 7, 8,618 instructions after CasADi's common-subexpression
elimination; 3 s for n = 3), later processes load it. Each operation is the IEEE operation CasADi performs, so the
outputs are bit for bit CasADi's (``tests/test_bs_numba.py``).

The generated module also holds the kernel law ``bs_law`` (the signature of
:class:`~fjr_mujoco.compiled.kernel.Kernel`): it packs
the measurement, the reference and theta-hat into CasADi's input vector (in the kernel's parameter array, after the
room for the pieces; the generated parameters after them are written once by the kernel), evaluates the pieces and
hands them to :func:`bs_finish`. It has no on-disk cache of its own: it is compiled into the control callback,
whose cache key covers this module (a cached ``bs_law`` would keep an old ``bs_finish``). Used by
:func:`backstepping_kernel` for every n (the Python path evaluates this graph with backend
"casadi", n > 3 by default, and the sympy code of the same expressions for n <= 3).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fjr_mujoco.compiled.codegen import cached_module
from fjr_mujoco.compiled.kernel import Kernel, check_options, poly_coeffs
from fjr_mujoco.compiled.laws.dsc import phi_eval
from fjr_mujoco.errors import ConfigError

PIECES = ("z1", "z2", "omega1", "x3s", "dx3s_dth", "psi1", "psi2", "Psi2", "z3", "x4s", "dx4s_dth", "J4_x2",
              "A3", "Phi")  # what bs_finish reads: the compiled graph's only outputs
LAWS = ("corrected", "printed", "knownB")
KNOWN_OPTIONS = ("cancel_a2", "theta_bounds", "rotor_inertia", "x3_law", "link_weight")
BS_SIGNALS = (("z1", 1), ("z2", 1), ("z3", 1), ("z4", 1), ("x3_star", 1), ("x4_star", 1), ("theta_hat", 0),
              ("omega1", 0), ("omega2", 0), ("psi1", 0), ("psi2", 0), ("psi3", 0), ("psi4", 0), ("Psi", 0))
N_GENERATED = 16  # generated scalar parameters (tools/gen_backstepping.PARAMS); the n link weights follow them
N_KERNEL = 13 + len(PIECES)  # kernel scalars (c4 .. hi, phi2[5]) and the piece offsets, after the generated ones



@njit(cache=True, inline="always")
def bs_finish(flat, meas, p, st, u, sig, dt):
    """BacksteppingLaw.evaluate on the generated outputs ``flat`` (an array), then BacksteppingController.advance,
    element by element in the reference's order of operations, with no temporary arrays.
    p: generated parameters [0:16 + n] (ff at 15, the link weights after it), then from b = 16 + n: c4, eps1,
    eps2, b2, law (0 corrected, 1 printed, 2 knownB), bounded, lo, hi, phi2[5] (b + 8: b + 13), offsets of the
    pieces in flat (b + 13: b + 27), B (n) for knownB, room for flat."""
    n = meas.shape[1]
    x1, x3, x4 = meas[0], meas[2], meas[3]
    b = N_GENERATED + n
    o = p[b + 13:b + 27]
    z1_, z2_, om1_, x3s_, dx3_, psi1_, psi2_, Psi2_, z3_, x4s_, dx4_, J4_, A3_, Phi_ = (
        int(o[0]), int(o[1]), int(o[2]), int(o[3]), int(o[4]), int(o[5]), int(o[6]), int(o[7]), int(o[8]),
        int(o[9]), int(o[10]), int(o[11]), int(o[12]), int(o[13]))
    c4, eps1, eps2, b2, law = p[b], p[b + 1], p[b + 2], p[b + 3], int(p[b + 4])
    gamma, sigma, nu, ff = p[5], p[6], p[7], p[15]
    th = st[0]
    ee = 0.0
    dd = 0.0
    z4z4 = 0.0
    cross = 0.0
    for i in range(n):
        e = x1[i] - x3[i]
        ee += e * e
        d = x3[i] - x1[i] if ff != 0.0 else x3[i]  # |x3 - ff x1|^2 of Lemma 2 (evaluate's d3)
        dd += d * d
        z4 = x4[i] - flat[x4s_ + i]
        z4z4 += z4 * z4
        cross += flat[z3_ + i] * flat[dx3_ + i]
    j4 = 0.0
    for i in range(n * n):
        j4 += flat[J4_ + i] ** 2
    psi3 = b2**2 * j4 * (dd + flat[Phi_]) / (2 * nu)
    omega2 = ee / (2 * eps1) + phi_eval(p[b + 8:b + 13], x3, x4) / (2 * eps2) + psi3
    Psi = flat[Psi2_] + gamma * omega2 * z4z4
    thdot = Psi - sigma * th
    ww = 0.0
    aa = 0.0
    for i in range(n):
        w = flat[A3_ + i] + flat[dx4_ + i] * thdot
        ww += w * w
        aa += flat[A3_ + i] * flat[A3_ + i]
    psi4 = 0.0
    if law == 0:
        psi4 = b2**2 * ww / (2 * nu)
        g = -(c4 + 0.5 + psi4 + omega2 * th - gamma * omega2 * cross)
        for i in range(n):
            u[i] = g * (x4[i] - flat[x4s_ + i])
    elif law == 2:
        g = -(c4 + 0.5 + omega2 * th - gamma * omega2 * cross)
        for i in range(n):
            u[i] = g * (x4[i] - flat[x4s_ + i]) + p[b + 27 + i] * (flat[A3_ + i] + flat[dx4_ + i] * thdot)
    else:
        psi4 = b2**2 * aa / (2 * nu)
        psi3bar = psi3 - gamma * psi3 * cross
        g = -(c4 + 0.5 + psi3bar + omega2 * th)
        for i in range(n):
            u[i] = g * (x4[i] - flat[x4s_ + i]) - flat[dx4_ + i] * thdot
    for i in range(n):
        sig[i] = flat[z1_ + i]
        sig[n + i] = flat[z2_ + i]
        sig[2 * n + i] = flat[z3_ + i]
        sig[3 * n + i] = x4[i] - flat[x4s_ + i]
        sig[4 * n + i] = flat[x3s_ + i]
        sig[5 * n + i] = flat[x4s_ + i]
    sig[6 * n] = th
    sig[6 * n + 1] = flat[om1_]
    sig[6 * n + 2] = omega2
    sig[6 * n + 3] = flat[psi1_]
    sig[6 * n + 4] = flat[psi2_]
    sig[6 * n + 5] = psi3
    sig[6 * n + 6] = psi4
    sig[6 * n + 7] = Psi
    decay = np.exp(-sigma * dt)
    th = th * decay + Psi * (1 - decay) / sigma
    if p[b + 5] != 0.0:
        th = min(max(th, p[b + 6]), p[b + 7])
    st[0] = th

def backstepping_kernel(c) -> Kernel:
    """Every law (corrected, printed, knownB) and option (cancel_a2, theta_bounds, x3_law, link_weight) of
    BacksteppingController, for any n: the pieces from CasADi's graph written out as numba code
    (:func:`module`; bit for bit what the Python path evaluates with backend "casadi", n > 3 by
    default), finished by :func:`bs_finish`. Where the Python path evaluates the sympy code (n <= 3 by default)
    the two differ in rounding only (the same expressions, summed in other orders): ``tests/test_fastpath.py``
    bounds it. CasADi's graph, not the sympy code, because it is cheaper compiled: three_link 322 against 448 ns a
    call with the same outputs, 226 ns since the graph computes only the pieces read here, A2 and A3 as directional
    derivatives (this machine)."""
    from fjr_mujoco.controllers.backstepping import BacksteppingOptions
    law = c.law
    if type(c.options) is not BacksteppingOptions:
        raise ConfigError(f"backstepping: options of type {type(c.options).__name__} have no compiled form")
    check_options(c.options, KNOWN_OPTIONS, "backstepping")
    if law.law not in LAWS:
        raise ConfigError(f"backstepping: law {law.law!r} has no compiled form (compiled: {LAWS})")
    n = c.n
    at, offsets = 0, {}
    for name, size in layout(n):
        offsets[name] = at
        at += size
    g = c.gains
    tb = c.options.theta_bounds
    kernel = [g.c4, g.eps1, g.eps2, law.constants.b2, float(LAWS.index(law.law)),
              1.0 if tb is not None else 0.0, *(tb if tb is not None else (0.0, 0.0)),
              *poly_coeffs(law.bounds.phi2, "phi2", "backstepping"), *(float(offsets[k]) for k in PIECES)]
    flat0 = N_GENERATED + n + N_KERNEL + n
    nx = 8 * n + 1 + N_GENERATED + n  # CasADi's packed input (x1 .. r3, theta-hat, parameters)
    x_in = [*np.zeros(8 * n + 1), *law._p]  # its parameters filled once
    p = np.array([*law._p, *kernel, *(law.B if law.B is not None else np.zeros(n)), *np.zeros(at), *x_in],
                 dtype=float)  # + room for flat and for CasADi's input
    poly_coeffs(law.bounds.phi0, "phi0", "backstepping")
    poly_coeffs(law.bounds.phi1, "phi1", "backstepping")
    if len(law._p) != N_GENERATED + n or len(params(n)) != N_GENERATED + n or len(kernel) != N_KERNEL \
            or p.size != flat0 + at + nx:
        raise ConfigError("backstepping: generated parameter vector has an unexpected length")
    fn, key = module(n, (flat0, at, flat0 + at)).bs_law, f"backstepping_casadi{n}"
    return Kernel(key, fn, p, 1, lambda ctl: np.array([ctl.theta_hat]),
                  tuple((nm, (n,) if k else ()) for nm, k in BS_SIGNALS), needs_jerk=True)


_MODULES: dict[int, object] = {}


def source(n: int, offsets: tuple[int, int, int]) -> tuple[str, tuple]:
    """The module text for n joints and the kernel's parameter offsets (flat, its size, X), and the layout."""
    import casadi as ca

    from fjr_mujoco.compiled.sx_numba import numba_source
    from fjr_mujoco.controllers import _bs_casadi

    f, layout, _ = _bs_casadi.build(n, PIECES)
    flat, at, x0 = offsets
    nx = f.nnz_in(0)
    if f.numel_out(0) != at or f.sparsity_in(0).nnz() != f.numel_in(0):
        raise ConfigError(f"backstepping n = {n}: CasADi function sizes do not match the kernel's layout")
    text = f'''"""Generated by compiled.laws.backstepping from CasADi {ca.__version__}: backstepping's pieces, n = {n}.
Do not edit."""
# ruff: noqa
import math

from numba import njit

from fjr_mujoco.compiled.laws.backstepping import bs_finish

N, OFF_FLAT, AT, OFF_X, NX = {n}, {flat}, {at}, {x0}, {nx}


{numba_source(f, "pieces")}

@njit(inline="always")  # no on-disk cache: inlined into the law's entry, whose key covers what it calls
def bs_law(t, meas, ref, p, st, u, sig, dt):
    X = p[OFF_X:OFF_X + NX]
    for r in range(4):
        for i in range(N):
            X[r * N + i] = meas[r, i]
            X[(4 + r) * N + i] = ref[r, i]
    X[8 * N] = st[0]  # the law's parameters follow, written once by backstepping_kernel
    pieces(X, p[OFF_FLAT:OFF_FLAT + AT])
    bs_finish(p[OFF_FLAT:], meas, p, st, u, sig, dt)
'''
    return text, layout


def module(n: int, offsets: tuple[int, int, int]):
    """The compiled module for n joints (``pieces(X, Y)``, ``bs_law``), written to the cache folder and imported
    once per process; ``offsets`` = (start of the pieces in the kernel's parameters, their size, start of X)."""
    key = (n, offsets)
    if key in _MODULES:
        return _MODULES[key]
    import casadi

    text, _ = source(n, offsets)
    mod = cached_module(text, f"fjr_bs_casadi_n{n}", "laws", (casadi.__version__,))
    _MODULES[key] = mod
    return mod


def params(n: int) -> tuple[str, ...]:
    """Names of the law's parameters for n joints (CasADi's packed input after x1 .. r3 and theta-hat)."""
    from fjr_mujoco.controllers import _bs_casadi
    return _bs_casadi.params(n)


def layout(n: int) -> tuple:
    """(name, size) of the pieces for n joints, in output order (as ``_bs_generated.META[n]['layout']``)."""
    from fjr_mujoco.controllers import _bs_casadi
    return _bs_casadi.build(n, PIECES)[1]
