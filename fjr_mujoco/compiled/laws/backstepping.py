"""Backstepping's pieces for any n in compiled form: the CasADi graph written out as straight-line numba code.

:func:`fjr_mujoco.controllers._bs_casadi.build` gives the law's pieces (z1 .. A3, Phi) as a CasADi ``SX`` function:
the law's one source, which the Python law evaluates with CasADi's virtual machine for every n. Here the same
function is written out by :func:`fjr_mujoco.compiled.sx_numba.numba_source` (one Python statement per instruction,
in CasADi's order) into a module in the cache folder (``FJR_CACHE_DIR``, default ``~/.cache/fjr_mujoco``, under a
name hashed from its text), and compiled by numba with its on-disk cache: the first run for a given n compiles it
(about 12 s for n = 7, 8,618 instructions after CasADi's common-subexpression elimination; 3 s for n = 3), later
processes load it. Each operation is the IEEE operation CasADi performs, so the outputs are bit for bit CasADi's
(``tests/test_bs_numba.py``).

The generated module also holds the kernel law ``bs_law`` (the signature of
:class:`~fjr_mujoco.compiled.kernel.Kernel`): it packs
the measurement, the reference and theta-hat into CasADi's input vector (in the kernel's parameter array, after the
room for the pieces; the generated parameters after them are written once by the kernel), evaluates the pieces and
hands them to :func:`bs_finish`. It has no on-disk cache of its own: it is compiled into the control callback,
whose cache key covers this module (a cached ``bs_law`` would keep an old ``bs_finish``). Used by
:func:`backstepping_kernel` for every n.

The kernel's parameters, states and signals are the named layouts :data:`PARAMS`, :data:`STATE` and
:data:`SIGNALS` (:mod:`fjr_mujoco.compiled.slots`); after PARAMS come the pieces' block (its size is not affine
in n: the n x n Jacobian) and CasADi's packed input :data:`INPUT`, whose places the generated ``bs_law`` gets as
constants.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fjr_mujoco.compiled.codegen import cached_module
from fjr_mujoco.compiled.kernel import Kernel, check_options, poly_coeffs
from fjr_mujoco.compiled.laws.dsc import phi_eval
from fjr_mujoco.compiled.slots import Layout, N, at
from fjr_mujoco.controllers import _bs_casadi
from fjr_mujoco.errors import ConfigError

PIECES = ("z1", "z2", "omega1", "x3s", "dx3s_dth", "psi1", "psi2", "Psi2", "z3", "x4s", "dx4s_dth", "J4_x2",
          "A3", "Phi")  # what bs_finish reads: the compiled graph's only outputs
N_PIECES = len(PIECES)
LAWS = ("corrected", "printed", "knownB")
KNOWN_OPTIONS = ("cancel_a2", "theta_bounds", "rotor_inertia", "x3_law", "link_weight", "spring_feedforward",
                 "bias_gain", "bias_leakage", "bias_bound", "bias_init", "saturation_freeze", "rotor_gain")

#: the law's parameters of CasADi's graph (``_bs_casadi.params(n)``: its scalars, then the link weights w)
GRAPH_PARAMS = tuple((k, 1) for k in _bs_casadi.PARAMS) + (("w", N),)
#: the kernel's parameters: the graph's, then what bs_finish reads (the gain c4, eps1, eps2, b2, the law's index
#: in LAWS, theta-hat's projection, phi2's polynomial coefficients, where each of PIECES starts in the pieces'
#: block, in PIECES order, and B of knownB). Then, outside the layout (sizes not affine in n), the block the
#: pieces are written to and CasADi's input INPUT.
#: Then the real-drive elements (BacksteppingOptions): K^ of spring_feedforward, the rating of saturation_freeze,
#: gamma_b of bias_gain, their on flags, the leakage sigma_b and bias_bound.
PARAMS = Layout("backstepping parameters", GRAPH_PARAMS + (
    ("c4", 1), ("eps1", 1), ("eps2", 1), ("b2", 1), ("law", 1), ("bounded", 1), ("lo", 1), ("hi", 1),
    ("phi2", 5), ("pieces", len(PIECES)), ("B", N),
    ("k_spring", N), ("u_rated", N), ("gamma_b", N), ("spring", 1), ("freeze", 1), ("bias", 1),
    ("bias_leakage", 1), ("bias_bounded", 1), ("bias_bound", 1), ("c4j", N)))  # c4j: c4 per joint (rotor_gain)
#: CasADi's packed input (_bs_casadi.build): x1 .. x4, r0 .. r3, theta-hat, the graph's parameters
INPUT = Layout("backstepping CasADi input", tuple((k, N) for k in ("x1", "x2", "x3", "x4", "r0", "r1", "r2", "r3"))
               + (("th", 1),) + GRAPH_PARAMS)
#: the graph with the deflection estimate (``_bs_casadi.build(drive=True)``): its parameters sigma_b, gamma_b after
#: the link weights, then b-hat
GRAPH_PARAMS_DRIVE = GRAPH_PARAMS + (("sb", 1), ("gb", N))
INPUT_DRIVE = Layout("backstepping CasADi input (deflection estimate)", INPUT.fields[:-len(GRAPH_PARAMS)]
                     + GRAPH_PARAMS_DRIVE + (("bh", N),))
STATE = Layout("backstepping states", (("theta_hat", 1), ("bias_hat", N)))
#: the logged signals; then bias_hat (n) with the deflection estimate on and adaptation_frozen with
#: saturation_freeze
SIGNALS = Layout("backstepping signals", (
    ("z1", N), ("z2", N), ("z3", N), ("z4", N), ("x3_star", N), ("x4_star", N), ("theta_hat", 1), ("omega1", 1),
    ("omega2", 1), ("psi1", 1), ("psi2", 1), ("psi3", 1), ("psi4", 1), ("Psi", 1)))

P_GAMMA, P_SIGMA, P_NU, P_FF = (PARAMS.slot(k) for k in ("gamma", "sigma", "nu", "ff"))
P_C4, P_EPS1, P_EPS2, P_B2, P_LAW, P_BOUNDED, P_LO, P_HI, P_PHI2, P_PIECES, P_B = (
    PARAMS.at(k) for k in ("c4", "eps1", "eps2", "b2", "law", "bounded", "lo", "hi", "phi2", "pieces", "B"))
(P_K_SPRING, P_U_RATED, P_GAMMA_B, P_SPRING, P_FREEZE, P_BIAS, P_LEAK, P_BIAS_BOUNDED, P_BIAS_BOUND, P_C4J) = (
    PARAMS.at(k) for k in ("k_spring", "u_rated", "gamma_b", "spring", "freeze", "bias", "bias_leakage",
                           "bias_bounded", "bias_bound", "c4j"))
S_THETA = STATE.slot("theta_hat")
S_BIAS = STATE.slot("bias_hat")
(G_Z1, G_Z2, G_Z3, G_Z4, G_X3S, G_X4S, G_THETA, G_OMEGA1, G_OMEGA2, G_PSI1, G_PSI2, G_PSI3, G_PSI4, G_PSI) = (
    SIGNALS.at(k) for k in SIGNALS.names)
G_EXTRA = SIGNALS.end()


@njit(cache=True, inline="always")
def bs_finish(flat, meas, p, st, u, sig, dt):
    """BacksteppingLaw.evaluate on the generated outputs ``flat`` (an array), then BacksteppingController.advance,
    element by element in the reference's order of operations, with no temporary arrays. p, st, sig: the layouts
    PARAMS, STATE and SIGNALS."""
    n = meas.shape[1]
    x1, x3, x4 = meas[0], meas[2], meas[3]
    po = at(P_PIECES, n)
    o = p[po:po + N_PIECES]
    z1_, z2_, om1_, x3s_, dx3_, psi1_, psi2_, Psi2_, z3_, x4s_, dx4_, J4_, A3_, Phi_ = (  # PIECES' order
        int(o[0]), int(o[1]), int(o[2]), int(o[3]), int(o[4]), int(o[5]), int(o[6]), int(o[7]), int(o[8]),
        int(o[9]), int(o[10]), int(o[11]), int(o[12]), int(o[13]))
    eps1, eps2, b2, law = p[at(P_EPS1, n)], p[at(P_EPS2, n)], p[at(P_B2, n)], int(p[at(P_LAW, n)])  # c4: c4j below
    gamma, sigma, nu, ff = p[P_GAMMA], p[P_SIGMA], p[P_NU], p[P_FF]
    th = st[S_THETA]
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
    phi2 = at(P_PHI2, n)
    omega2 = ee / (2 * eps1) + phi_eval(p[phi2:phi2 + 5], x3, x4) / (2 * eps2) + psi3
    Psi = flat[Psi2_] + gamma * omega2 * z4z4
    thdot = Psi - sigma * th
    ww = 0.0
    aa = 0.0
    for i in range(n):
        w = flat[A3_ + i] + flat[dx4_ + i] * thdot
        ww += w * w
        aa += flat[A3_ + i] * flat[A3_ + i]
    psi4 = 0.0
    c4j = at(P_C4J, n)  # c4 per joint (BacksteppingOptions.rotor_gain; else c4 in every word): the same arithmetic
    if law == 0:
        psi4 = b2**2 * ww / (2 * nu)
        for i in range(n):
            g = -(p[c4j + i] + 0.5 + psi4 + omega2 * th - gamma * omega2 * cross)
            u[i] = g * (x4[i] - flat[x4s_ + i])
    elif law == 2:
        B = at(P_B, n)
        for i in range(n):
            g = -(p[c4j + i] + 0.5 + omega2 * th - gamma * omega2 * cross)
            u[i] = g * (x4[i] - flat[x4s_ + i]) + p[B + i] * (flat[A3_ + i] + flat[dx4_ + i] * thdot)
    else:
        psi4 = b2**2 * aa / (2 * nu)
        psi3bar = psi3 - gamma * psi3 * cross
        for i in range(n):
            g = -(p[c4j + i] + 0.5 + psi3bar + omega2 * th)
            u[i] = g * (x4[i] - flat[x4s_ + i]) - flat[dx4_ + i] * thdot
    spring, freeze, bias = p[at(P_SPRING, n)] != 0.0, p[at(P_FREEZE, n)] != 0.0, p[at(P_BIAS, n)] != 0.0
    saturated = False
    for i in range(n):
        if spring:  # BacksteppingOptions.spring_feedforward: u += K^ (x3 - x1)
            u[i] = u[i] + p[at(P_K_SPRING, n) + i] * (x3[i] - x1[i])
        if freeze and abs(u[i]) >= p[at(P_U_RATED, n) + i]:  # BacksteppingOptions.saturation_freeze
            saturated = True
    for i in range(n):
        sig[at(G_Z1, n) + i] = flat[z1_ + i]
        sig[at(G_Z2, n) + i] = flat[z2_ + i]
        sig[at(G_Z3, n) + i] = flat[z3_ + i]
        sig[at(G_Z4, n) + i] = x4[i] - flat[x4s_ + i]
        sig[at(G_X3S, n) + i] = flat[x3s_ + i]
        sig[at(G_X4S, n) + i] = flat[x4s_ + i]
    sig[at(G_THETA, n)] = th
    sig[at(G_OMEGA1, n)] = flat[om1_]
    sig[at(G_OMEGA2, n)] = omega2
    sig[at(G_PSI1, n)] = flat[psi1_]
    sig[at(G_PSI2, n)] = flat[psi2_]
    sig[at(G_PSI3, n)] = psi3
    sig[at(G_PSI4, n)] = psi4
    sig[at(G_PSI, n)] = Psi
    k = at(G_EXTRA, n)
    if bias:
        for i in range(n):
            sig[k + i] = st[S_BIAS + i]
        k += n
    if freeze:
        sig[k] = 1.0 if saturated else 0.0
    if saturated:  # BacksteppingOptions.saturation_freeze: theta-hat and b-hat held in this period
        return
    decay = np.exp(-sigma * dt)
    th = th * decay + Psi * (1 - decay) / sigma
    if p[at(P_BOUNDED, n)] != 0.0:
        th = min(max(th, p[at(P_LO, n)]), p[at(P_HI, n)])
    st[S_THETA] = th
    if bias:  # b' = -gamma_b z2 - sigma_b b, exact with z2 held (BacksteppingController.advance)
        leak = p[at(P_LEAK, n)]
        bounded, bound = p[at(P_BIAS_BOUNDED, n)] != 0.0, p[at(P_BIAS_BOUND, n)]
        gb = at(P_GAMMA_B, n)
        db, bc = 1.0, dt  # without leakage b * 1 - ... is the controller's b - ... exactly
        if leak > 0.0:
            db = np.exp(-leak * dt)
            bc = (1 - db) / leak
        for i in range(n):
            b = st[S_BIAS + i] * db - p[gb + i] * flat[z2_ + i] * bc
            if bounded:
                b = min(max(b, -bound), bound)
            st[S_BIAS + i] = b

def backstepping_kernel(c) -> Kernel:
    """Every law (corrected, printed, knownB) and option (cancel_a2, theta_bounds, x3_law, link_weight) of
    BacksteppingController, for any n: the pieces from CasADi's graph written out as numba code
    (:func:`module`; bit for bit what the Python law evaluates, the one source), finished by :func:`bs_finish`
    (BacksteppingLaw.evaluate's arithmetic element by element: its sums may round differently from numpy's,
    ``tests/test_fastpath.py`` bounds it)."""
    from fjr_mujoco.controllers.backstepping import BacksteppingOptions
    law = c.law
    if type(c.options) is not BacksteppingOptions:
        raise ConfigError(f"backstepping: options of type {type(c.options).__name__} have no compiled form")
    check_options(c.options, KNOWN_OPTIONS, "backstepping")
    if law.law not in LAWS:
        raise ConfigError(f"backstepping: law {law.law!r} has no compiled form (compiled: {LAWS})")
    n = c.n
    drive = law.drive
    size, offsets = 0, {}
    for name, k in layout(n, drive):
        offsets[name] = size
        size += k
    names = _bs_casadi.params(n, drive)
    if len(law._p) != len(names) or names[:len(_bs_casadi.PARAMS) + n] != \
            _bs_casadi.PARAMS + tuple(f"w_{i}" for i in range(n)):
        raise ConfigError("backstepping: the law's parameters do not match CasADi's graph (_bs_casadi.params)")
    m = len(_bs_casadi.PARAMS)
    graph = dict(zip(_bs_casadi.PARAMS, law._p, strict=False)) | {"w": law._p[m:m + n]}
    graph_in = graph | ({"sb": law._p[m + n], "gb": law._p[m + n + 1:]} if drive else {})
    g = c.gains
    tb = c.options.theta_bounds
    o, zeros = c.options, np.zeros(n)
    poly_coeffs(law.bounds.phi0, "phi0", "backstepping")
    poly_coeffs(law.bounds.phi1, "phi1", "backstepping")
    p = PARAMS.pack(n, graph | dict(
        c4=g.c4, eps1=g.eps1, eps2=g.eps2, b2=law.constants.b2, law=float(LAWS.index(law.law)),
        bounded=1.0 if tb is not None else 0.0, lo=tb[0] if tb is not None else 0.0,
        hi=tb[1] if tb is not None else 0.0, phi2=poly_coeffs(law.bounds.phi2, "phi2", "backstepping"),
        pieces=[float(offsets[k]) for k in PIECES], B=law.B if law.B is not None else np.zeros(n),
        k_spring=law.k_spring if law.k_spring is not None else zeros,
        u_rated=c._u_rated if c._u_rated is not None else zeros,
        gamma_b=law.gamma_b if drive else zeros, spring=float(law.k_spring is not None),
        freeze=float(c._u_rated is not None), bias=float(drive), bias_leakage=o.bias_leakage,
        bias_bounded=float(o.bias_bound is not None), bias_bound=o.bias_bound or 0.0,
        c4j=np.broadcast_to(np.asarray(law.c4, dtype=float), (n,))))
    inp = INPUT_DRIVE if drive else INPUT
    x_in = inp.pack(n, dict.fromkeys(("x1", "x2", "x3", "x4", "r0", "r1", "r2", "r3"), np.zeros(n))
                    | {"th": 0.0} | graph_in | ({"bh": np.zeros(n)} if drive else {}))  # the graph's parameters
    # filled once, the rest by bs_law
    flat0 = p.size
    p = np.concatenate([p, np.zeros(size), x_in])  # + the pieces' block and CasADi's input
    fn = module(n, (flat0, size, flat0 + size), drive).bs_law
    key = f"backstepping_casadi{n}" + ("_drive" if drive else "")
    signals = SIGNALS.signals(n)
    if drive:
        signals += (("bias_hat", (n,)),)
    if c._u_rated is not None:
        signals += (("adaptation_frozen", ()),)
    return Kernel(key, fn, p, STATE.size(n),
                  lambda ctl: STATE.pack(n, {"theta_hat": ctl.theta_hat, "bias_hat": ctl.bias_hat}),
                  signals, needs_jerk=True)


_MODULES: dict[int, object] = {}


def source(n: int, offsets: tuple[int, int, int], drive: bool = False) -> tuple[str, tuple]:
    """The module text for n joints and the kernel's parameter offsets (flat, its size, X), and the layout;
    ``drive``: the graph with the deflection estimate b-hat (``_bs_casadi.build``), read from the state."""
    import casadi as ca

    from fjr_mujoco.compiled.sx_numba import numba_source

    f, layout, _ = _bs_casadi.build(n, PIECES, drive)
    inp = INPUT_DRIVE if drive else INPUT
    flat, size, x0 = offsets
    nx = f.nnz_in(0)
    if f.numel_out(0) != size or f.sparsity_in(0).nnz() != f.numel_in(0) or nx != inp.size(n):
        raise ConfigError(f"backstepping n = {n}: CasADi function sizes do not match the kernel's layout")
    x_meas, x_ref, x_th = (inp.span(k, n).start for k in ("x1", "r0", "th"))
    if (inp.span("x4", n).start, inp.span("r3", n).start) != (x_meas + 3 * n, x_ref + 3 * n):
        raise ConfigError("backstepping: INPUT's rows x1 .. x4 and r0 .. r3 must each be consecutive")
    bias_lines = ""
    if drive:
        bias_lines = f"""
    for i in range(N):  # b-hat, the deflection estimate (INPUT_DRIVE's last n words)
        X[{inp.span("bh", n).start} + i] = st[S_BIAS + i]"""
    text = f'''"""Generated by compiled.laws.backstepping from CasADi {ca.__version__}: backstepping's pieces, n = {n}{
        ", with the deflection estimate" if drive else ""}.
