"""The DSC law (Theorem 2, eq. 54, and its variants) in compiled form: :class:`~fjr_mujoco.controllers.dsc.
DSCController` (``compute`` then ``advance``) element by element in the reference's order of operations."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fjr_mujoco.compiled.kernel import Kernel, check_options, poly_coeffs
from fjr_mujoco.compiled.slots import Layout, N, at
from fjr_mujoco.controllers.dsc import limited_filter_step, xi_link_step
from fjr_mujoco.errors import ConfigError

KNOWN_OPTIONS = ("filter_init", "theta_bounds", "law", "link_weight", "x4bar_feedforward", "spring_feedforward",
                 "gravity_feedforward", "bias_gain", "bias_leakage", "bias_bound", "saturation_freeze",
                 "deflection_limit", "rotor_speed_limit", "filter_rate_limit", "compensated")
#: the command limits' scalar steps, the Python law's own functions (controllers/dsc.py; codegen's source digest
#: covers that file)
_filter_step = njit(cache=True, inline="always")(limited_filter_step)
_xi_link_step = njit(cache=True, inline="always")(xi_link_step)

#: the law's parameters (dsc_kernel packs them, dsc_at_period fills the zero-order-hold factors a3 .. decay and db,
#: bc): the gains, theta-hat's projection, the bounds' polynomial coefficients, then the law variant
#: (DSCOptions.law: scaled, feedforward, frozen theta-hat of dsc_nonadaptive, the link weight W, b2 of
#: x4bar_feedforward, 0: off) and the real-drive elements (DSCOptions: K^ of spring_feedforward, the rating of
#: saturation_freeze, gamma_b of bias_gain, their on flags, the leakage sigma_b and bias_bound)
PARAMS = Layout("dsc parameters", (
    ("c1", 1), ("c2", 1), ("c3", 1), ("delta1", 1), ("k_omega1", 1), ("k_u", 1), ("tau3", 1), ("tau4", 1),
    ("eps1", 1), ("eps2", 1), ("gamma", 1), ("sigma", 1), ("bounded", 1), ("lo", 1), ("hi", 1),
    ("phi0", 5), ("phi1", 5), ("phi2", 5),
    ("a3", 1), ("a4", 1), ("decay", 1),  # exp(-dt/tau3), exp(-dt/tau4), exp(-sigma dt): dsc_at_period
    ("scaled", 1), ("feedforward", 1), ("frozen", 1), ("link_weight", N), ("b2", 1),
    ("k_spring", N), ("u_rated", N), ("gamma_b", N), ("spring", 1), ("freeze", 1), ("bias", 1),
    ("bias_leakage", 1), ("bias_bounded", 1), ("bias_bound", 1),
    ("db", 1), ("bc", 1),  # the bias's zero-order-hold factors: dsc_at_period
    # the command limits (DSCOptions.deflection_limit, rotor_speed_limit, filter_rate_limit, compensated): on flags,
    # D and V per joint (inf: none), the rates R3, R4, then the control period and xi3's factors (dsc_at_period)
    ("limited", 1), ("compensated", 1), ("d_lim", N), ("v_lim", N), ("r3", 1), ("r4", 1),
    ("dt_ctrl", 1), ("e3", 1), ("b3", 1)))
#: the controller's states (DSCController: x3bar, x4bar, theta_hat, bias_hat)
STATE = Layout("dsc states", (("x3bar", N), ("x4bar", N), ("theta_hat", 1), ("bias_hat", N), ("xi1", N), ("xi2", N),
                              ("xi3", N)))
#: the logged signals; then bias_hat (n) with the bias on and adaptation_frozen with saturation_freeze
SIGNALS = Layout("dsc signals", tuple((k, N) for k in ("z1", "z2", "z3", "z4", "x3_star", "x4_star", "x3_bar",
                                                         "x4_bar", "rho1", "rho2"))
                 + (("omega1", 1), ("omega2", 1), ("theta_hat", 1)))

(P_C1, P_C2, P_C3, P_DELTA1, P_K_OMEGA1, P_K_U, P_TAU3, P_TAU4, P_EPS1, P_EPS2, P_GAMMA, P_SIGMA, P_BOUNDED, P_LO,
 P_HI, P_PHI0, P_PHI1, P_PHI2, P_A3, P_A4, P_DECAY, P_SCALED, P_FEEDFORWARD, P_FROZEN, P_W) = (
    PARAMS.slot(k) for k in PARAMS.names[:25])
(P_B2, P_K_SPRING, P_U_RATED, P_GAMMA_B, P_SPRING, P_FREEZE, P_BIAS, P_LEAK, P_BIAS_BOUNDED, P_BIAS_BOUND, P_DB,
 P_BC, P_LIMITED, P_COMPENSATED, P_D_LIM, P_V_LIM, P_R3, P_R4, P_DT, P_E3, P_B3) = (
    PARAMS.at(k) for k in PARAMS.names[25:])
S_X3BAR, S_X4BAR, S_THETA, S_BIAS, S_XI1, S_XI2, S_XI3 = (STATE.at(k) for k in STATE.names)
(G_Z1, G_Z2, G_Z3, G_Z4, G_X3S, G_X4S, G_X3BAR, G_X4BAR, G_RHO1, G_RHO2, G_OMEGA1, G_OMEGA2, G_THETA) = (
    SIGNALS.at(k) for k in SIGNALS.names)
G_EXTRA = SIGNALS.end()


@njit(cache=True, inline="always")
def _dot(a, b):
    """Sum of a_i b_i in index order."""
    out = 0.0
    for i in range(a.size):
        out += a[i] * b[i]
    return out

@njit(cache=True, inline="always")
def phi_eval(c, q, v):
    """PolynomialBounds: c = (const, q2, sin2, v2, v4); same arithmetic as PolynomialBounds.__call__."""
    out = c[0]
    if c[1] != 0.0:
        out += c[1] * _dot(q, q)
    if c[2] != 0.0:
        ss = 0.0
        for i in range(q.size):
            s = math.sin(q[i])
            ss += s * s
        out += c[2] * ss
    if c[3] != 0.0 or c[4] != 0.0:
        vv = _dot(v, v)
        out += c[3] * vv + c[4] * vv * vv
    return out

@njit(cache=True, inline="always")
def dsc_law(t, meas, ref, p, st, u, sig, dt):
    """DSC (dsc.py: compute then advance), element by element in the reference's order of operations, with no
    temporary arrays. p, st, sig: the layouts PARAMS, STATE and SIGNALS (then bias_hat (n) with the bias on and
    adaptation_frozen with saturation_freeze)."""
    n = meas.shape[1]
    if p[at(P_LIMITED, n)] != 0.0:  # DSCOptions' command limits: their own loop (the default path is untouched)
        dsc_limited_law(t, meas, ref, p, st, u, sig, dt)
        return
    q1, dq1, q2, dq2 = meas[0], meas[1], meas[2], meas[3]
    c1, c2, c3, delta1, k_omega1, k_u, tau3, _tau4, eps1, eps2, gamma, sigma = (
        p[P_C1], p[P_C2], p[P_C3], p[P_DELTA1], p[P_K_OMEGA1], p[P_K_U], p[P_TAU3], p[P_TAU4], p[P_EPS1],
        p[P_EPS2], p[P_GAMMA], p[P_SIGMA])
    x3b, x4b, th_at, bh = at(S_X3BAR, n), at(S_X4BAR, n), at(S_THETA, n), at(S_BIAS, n)
    th = st[th_at]
    omega1 = (phi_eval(p[P_PHI0:P_PHI0 + 5], q1, dq1) + phi_eval(p[P_PHI1:P_PHI1 + 5], q1, dq1)) / delta1 + k_omega1
    g1 = c2 + 0.5 + omega1 * th
    ee = 0.0
    for i in range(n):
        e = q1[i] - q2[i]
        ee += e * e
    omega2 = ee / (2 * eps1) + phi_eval(p[P_PHI2:P_PHI2 + 5], q2, dq2) / (2 * eps2)
    gu = k_u + omega2 * th
    z2z2 = 0.0
    z4z4 = 0.0
    a3, a4, decay = p[P_A3], p[P_A4], p[P_DECAY]
    scaled, feedforward, frozen = p[P_SCALED] != 0.0, p[P_FEEDFORWARD] != 0.0, p[P_FROZEN] != 0.0
    b2ff = p[at(P_B2, n)]  # DSCOptions.x4bar_feedforward (b2), 0: the printed (54)
    k_spring, u_rated, gamma_b = at(P_K_SPRING, n), at(P_U_RATED, n), at(P_GAMMA_B, n)
    spring, freeze, bias = p[at(P_SPRING, n)] != 0.0, p[at(P_FREEZE, n)] != 0.0, p[at(P_BIAS, n)] != 0.0
    saturated = False
    for i in range(n):
        x3bar, x4bar = st[x3b + i], st[x4b + i]
        z1 = q1[i] - ref[0, i]
        z2 = (dq1[i] - ref[1, i]) + (c1 + 1) * z1
        x3s = -g1 * z2
        if scaled:  # same order of operations as DSCController._first_stage
            x3s = p[P_W + i] * x3s
        if feedforward:
            x3s = x3s + q1[i]
        if bias:  # DSCOptions.bias_gain: the learnt per-joint deflection
            x3s = x3s + st[bh + i]
        rho1 = x3bar - x3s
        z3 = q2[i] - x3bar
        x4s = -(1.5 + c3) * z3 - rho1 / tau3
        rho2 = x4bar - x4s
        z4 = dq2[i] - x4bar
        u[i] = -gu * z4
        if b2ff != 0.0:  # DSCOptions.x4bar_feedforward: u += b2 x4bar' = -b2 rho2 / tau4
            u[i] = u[i] - b2ff * rho2 / _tau4
        if spring:  # DSCOptions.spring_feedforward: u += K^ (x3 - x1)
            u[i] = u[i] + p[k_spring + i] * (q2[i] - q1[i])
        if freeze and abs(u[i]) >= p[u_rated + i]:  # DSCOptions.saturation_freeze
            saturated = True
        z2z2 += z2 * z2
        z4z4 += z4 * z4
        sig[at(G_Z1, n) + i] = z1
        sig[at(G_Z2, n) + i] = z2
        sig[at(G_Z3, n) + i] = z3
        sig[at(G_Z4, n) + i] = z4
        sig[at(G_X3S, n) + i] = x3s
        sig[at(G_X4S, n) + i] = x4s
        sig[at(G_X3BAR, n) + i] = x3bar
        sig[at(G_X4BAR, n) + i] = x4bar
        sig[at(G_RHO1, n) + i] = rho1
        sig[at(G_RHO2, n) + i] = rho2
        st[x3b + i] = x3s + (x3bar - x3s) * a3  # advance: exact under the zero-order hold
        st[x4b + i] = x4s + (x4bar - x4s) * a4
    lam = gamma * (omega1 * z2z2 + omega2 * z4z4)
    sig[at(G_OMEGA1, n)] = omega1
    sig[at(G_OMEGA2, n)] = omega2
    sig[at(G_THETA, n)] = th
    k = at(G_EXTRA, n)
    if bias:
        for i in range(n):
            sig[k + i] = st[bh + i]
        k += n
    if freeze:
        sig[k] = 1.0 if saturated else 0.0
    if saturated:  # DSCOptions.saturation_freeze: no adaptation in this period (theta-hat and b-hat held)
        return
    if not frozen:  # dsc_nonadaptive keeps theta-hat at theta-hat(0)
        th = th * decay + lam * (1 - decay) / sigma
        if p[P_BOUNDED] != 0.0:
            th = min(max(th, p[P_LO]), p[P_HI])
    st[th_at] = th
    if bias:  # b' = -gamma_b z2 - sigma_b b, exact with z2 held (DSCController.advance)
        bounded, bound = p[at(P_BIAS_BOUNDED, n)] != 0.0, p[at(P_BIAS_BOUND, n)]
        db, bc = p[at(P_DB, n)], p[at(P_BC, n)]
        z2_at = at(G_Z2, n)
        for i in range(n):  # without leakage db = 1 and bc = dt: b * 1 - ... is DSCController's b - ... exactly
            b = st[bh + i] * db - p[gamma_b + i] * sig[z2_at + i] * bc
            if bounded:
                b = min(max(b, -bound), bound)
            st[bh + i] = b


@njit(cache=True, inline="always")
def dsc_limited_law(t, meas, ref, p, st, u, sig, dt):
    """:func:`dsc_law` with the command limits (DSCController._limited_stages, compute, _advance_limited), element
    by element in the reference's order of operations; the signals then x3_cmd, x4_cmd, xi1, xi2, xi3, v2 (n each)
    after the optional bias_hat and adaptation_frozen."""
    n = meas.shape[1]
    q1, dq1, q2, dq2 = meas[0], meas[1], meas[2], meas[3]
    c1, c2, c3, delta1, k_omega1, k_u, tau3, tau4, eps1, eps2, gamma, sigma = (
        p[P_C1], p[P_C2], p[P_C3], p[P_DELTA1], p[P_K_OMEGA1], p[P_K_U], p[P_TAU3], p[P_TAU4], p[P_EPS1],
        p[P_EPS2], p[P_GAMMA], p[P_SIGMA])
    x3b, x4b, th_at, bh = at(S_X3BAR, n), at(S_X4BAR, n), at(S_THETA, n), at(S_BIAS, n)
    xi1_at, xi2_at, xi3_at = at(S_XI1, n), at(S_XI2, n), at(S_XI3, n)
    th = st[th_at]
    omega1 = (phi_eval(p[P_PHI0:P_PHI0 + 5], q1, dq1) + phi_eval(p[P_PHI1:P_PHI1 + 5], q1, dq1)) / delta1 + k_omega1
    g1 = c2 + 0.5 + omega1 * th
    ee = 0.0
    for i in range(n):
        e = q1[i] - q2[i]
        ee += e * e
    omega2 = ee / (2 * eps1) + phi_eval(p[P_PHI2:P_PHI2 + 5], q2, dq2) / (2 * eps2)
    gu = k_u + omega2 * th
    v2v2 = 0.0
    z4z4 = 0.0
    a3, a4, decay = p[P_A3], p[P_A4], p[P_DECAY]
    feedforward, frozen = p[P_FEEDFORWARD] != 0.0, p[P_FROZEN] != 0.0
    b2ff = p[at(P_B2, n)]
    k_spring, u_rated, gamma_b = at(P_K_SPRING, n), at(P_U_RATED, n), at(P_GAMMA_B, n)
    spring, freeze, bias = p[at(P_SPRING, n)] != 0.0, p[at(P_FREEZE, n)] != 0.0, p[at(P_BIAS, n)] != 0.0
    compensated = p[at(P_COMPENSATED, n)] != 0.0
    d_lim, v_lim = at(P_D_LIM, n), at(P_V_LIM, n)
    r3, r4, dtc, e3, b3 = p[at(P_R3, n)], p[at(P_R4, n)], p[at(P_DT, n)], p[at(P_E3, n)], p[at(P_B3, n)]
    k = at(G_EXTRA, n) + (n if bias else 0) + (1 if freeze else 0)  # x3_cmd, x4_cmd, xi1, xi2, xi3, v2
    saturated = False
    for i in range(n):
        x3bar, x4bar = st[x3b + i], st[x4b + i]
        z1 = q1[i] - ref[0, i]
        z2 = (dq1[i] - ref[1, i]) + (c1 + 1) * z1
        x3s = p[P_W + i] * (-g1 * z2)  # the scaled laws (DSCOptions refuses the limits without W)
        if feedforward:
            x3s = x3s + q1[i]
        if bias:
            x3s = x3s + st[bh + i]
        dl = p[d_lim + i]
        x3c = x3s if math.isinf(dl) else q1[i] + min(max(x3s - q1[i], -dl), dl)
        x3d = min(max((x3c - x3bar) / tau3, -r3), r3)
        rho1 = x3bar - x3c
        z3 = q2[i] - x3bar
        x4s = -(1.5 + c3) * z3 + x3d
        vl = p[v_lim + i]
        x4c = min(max(x4s, -vl), vl)
        x4d = min(max((x4c - x4bar) / tau4, -r4), r4)
        rho2 = x4bar - x4c
        z4 = dq2[i] - x4bar
        u[i] = -gu * z4
        if b2ff != 0.0:  # u += b2 x4bar' (the limited filter's)
            u[i] = u[i] + b2ff * x4d
        if spring:
            u[i] = u[i] + p[k_spring + i] * (q2[i] - q1[i])
        if freeze and abs(u[i]) >= p[u_rated + i]:
            saturated = True
        xi1, xi2 = st[xi1_at + i], st[xi2_at + i]
        v2 = z2 - xi2 if compensated else z2
        v2v2 += v2 * v2
        z4z4 += z4 * z4
        sig[at(G_Z1, n) + i] = z1
        sig[at(G_Z2, n) + i] = z2
        sig[at(G_Z3, n) + i] = z3
        sig[at(G_Z4, n) + i] = z4
        sig[at(G_X3S, n) + i] = x3s
        sig[at(G_X4S, n) + i] = x4s
        sig[at(G_X3BAR, n) + i] = x3bar
        sig[at(G_X4BAR, n) + i] = x4bar
        sig[at(G_RHO1, n) + i] = rho1
        sig[at(G_RHO2, n) + i] = rho2
        sig[k + i] = x3c
        sig[k + n + i] = x4c
        sig[k + 2 * n + i] = xi1
        sig[k + 3 * n + i] = xi2
        sig[k + 4 * n + i] = st[xi3_at + i]
        sig[k + 5 * n + i] = v2
        st[x3b + i] = _filter_step(x3bar, x3c, a3, tau3, r3, dtc)  # advance (DSCController._advance_limited)
        st[x4b + i] = _filter_step(x4bar, x4c, a4, tau4, r4, dtc)
        y1, y2 = _xi_link_step(xi1, xi2, (x3c - x3s) / p[P_W + i], g1, c1 + 1, dtc)
        st[xi1_at + i], st[xi2_at + i] = y1, y2
        st[xi3_at + i] = st[xi3_at + i] * e3 + (x4c - x4s) * b3
    lam = gamma * (omega1 * v2v2 + omega2 * z4z4)
    sig[at(G_OMEGA1, n)] = omega1
    sig[at(G_OMEGA2, n)] = omega2
    sig[at(G_THETA, n)] = th
    k = at(G_EXTRA, n)
    if bias:
        for i in range(n):
            sig[k + i] = st[bh + i]
        k += n
    if freeze:
        sig[k] = 1.0 if saturated else 0.0
    if saturated:
        return
    if not frozen:
        th = th * decay + lam * (1 - decay) / sigma
        if p[P_BOUNDED] != 0.0:
            th = min(max(th, p[P_LO]), p[P_HI])
    st[th_at] = th
    if bias:  # b' = -gamma_b v2 (the compensated error), exact with v2 held
        bounded, bound = p[at(P_BIAS_BOUNDED, n)] != 0.0, p[at(P_BIAS_BOUND, n)]
        db, bc = p[at(P_DB, n)], p[at(P_BC, n)]
        v2_at = at(G_EXTRA, n) + n + (1 if freeze else 0) + 5 * n
        for i in range(n):
            b = st[bh + i] * db - p[gamma_b + i] * sig[v2_at + i] * bc
            if bounded:
                b = min(max(b, -bound), bound)
            st[bh + i] = b


def dsc_at_period(p: np.ndarray, dt: float) -> np.ndarray:
    """The DSC parameters with the zero-order-hold factors of the control period dt [s] written into their words
    (a3, a4, decay, db, bc), computed with numpy's exp exactly as DSCController.advance computes them every
    period."""
    out = p.copy()
    n = PARAMS.joints(p.size)
    leak = p[PARAMS.span("bias_leakage", n)][0]
    if leak > 0:
        db = np.exp(-leak * dt)
        bc = (1 - db) / leak
    else:
        db, bc = 1.0, dt
    out[P_A3], out[P_A4], out[P_DECAY] = np.exp(-dt / p[P_TAU3]), np.exp(-dt / p[P_TAU4]), np.exp(-p[P_SIGMA] * dt)
    out[PARAMS.span("db", n)], out[PARAMS.span("bc", n)] = db, bc
    k3 = 1.5 + p[P_C3]  # xi3' = -(3/2 + c3) xi3 + (x4c - x4*), exact: DSCController._advance_limited's factors
    e3 = np.exp(-k3 * dt)
    out[PARAMS.span("dt_ctrl", n)], out[PARAMS.span("e3", n)], out[PARAMS.span("b3", n)] = dt, e3, (1 - e3) / k3
    return out


def dsc_kernel(c) -> Kernel:
    from fjr_mujoco.controllers.dsc import DSCOptions
    if type(c.options) is not DSCOptions:
        raise ConfigError(f"dsc: options of type {type(c.options).__name__} have no compiled form")
    check_options(c.options, KNOWN_OPTIONS, "dsc")
    if c.options.gravity_feedforward:
        raise ConfigError("dsc: the nominal gravity feed-forward (DSCOptions.gravity_feedforward) has no compiled "
                          "form; run it with --backend python")
    g, b = c.gains, c.bounds
    tb = c.options.theta_bounds
    n = c.n
    opt = c.options
    weight = np.broadcast_to(np.asarray(c._link_weight if opt.scaled else 1.0, dtype=float), (n,))
    from fjr_mujoco.controllers.dsc_nonadaptive import DSCNonadaptiveController
    frozen = isinstance(c, DSCNonadaptiveController)  # theta-hat held at theta-hat(0)
    zeros = np.zeros(n)
    p = PARAMS.pack(n, dict(
        c1=g.c1, c2=g.c2, c3=g.c3, delta1=g.delta1, k_omega1=c._k_omega1, k_u=c._k_u, tau3=g.tau3, tau4=g.tau4,
        eps1=g.eps1, eps2=g.eps2, gamma=g.gamma, sigma=g.sigma,
        bounded=1.0 if tb is not None else 0.0, lo=tb[0] if tb is not None else 0.0,
        hi=tb[1] if tb is not None else 0.0, phi0=poly_coeffs(b.phi0, "phi0", "dsc"),
        phi1=poly_coeffs(b.phi1, "phi1", "dsc"), phi2=poly_coeffs(b.phi2, "phi2", "dsc"),
        a3=0.0, a4=0.0, decay=0.0,  # dsc_at_period
        scaled=float(opt.scaled), feedforward=float(opt.feedforward), frozen=float(frozen), link_weight=weight,
        b2=opt.x4bar_feedforward or 0.0,
        k_spring=c._k_spring if c._k_spring is not None else zeros,
        u_rated=c._u_rated if c._u_rated is not None else zeros,
        gamma_b=c._gamma_b if c._gamma_b is not None else zeros,
        spring=float(c._k_spring is not None), freeze=float(c._u_rated is not None),
        bias=float(c._gamma_b is not None), bias_leakage=opt.bias_leakage,
        bias_bounded=float(opt.bias_bound is not None), bias_bound=opt.bias_bound or 0.0,
        db=0.0, bc=0.0,  # dsc_at_period
        limited=float(c._limited), compensated=float(opt.compensated), d_lim=c._d_lim, v_lim=c._v_lim,
        r3=c._rates[0], r4=c._rates[1], dt_ctrl=0.0, e3=0.0, b3=0.0))  # dsc_at_period
    signals = SIGNALS.signals(n)
    if c._gamma_b is not None:
        signals += (("bias_hat", (n,)),)
    if c._u_rated is not None:
        signals += (("adaptation_frozen", ()),)
    if c._limited:
        signals += tuple((k, (n,)) for k in ("x3_cmd", "x4_cmd", "xi1", "xi2", "xi3", "v2"))
    return Kernel("dsc", dsc_law, p, STATE.size(n),
                  lambda ctl: STATE.pack(n, dict(x3bar=ctl.x3bar, x4bar=ctl.x4bar, theta_hat=ctl.theta_hat,
                                                 bias_hat=ctl.bias_hat, xi1=ctl.xi[0], xi2=ctl.xi[1], xi3=ctl.xi[2])),
                  signals, at_period=dsc_at_period)
