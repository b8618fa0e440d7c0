"""The DSC law (Theorem 2, eq. 54, and its variants) in compiled form: :class:`~fjr_mujoco.controllers.dsc.
DSCController` (``compute`` then ``advance``) element by element in the reference's order of operations."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fjr_mujoco.compiled.kernel import Kernel, check_options, poly_coeffs
from fjr_mujoco.errors import ConfigError

DSC_SIGNALS_N = ("z1", "z2", "z3", "z4", "x3_star", "x4_star", "x3_bar", "x4_bar", "rho1", "rho2")
DSC_SIGNALS_1 = ("omega1", "omega2", "theta_hat")
KNOWN_OPTIONS = ("filter_init", "theta_bounds", "law", "link_weight", "x4bar_feedforward", "spring_feedforward",
                 "gravity_feedforward", "bias_gain", "bias_leakage", "bias_bound", "saturation_freeze")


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
    temporary arrays. p: c1, c2, c3, delta1, k_omega1, k_u, tau3, tau4, eps1, eps2, gamma, sigma, bounded, lo,
    hi, phi0[5], phi1[5], phi2[5], the three factors of dsc_at_period, then the law variant (dsc.py
    DSCOptions.law): scaled, feedforward, frozen theta-hat (dsc_nonadaptive) flags, the link weight W (n)
    and b2 of DSCOptions.x4bar_feedforward (0: off), then the real-drive elements (DSCOptions): K^ of
    spring_feedforward (n), the rating of saturation_freeze (n), gamma_b of bias_gain (n), the flags spring, freeze,
    bias, the leakage sigma_b, the bound flag and bias_bound, and the bias's zero-order-hold factors (dsc_at_period);
    st: x3bar (n), x4bar (n), theta_hat, bias_hat (n);
    sig: z1, z2, z3, z4, x3*, x4*, x3bar, x4bar, rho1, rho2 (n each), omega1, omega2, theta_hat, then bias_hat (n)
    with the bias on and adaptation_frozen with saturation_freeze."""
    n = meas.shape[1]
    q1, dq1, q2, dq2 = meas[0], meas[1], meas[2], meas[3]
    c1, c2, c3, delta1, k_omega1, k_u, tau3, _tau4, eps1, eps2, gamma, sigma = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11])
    th = st[2 * n]
    omega1 = (phi_eval(p[15:20], q1, dq1) + phi_eval(p[20:25], q1, dq1)) / delta1 + k_omega1
    g1 = c2 + 0.5 + omega1 * th
    ee = 0.0
    for i in range(n):
        e = q1[i] - q2[i]
        ee += e * e
    omega2 = ee / (2 * eps1) + phi_eval(p[25:30], q2, dq2) / (2 * eps2)
    gu = k_u + omega2 * th
    z2z2 = 0.0
    z4z4 = 0.0
    a3, a4, decay = p[30], p[31], p[32]  # exp(-dt/tau3), exp(-dt/tau4), exp(-sigma dt): dsc_at_period
    scaled, feedforward, frozen = p[33] != 0.0, p[34] != 0.0, p[35] != 0.0
    b2ff = p[36 + n]  # DSCOptions.x4bar_feedforward (b2), 0: the printed (54)
    o = 37 + n  # the real-drive elements (docstring)
    spring, freeze, bias = p[o + 3 * n] != 0.0, p[o + 3 * n + 1] != 0.0, p[o + 3 * n + 2] != 0.0
    saturated = False
    for i in range(n):
        x3bar, x4bar = st[i], st[n + i]
        z1 = q1[i] - ref[0, i]
        z2 = (dq1[i] - ref[1, i]) + (c1 + 1) * z1
        x3s = -g1 * z2
        if scaled:  # same order of operations as DSCController._first_stage
            x3s = p[36 + i] * x3s
        if feedforward:
            x3s = x3s + q1[i]
        if bias:  # DSCOptions.bias_gain: the learnt per-joint deflection
            x3s = x3s + st[2 * n + 1 + i]
        rho1 = x3bar - x3s
        z3 = q2[i] - x3bar
        x4s = -(1.5 + c3) * z3 - rho1 / tau3
        rho2 = x4bar - x4s
        z4 = dq2[i] - x4bar
        u[i] = -gu * z4
        if b2ff != 0.0:  # DSCOptions.x4bar_feedforward: u += b2 x4bar' = -b2 rho2 / tau4
            u[i] = u[i] - b2ff * rho2 / _tau4
        if spring:  # DSCOptions.spring_feedforward: u += K^ (x3 - x1)
            u[i] = u[i] + p[o + i] * (q2[i] - q1[i])
        if freeze and abs(u[i]) >= p[o + n + i]:  # DSCOptions.saturation_freeze
            saturated = True
        z2z2 += z2 * z2
        z4z4 += z4 * z4
        sig[i] = z1
        sig[n + i] = z2
        sig[2 * n + i] = z3
        sig[3 * n + i] = z4
        sig[4 * n + i] = x3s
        sig[5 * n + i] = x4s
        sig[6 * n + i] = x3bar
        sig[7 * n + i] = x4bar
        sig[8 * n + i] = rho1
        sig[9 * n + i] = rho2
        st[i] = x3s + (x3bar - x3s) * a3  # advance: exact under the zero-order hold
        st[n + i] = x4s + (x4bar - x4s) * a4
    lam = gamma * (omega1 * z2z2 + omega2 * z4z4)
    sig[10 * n] = omega1
    sig[10 * n + 1] = omega2
    sig[10 * n + 2] = th
    k = 10 * n + 3
    if bias:
        for i in range(n):
            sig[k + i] = st[2 * n + 1 + i]
        k += n
    if freeze:
        sig[k] = 1.0 if saturated else 0.0
    if saturated:  # DSCOptions.saturation_freeze: no adaptation in this period (theta-hat and b-hat held)
        return
    if not frozen:  # dsc_nonadaptive keeps theta-hat at theta-hat(0)
        th = th * decay + lam * (1 - decay) / sigma
        if p[12] != 0.0:
            th = min(max(th, p[13]), p[14])
    st[2 * n] = th
    if bias:  # b' = -gamma_b z2 - sigma_b b, exact with z2 held (DSCController.advance)
        bounded, bound = p[o + 3 * n + 4] != 0.0, p[o + 3 * n + 5]
        db, bc = p[o + 3 * n + 6], p[o + 3 * n + 7]
        for i in range(n):  # without leakage db = 1 and bc = dt: b * 1 - ... is DSCController's b - ... exactly
            b = st[2 * n + 1 + i] * db - p[o + 2 * n + i] * sig[n + i] * bc
            if bounded:
                b = min(max(b, -bound), bound)
            st[2 * n + 1 + i] = b

