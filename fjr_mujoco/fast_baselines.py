"""Compiled kernels of the five model-based baselines, for the compiled closed loop (:mod:`fjr_mujoco.fastpath`).

Each law is the controller's ``compute`` followed by ``advance``, written element by element in the Python
reference's order of operations, on the controller's own nominal model: the ``pin.Model`` it holds
(``controller.nominal.dyn.model``) flattened by :func:`fjr_mujoco.fast_dynamics.model_params`, and its K, J, Bm, D1.
Never MuJoCo's ``qM``/``qfrc_bias``: those are the plant's (possibly perturbed, rotors included).

=========================  ====================================================================================
pd_gravity (Tomei 1991)    h(qd) by the RNEA at rest
torque_pd (Albu-Schaeffer) h(qd) by the RNEA at rest
composite (Spong 1987)     M(q1) by the CRBA, C q1' + h by the RNEA
feedback_linearization     M, C q1' + h; T_q q1' + T_v q1'' and the first-order term T_q v + T_v a + M j along
                           the Taylor path by forward-mode RNEA (exact where Python uses Pinocchio's analytical
                           derivatives), N2 by the same central difference with the same step as the Python code;
                           the reference up to the snap (``Kernel.needs_snap``)
command_filtered           M, C q1' + h, G2 = M^-1 K; the filters' exact zero-order-hold map (scipy's ``expm``)
                           and the compensators' decays exp(-k dt) precomputed per control period (``at_period``)
=========================  ====================================================================================

Linear systems are solved by :func:`fjr_mujoco.fast_dynamics.lu_solve` (partial pivoting, as LAPACK's gesv that
``np.linalg.solve`` calls). What differs from Python is rounding only: Pinocchio's and this RNEA order their
sums differently, BLAS's matrix products and LAPACK's solves likewise; ``tests/test_fast_baselines.py`` bounds
the effect on whole runs.

Parameter vector of every kernel: ``[n, dyn_at, ws_at, scratch_at, constants...]`` then the model
(:func:`~fjr_mujoco.fast_dynamics.model_params`), the dynamics workspace and the law's own scratch (matrices and
vectors it writes every call): a law allocates nothing. The laws are jitted without numba's on-disk cache: they
are compiled into the control callback, whose cache key covers this module and :mod:`fjr_mujoco.fast_dynamics`
(numba's own cache would not notice a change in the called dynamics).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from fjr_mujoco import fast_dynamics as fd
from fjr_mujoco.errors import ConfigError

if TYPE_CHECKING:
    from fjr_mujoco.fastpath import Kernel

LAW_JIT = dict(error_model="numpy", boundscheck=False)  # see fast_dynamics.JIT; no cache (module docstring)
MATS, VECS = 4, 24  # the law scratch: n x n matrices and n-vectors

if fd.njit is not None:
    njit = fd.njit

    @njit(**LAW_JIT)
    def _parts(p):
        """(n, model, dynamics workspace, constants from index 4, law scratch) of a kernel parameter vector."""
        n = int(p[0])
        d0, w0, s0 = int(p[1]), int(p[2]), int(p[3])
        return n, p[d0:w0], p[w0:s0], p[4:d0], p[s0:]

    @njit(**LAW_JIT)
    def _mat(sc, k, n):
        return sc[k * n * n:(k + 1) * n * n].reshape((n, n))

    @njit(**LAW_JIT)
    def _vec(sc, k, n):
        o = MATS * n * n + k * n
        return sc[o:o + n]

    @njit(**LAW_JIT)
    def _matvec(M, x, out):
        """out = M x, each row summed in index order."""
        n = x.size
        for r in range(n):
            s = 0.0
            for c in range(n):
                s += M[r, c] * x[c]
            out[r] = s

    @njit(**LAW_JIT)
    def _max_abs(x):
        """np.max(np.abs(x)) (NaN propagates)."""
        m = abs(x[0])
        for i in range(1, x.size):
            a = abs(x[i])
            if a > m or math.isnan(a):
                m = a
            if math.isnan(m):
                return m
        return m

    # ---- pd_gravity and torque_pd: gravity compensation at qd ---------------------------------------------------
    @njit(**LAW_JIT)
    def pd_gravity_law(t, meas, ref, p, st, u, sig, dt):
        """PDGravityController.compute. Constants: K, kp, kd (n each). sig: z1, q2d."""
        n, dp, ws, c, sc = _parts(p)
        K, kp, kd = c[0:n], c[n:2 * n], c[2 * n:3 * n]
        g, zero = _vec(sc, 0, n), _vec(sc, 1, n)
        zero[:] = 0.0
        fd.rnea(dp, ws, ref[0], zero, zero, g, True)
        for i in range(n):
            q2d = ref[0, i] + g[i] / K[i]
            u[i] = kp[i] * (q2d - meas[2, i]) - kd[i] * meas[3, i] + g[i]
            sig[i] = meas[0, i] - ref[0, i]
            sig[n + i] = q2d

    @njit(**LAW_JIT)
    def torque_pd_law(t, meas, ref, p, st, u, sig, dt):
        """TorquePDController.compute. Constants: K, kp, kd, kt (n each). sig: z1, tau_J, u_theta."""
        n, dp, ws, c, sc = _parts(p)
        K, kp, kd, kt = c[0:n], c[n:2 * n], c[2 * n:3 * n], c[3 * n:4 * n]
        g, zero = _vec(sc, 0, n), _vec(sc, 1, n)
        zero[:] = 0.0
        fd.rnea(dp, ws, ref[0], zero, zero, g, True)
        for i in range(n):
            q2d = ref[0, i] + g[i] / K[i]
            tau_j = K[i] * (meas[2, i] - meas[0, i])
            u_theta = kp[i] * (q2d - meas[2, i]) - kd[i] * meas[3, i] + g[i]
            u[i] = (1 + kt[i]) * u_theta - kt[i] * tau_j
            sig[i] = meas[0, i] - ref[0, i]
            sig[n + i] = tau_j
            sig[2 * n + i] = u_theta

    # ---- composite ---------------------------------------------------------------------------------------------
    @njit(**LAW_JIT)
    def composite_law(t, meas, ref, p, st, u, sig, dt):
        """CompositeController.compute. Constants: J, D1, Bm, kp, kd, kv (n each). sig: z1, u_slow, u_fast."""
        n, dp, ws, c, sc = _parts(p)
        J, D1, Bm, kp, kd, kv = c[0:n], c[n:2 * n], c[2 * n:3 * n], c[3 * n:4 * n], c[4 * n:5 * n], c[5 * n:6 * n]
        acc, tau = _vec(sc, 0, n), _vec(sc, 1, n)
        q, v = meas[0], meas[1]
        for i in range(n):
            e, de = q[i] - ref[0, i], v[i] - ref[1, i]
            acc[i] = ref[2, i] - kd[i] * de - kp[i] * e
            sig[i] = e
        fd.rnea(dp, ws, q, v, acc, tau, True)  # M acc + C v + h in one pass
        for i in range(n):
            u_s = tau[i] + J[i] * acc[i] + (D1[i] + Bm[i]) * v[i]
            u_f = kv[i] * (v[i] - meas[3, i])
            u[i] = u_s + u_f
            sig[n + i] = u_s
            sig[2 * n + i] = u_f

    # ---- feedback linearisation --------------------------------------------------------------------------------
    @njit(**LAW_JIT)
    def _first_order(dp, ws, q, v, a, j, s, qs, vs, as_, tau, out):
        """FeedbackLinearizationController.snap_free_term's first(s): T_q vs + T_v as + M j at the Taylor path's
        point s [s] (q(s) = q + s v + s^2/2 a + s^3/6 j, its rate and acceleration), into out."""
        c2 = s * s / 2
        c3 = math.pow(s, 3.0) / 6
        for i in range(q.size):
            qs[i] = q[i] + s * v[i] + c2 * a[i] + c3 * j[i]
            vs[i] = v[i] + s * a[i] + c2 * j[i]
            as_[i] = a[i] + s * j[i]
        fd.rnea_dir(dp, ws, qs, vs, as_, vs, as_, j, tau, out)

    @njit(**LAW_JIT)
    def feedback_linearization_law(t, meas, ref, p, st, u, sig, dt):
        """FeedbackLinearizationController.compute (link_derivatives, snap_free_term). Constants: K, J, Bm, D1
        (n each), k0, k1, k2, k3, second_order_step. ref: rows qd .. qd'''' (5, n). sig: z1, e1, e2, e3."""
        n, dp, ws, c, sc = _parts(p)
        K, J, Bm, D1 = c[0:n], c[n:2 * n], c[2 * n:3 * n], c[3 * n:4 * n]
        k0, k1, k2, k3, step = c[4 * n], c[4 * n + 1], c[4 * n + 2], c[4 * n + 3], c[4 * n + 4]
        M, lu = _mat(sc, 0, n), _mat(sc, 1, n)
        piv, zero, bias, b, a, tau = (_vec(sc, 0, n), _vec(sc, 1, n), _vec(sc, 2, n), _vec(sc, 3, n),
                                      _vec(sc, 4, n), _vec(sc, 5, n))
        d, jv, qs, vs, as_, fp, fm, mw = (_vec(sc, 6, n), _vec(sc, 7, n), _vec(sc, 8, n), _vec(sc, 9, n),
                                          _vec(sc, 10, n), _vec(sc, 11, n), _vec(sc, 12, n), _vec(sc, 13, n))
        q, v, q2, dq2 = meas[0], meas[1], meas[2], meas[3]
        zero[:] = 0.0
        # link_derivatives: a = M^-1 (tau_s - C v - h - D1 v), j = M^-1 (K (q2' - v) - T_q v - T_v a - D1 a)
        fd.crba(dp, ws, q, M)
        fd.rnea(dp, ws, q, v, zero, bias, True)
        for i in range(n):
            b[i] = K[i] * (q2[i] - q[i]) - bias[i] - D1[i] * v[i]
        fd.lu_factor(M, lu, piv)
        fd.lu_solve(lu, piv, b, a)
        fd.rnea_dir(dp, ws, q, v, a, v, a, zero, tau, d)
        for i in range(n):
            b[i] = K[i] * (dq2[i] - v[i]) - d[i] - D1[i] * a[i]
        fd.lu_solve(lu, piv, b, jv)
        # snap_free_term: central difference of the first-order term along the Taylor path, the Python step
        scale = 1.0
        for x in (_max_abs(v), _max_abs(a) ** 0.5, _max_abs(jv) ** (1 / 3)):
            if x > scale:  # Python's max(): a NaN never replaces the running value
                scale = x
        h = step / scale
        _first_order(dp, ws, q, v, a, jv, h, qs, vs, as_, tau, fp)
        _first_order(dp, ws, q, v, a, jv, -h, qs, vs, as_, tau, fm)
        # compute: w = qd'''' - k3 e3 - k2 e2 - k1 e1 - k0 e0, q2'' = a + K^-1 (M w + N2 + D1 j)
        for i in range(n):
            e0, e1, e2, e3 = q[i] - ref[0, i], v[i] - ref[1, i], a[i] - ref[2, i], jv[i] - ref[3, i]
            b[i] = ref[4, i] - k3 * e3 - k2 * e2 - k1 * e1 - k0 * e0
            sig[i] = e0
            sig[n + i] = e1
            sig[2 * n + i] = e2
            sig[3 * n + i] = e3
        _matvec(M, b, mw)
        for i in range(n):
            n2 = (fp[i] - fm[i]) / (2 * h)
            ddq2 = a[i] + (mw[i] + n2 + D1[i] * jv[i]) / K[i]
            u[i] = J[i] * ddq2 + Bm[i] * dq2[i] + K[i] * (q2[i] - q[i])

    # ---- command-filtered backstepping -------------------------------------------------------------------------
    @njit(**LAW_JIT)
    def command_filtered_law(t, meas, ref, p, st, u, sig, dt):
        """CommandFilteredController.compute then advance. Constants: K, J, Bm, D1, k1, k2, k3, k4 (n each), w,
        filter_input (1.0: that compensator form, else cascade), wn, zeta, then (filled by
        command_filtered_at_period) the filter map phi[0, 0:3], phi[1, 0:3] and exp(-k_i dt) for the three
        compensators (3 n). st: xc (3, n), dxc (3, n), xi (3, n) row-major. sig: z1, z2, z3, z4, v1, xi1."""
        n, dp, ws, c, sc = _parts(p)
        K, J, Bm, D1 = c[0:n], c[n:2 * n], c[2 * n:3 * n], c[3 * n:4 * n]
        kk = c[4 * n:8 * n].reshape((4, n))
        wgt, filt = c[8 * n], c[8 * n + 1]
        phi = c[8 * n + 4:8 * n + 10]
        dec = c[8 * n + 10:11 * n + 10].reshape((3, n))
        xc, dxc, xi = st[0:3 * n].reshape((3, n)), st[3 * n:6 * n].reshape((3, n)), st[6 * n:9 * n].reshape((3, n))
        M, lu, G2, lug = _mat(sc, 0, n), _mat(sc, 1, n), _mat(sc, 2, n), _mat(sc, 3, n)
        piv, pivg, zero, bias, b, f2 = (_vec(sc, 0, n), _vec(sc, 1, n), _vec(sc, 2, n), _vec(sc, 3, n),
                                        _vec(sc, 4, n), _vec(sc, 5, n))
        x3_0, tmp, gx, v2 = _vec(sc, 6, n), _vec(sc, 7, n), _vec(sc, 8, n), _vec(sc, 9, n)
        x0 = sc[MATS * n * n + 10 * n:MATS * n * n + 13 * n].reshape((3, n))
        x1, x2, x3, x4 = meas[0], meas[1], meas[2], meas[3]
        sub = 1.0 if filt != 0.0 else 0.0
        zero[:] = 0.0
        # _virtual: f2 = -M^-1 (C x2 + h + D1 x2 + K x1), G2 = M^-1 K
        fd.crba(dp, ws, x1, M)
        fd.rnea(dp, ws, x1, x2, zero, bias, True)
        for i in range(n):
            b[i] = bias[i] + D1[i] * x2[i] + K[i] * x1[i]
        fd.lu_factor(M, lu, piv)
        fd.lu_solve(lu, piv, b, f2)
        for i in range(n):
            f2[i] = -f2[i]
        for col in range(n):
            for i in range(n):
                b[i] = K[i] if i == col else 0.0
            fd.lu_solve(lu, piv, b, tmp)
            for i in range(n):
                G2[i, col] = tmp[i]
        for i in range(n):
            z1 = x1[i] - ref[0, i]
            v1 = z1 - xi[0, i]
            x0[0, i] = -kk[0, i] * z1 + ref[1, i] - sub * xi[1, i]
            z2 = x2[i] - xc[0, i]
            v2[i] = z2 - xi[1, i]
            b[i] = -kk[1, i] * z2 + dxc[0, i] - f2[i] - v1
            sig[i] = z1
            sig[n + i] = z2
            sig[4 * n + i] = v1
            sig[5 * n + i] = xi[0, i]
        fd.lu_factor(G2, lug, pivg)
        fd.lu_solve(lug, pivg, b, x3_0)
        for i in range(n):  # G2^T v2
            s = 0.0
            for r in range(n):
                s += G2[r, i] * v2[r]
            gx[i] = s
        for i in range(n):
            x0[1, i] = x3_0[i] - sub * xi[2, i]
            z3 = x3[i] - xc[1, i]
            v3 = z3 - xi[2, i]
            x0[2, i] = -kk[2, i] * z3 + dxc[1, i] - wgt * gx[i]
            z4 = x4[i] - xc[2, i]
            f4 = -(Bm[i] * x4[i] + K[i] * (x3[i] - x1[i])) / J[i]
            u[i] = J[i] * (-kk[3, i] * z4 + dxc[2, i] - f4 - v3)
            sig[2 * n + i] = z3
            sig[3 * n + i] = z4
        # advance: compensators exact in their own decay, inputs held; filters by the exact map
        for i in range(n):
            tmp[i] = xc[1, i] - x0[1, i]
        _matvec(G2, tmp, gx)  # G2 (x3c - x3^0)
        if sub == 0.0:  # cascade: + G2 xi3 (and xi2 into xi1's input)
            _matvec(G2, xi[2], tmp)
        for i in range(n):
            w0 = xc[0, i] - x0[0, i]
            w1 = gx[i]
            w2 = xc[2, i] - x0[2, i]
            if sub == 0.0:
                w0 += xi[1, i]
                w1 += tmp[i]
            xi[0, i] = w0 / kk[0, i] + (xi[0, i] - w0 / kk[0, i]) * dec[0, i]
            xi[1, i] = w1 / kk[1, i] + (xi[1, i] - w1 / kk[1, i]) * dec[1, i]
            xi[2, i] = w2 / kk[2, i] + (xi[2, i] - w2 / kk[2, i]) * dec[2, i]
        for r in range(3):
            for i in range(n):
                a, da, x = xc[r, i], dxc[r, i], x0[r, i]
                xc[r, i] = phi[0] * a + phi[1] * da + phi[2] * x
                dxc[r, i] = phi[3] * a + phi[4] * da + phi[5] * x