Do not edit."""
# ruff: noqa
import math

from numba import njit

from fjr_mujoco.compiled.laws.backstepping import {"S_BIAS, " if drive else ""}S_THETA, bs_finish

N, OFF_FLAT, AT, OFF_X, NX = {n}, {flat}, {size}, {x0}, {nx}
X_MEAS, X_REF, X_TH = {x_meas}, {x_ref}, {x_th}  # INPUT's x1 .. x4, r0 .. r3 and theta-hat


{numba_source(f, "pieces")}

@njit(inline="always")  # no on-disk cache: inlined into the law's entry, whose key covers what it calls
def bs_law(t, meas, ref, p, st, u, sig, dt):
    X = p[OFF_X:OFF_X + NX]
    for r in range(4):
        for i in range(N):
            X[X_MEAS + r * N + i] = meas[r, i]
            X[X_REF + r * N + i] = ref[r, i]
    X[X_TH] = st[S_THETA]  # the graph's parameters follow, written once by backstepping_kernel{bias_lines}
    pieces(X, p[OFF_FLAT:OFF_FLAT + AT])
    bs_finish(p[OFF_FLAT:], meas, p, st, u, sig, dt)
'''
    return text, layout


def module(n: int, offsets: tuple[int, int, int], drive: bool = False):
    """The compiled module for n joints (``pieces(X, Y)``, ``bs_law``), written to the cache folder and imported
    once per process; ``offsets`` = (start of the pieces in the kernel's parameters, their size, start of X);
    ``drive``: with the deflection estimate."""
    key = (n, offsets, drive)
    if key in _MODULES:
        return _MODULES[key]
    import casadi

    text, _ = source(n, offsets, drive)
    mod = cached_module(text, f"fjr_bs_casadi_n{n}" + ("_drive" if drive else ""), "laws", (casadi.__version__,))
    _MODULES[key] = mod
    return mod


def params(n: int, drive: bool = False) -> tuple[str, ...]:
    """Names of the law's parameters for n joints (CasADi's packed input after x1 .. r3 and theta-hat)."""
    return _bs_casadi.params(n, drive)


def layout(n: int, drive: bool = False) -> tuple:
    """(name, size) of the pieces for n joints, in output order (as ``_bs_generated.META[n]['layout']``)."""
    return _bs_casadi.build(n, PIECES, drive)[1]