def dsc_at_period(p: np.ndarray, dt: float) -> np.ndarray:
    """The DSC parameters with the zero-order-hold factors of the control period dt [s] appended, computed with
    numpy's exp exactly as DSCController.advance computes them every period."""
    tau3, tau4, sigma = p[6], p[7], p[11]
    leak = p[-5]  # bias_leakage: the words end with leak, bound flag, bound, and the two factors written here
    if leak > 0:
        db = np.exp(-leak * dt)
        bc = (1 - db) / leak
    else:
        db, bc = 1.0, dt
    out = np.concatenate([p[:30], [np.exp(-dt / tau3), np.exp(-dt / tau4), np.exp(-sigma * dt)], p[30:]])
    out[-2:] = (db, bc)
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
    p = np.array([g.c1, g.c2, g.c3, g.delta1, c._k_omega1, c._k_u, g.tau3, g.tau4, g.eps1, g.eps2, g.gamma, g.sigma,
                  1.0 if tb is not None else 0.0, *(tb if tb is not None else (0.0, 0.0)),
                  *poly_coeffs(b.phi0, "phi0", "dsc"), *poly_coeffs(b.phi1, "phi1", "dsc"),
                  *poly_coeffs(b.phi2, "phi2", "dsc"),
                  float(opt.scaled), float(opt.feedforward), float(frozen), *weight,
                  opt.x4bar_feedforward or 0.0,
                  *(c._k_spring if c._k_spring is not None else np.zeros(n)),
                  *(c._u_rated if c._u_rated is not None else np.zeros(n)),
                  *(c._gamma_b if c._gamma_b is not None else np.zeros(n)),
                  float(c._k_spring is not None), float(c._u_rated is not None), float(c._gamma_b is not None),
                  opt.bias_leakage, float(opt.bias_bound is not None), opt.bias_bound or 0.0,
                  0.0, 0.0])  # the bias's zero-order-hold factors, written by dsc_at_period
    signals = tuple((nm, (n,)) for nm in DSC_SIGNALS_N) + tuple((nm, ()) for nm in DSC_SIGNALS_1)
    if c._gamma_b is not None:
        signals += (("bias_hat", (n,)),)
    if c._u_rated is not None:
        signals += (("adaptation_frozen", ()),)
    return Kernel("dsc", dsc_law, p, 3 * n + 1,
                  lambda ctl: np.concatenate([ctl.x3bar, ctl.x4bar, [ctl.theta_hat], ctl.bias_hat]),
                  signals, at_period=dsc_at_period)