# ---------------------------------------------------------------------------------------------------------------
# builders
# ---------------------------------------------------------------------------------------------------------------
def _params(nominal, constants: list) -> np.ndarray:
    """[n, dyn_at, ws_at, scratch_at, constants..., model, dynamics workspace, law scratch] of ``nominal``."""
    n = nominal.n
    body = np.concatenate([np.atleast_1d(np.asarray(x, dtype=float)).ravel() for x in constants])
    model = fd.model_params(nominal.dyn.model, nominal.dyn._perm)
    d0 = 4 + body.size
    w0 = d0 + model.size
    s0 = w0 + fd.workspace_size(n)
    scratch = np.zeros(MATS * n * n + VECS * n)
    return np.concatenate([[n, d0, w0, s0], body, model, np.zeros(fd.workspace_size(n)), scratch])


def _kernel(*args, **kw) -> Kernel:
    from fjr_mujoco.fastpath import Kernel  # here: fastpath imports this module to register the builders
    return Kernel(*args, **kw)


def _vector_signals(names: tuple[str, ...], n: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
    return tuple((nm, (n,)) for nm in names)


def _no_state(_controller) -> np.ndarray:
    return np.zeros(0)


def pd_gravity_kernel(c) -> Kernel:
    nm = c.nominal
    return _kernel("pd_gravity", pd_gravity_law, _params(nm, [nm.K, c.kp, c.kd]), 0, _no_state,
                  _vector_signals(("z1", "q2d"), c.n))


def torque_pd_kernel(c) -> Kernel:
    nm = c.nominal
    return _kernel("torque_pd", torque_pd_law, _params(nm, [nm.K, c.kp, c.kd, c.kt]), 0, _no_state,
                  _vector_signals(("z1", "tau_J", "u_theta"), c.n))


def composite_kernel(c) -> Kernel:
    nm = c.nominal
    return _kernel("composite", composite_law, _params(nm, [nm.J, nm.D1, nm.Bm, c.kp, c.kd, c.kv]), 0, _no_state,
                  _vector_signals(("z1", "u_slow", "u_fast"), c.n))


def feedback_linearization_kernel(c) -> Kernel:
    nm = c.nominal
    p = _params(nm, [nm.K, nm.J, nm.Bm, nm.D1, *c.k, c.second_order_step])
    return _kernel("feedback_linearization", feedback_linearization_law, p, 0, _no_state,
                  _vector_signals(("z1", "e1", "e2", "e3"), c.n), needs_snap=True)


def command_filtered_at_period(p: np.ndarray, dt: float) -> np.ndarray:
    """The command-filtered parameters for the control period dt [s]: the filter map's two used rows and the
    compensators' decays exp(-k_i dt) written into their reserved words, computed with scipy's expm and numpy's
    exp exactly as CommandFilteredController._filter_map and advance compute them."""
    from scipy.linalg import expm
    n = int(p[0])
    out = p.copy()
    c = out[4:int(p[1])]
    k = c[4 * n:8 * n].reshape((4, n))
    wn, zeta = float(c[8 * n + 2]), float(c[8 * n + 3])
    A = np.array([[0.0, 1.0, 0.0], [-wn**2, -2 * zeta * wn, wn**2], [0.0, 0.0, 0.0]])
    phi = expm(A * dt)
    c[8 * n + 4:8 * n + 10] = np.concatenate([phi[0], phi[1]])
    c[8 * n + 10:11 * n + 10] = np.concatenate([np.exp(-k[i] * dt) for i in range(3)])
    return out


def command_filtered_kernel(c) -> Kernel:
    from fjr_mujoco.controllers.command_filtered import COMPENSATORS
    if c.compensator not in COMPENSATORS:
        raise ConfigError(f"command_filtered: compensator {c.compensator!r} has no compiled form ({COMPENSATORS})")
    nm, g, n = c.nominal, c.gains, c.n
    p = _params(nm, [nm.K, nm.J, nm.Bm, nm.D1, *c.k, g.w, float(c.compensator == "filter_input"), g.wn, g.zeta,
                     np.zeros(6 + 3 * n)])  # the words command_filtered_at_period fills

    def pack(ctl) -> np.ndarray:
        return np.concatenate([ctl.xc.ravel(), ctl.dxc.ravel(), ctl.xi.ravel()])

    return _kernel("command_filtered", command_filtered_law, p, 9 * n, pack,
                  _vector_signals(("z1", "z2", "z3", "z4", "v1", "xi1"), n), at_period=command_filtered_at_period)


def builders() -> dict:
    """Controller class -> kernel builder, for :func:`fjr_mujoco.fastpath.register_kernel`."""
    from fjr_mujoco.controllers import (
        CommandFilteredController,
        CompositeController,
        FeedbackLinearizationController,
        PDGravityController,
        TorquePDController,
    )
    return {PDGravityController: pd_gravity_kernel, TorquePDController: torque_pd_kernel,
            CompositeController: composite_kernel, FeedbackLinearizationController: feedback_linearization_kernel,
            CommandFilteredController: command_filtered_kernel}
