"""Link-side rigid-body dynamics for the compiled baselines: RNEA, its directional derivative and CRBA.

The compiled baselines (:mod:`fjr_mujoco.compiled.laws.baselines`) run inside ``mj_step`` and cannot call Pinocchio,
and must
not read MuJoCo's ``qM``/``qfrc_bias`` (the plant's, possibly perturbed, and with the rotors). They keep the nominal
model instead. The functions here are the one written form of its dynamics: jitted by numba they are the generic
loops the tests hold against Pinocchio, and run on CasADi symbols (:mod:`fjr_mujoco.compiled.sx_numba`) they give the
graphs
that the baselines' generated code evaluates. They work on the ``pin.Model`` that
:func:`fjr_mujoco.dynamics.build_link_model` builds, flattened by :func:`model_params` into one float array
(parents, joint placements, joint axes, spatial inertias, gravity and the robot-order permutation), on which these
functions compute, in the robot's joint order:

* :func:`rnea`: tau(q, v, a) = M(q) a + C(q, v) v + h(q) (Featherstone's recursive Newton-Euler, in each
  joint's local frame as Pinocchio does); h(q) = tau(q, 0, 0), C v + h = tau(q, v, 0);
* :func:`rnea_dir`: tau and its directional derivative d/ds tau(q + s dq, v + s dv, a + s da) at s = 0, which is
  T_q dq + T_v dv + M da (T_q = d tau/d q, T_v = d tau/d v), by first-order forward-mode (dual-number)
  differentiation of the same recursion: exact, no step;
* :func:`crba`: M(q) (composite rigid bodies), symmetric by construction.

Joints: revolute about an arbitrary axis (Pinocchio's RevoluteUnaligned, which ``build_link_model`` uses, and
RevoluteX/Y/Z), in a tree (a parent before its children, as ``pin.Model`` orders them). Every function works on
storage it is handed: ``dp`` (the model, :func:`model_params`) and ``ws`` (scratch of :func:`workspace_size`
words). ``tests/test_fast_dynamics.py`` checks them against Pinocchio (``rnea``, ``crba``,
``computeGeneralizedGravity``, ``computeRNEADerivatives``) on every shipped model.

Spatial vectors are (linear, angular); a body's spatial inertia is kept as (m, h = m c, I_o) with I_o the
rotational inertia about the joint frame's origin: I (x_lin, x_ang) = (m x_lin - h x x_ang, I_o x_ang + h x x_lin).
"""

from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - the compiled loop reports the missing numba
    njit = None

#: numba options of every function here: no bounds checks, numpy's error model (a division by zero gives inf/nan
#: as numpy does, no exception check); no fastmath, so the arithmetic is IEEE as in the Python reference.
JIT = dict(cache=True, error_model="numpy", boundscheck=False)

# ---- layout of dp (model_params) -----------------------------------------------------------------------------
HEAD = 4  # n, gravity (3)
# per joint (pin order): parent (-1: the base), placement rotation (9, row-major) and translation (3) in the
# parent's joint frame, axis (3), mass, h = m c (3), I_o (9)
PARENT, ROT, POS, AXIS, MASS, HVEC, IO = 0, 1, 10, 13, 16, 17, 20
JOINT = 29
# per joint, in ws: rotation of the joint frame in its parent's (R = placement.R exp(axis q)) and its tangent,
# v, v', a, a', f, f' (6 each, ' = directional derivative), composite inertia (13), pin-order q, v, a, dq, dv, da,
# tau, dtau (1 each)
W_R, W_RT, W_V, W_VT, W_A, W_AT, W_F, W_FT, W_Y, W_VEC = 0, 9, 18, 24, 30, 36, 42, 48, 54, 67
WIDTH = 75


def model_params(model, perm) -> np.ndarray:
    """The flat float array of a link-side ``pin.Model`` (revolute joints, one dof each) and ``perm`` (n,):
    pin q index of the robot's joint i (as :func:`fjr_mujoco.dynamics.build_link_model` returns them)."""
    import pinocchio as pin

    from fjr_mujoco.errors import ConfigError
    n = model.nq
    perm = np.asarray(perm, dtype=int)
    if model.nv != n or model.njoints != n + 1 or sorted(perm.tolist()) != list(range(n)):
        raise ConfigError(f"fast_dynamics: the model needs n one-dof joints and a permutation of 0..n-1 "
                          f"(nq = {model.nq}, nv = {model.nv}, {model.njoints - 1} joints, perm {perm.tolist()})")
    out = np.zeros(HEAD + JOINT * n + n)
    out[0] = n
    out[1:4] = model.gravity.linear
    axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
    for k in range(n):
        jid = k + 1
        jm = model.joints[jid]
        kind = jm.shortname()
        if kind == "JointModelRevoluteUnaligned":
            axis = np.asarray(jm.extract().axis, dtype=float)
        elif kind in axes:
            axis = np.array(axes[kind])
        else:
            raise ConfigError(f"fast_dynamics: joint '{model.names[jid]}' is a {kind}; only revolute joints "
                              "(RevoluteUnaligned, RX, RY, RZ) have a compiled form")
        if jm.idx_q != k or jm.idx_v != k:
            raise ConfigError(f"fast_dynamics: joint '{model.names[jid]}' has q index {jm.idx_q} (expected {k})")
        row = out[HEAD + JOINT * k:HEAD + JOINT * (k + 1)]
        row[PARENT] = model.parents[jid] - 1
        place = model.jointPlacements[jid]
        row[ROT:ROT + 9] = np.asarray(place.rotation).ravel()
        row[POS:POS + 3] = place.translation
        row[AXIS:AXIS + 3] = axis
        inertia: pin.Inertia = model.inertias[jid]
        m, c = float(inertia.mass), np.asarray(inertia.lever, dtype=float)
        row[MASS] = m
        row[HVEC:HVEC + 3] = m * c
        row[IO:IO + 9] = (np.asarray(inertia.inertia) + m * (c @ c * np.eye(3) - np.outer(c, c))).ravel()
    out[HEAD + JOINT * n:] = perm
    return out


def params_size(n: int) -> int:
    """Words of :func:`model_params` for n joints."""
    return HEAD + JOINT * n + n


def workspace_size(n: int) -> int:
    """Words of scratch the functions here need for n joints: WIDTH per joint and a pin-order n x n matrix."""
    return WIDTH * n + n * n


if njit is not None:
    @njit(**JIT)
    def _views(dp, ws):
        n = int(dp[0])
        jt = dp[HEAD:HEAD + JOINT * n].reshape((n, JOINT))
        perm = dp[HEAD + JOINT * n:HEAD + JOINT * n + n]
        w = ws[:WIDTH * n].reshape((n, WIDTH))
        return n, jt, perm, w

    @njit(**JIT)
    def _pin_matrix(ws, n):
        """The (n, n) pin-order matrix after the per-joint rows of ws."""
        return ws[WIDTH * n:WIDTH * n + n * n].reshape((n, n))

    @njit(**JIT)
    def _cross(ax, ay, az, bx, by, bz):
        return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx

    @njit(**JIT)
    def _mv(r, o, x, y, z):
        """r[o:o+9] (row-major 3x3) times (x, y, z)."""
        return (r[o] * x + r[o + 1] * y + r[o + 2] * z, r[o + 3] * x + r[o + 4] * y + r[o + 5] * z,
                r[o + 6] * x + r[o + 7] * y + r[o + 8] * z)

    @njit(**JIT)
    def _mtv(r, o, x, y, z):
        """Transpose of r[o:o+9] times (x, y, z)."""
        return (r[o] * x + r[o + 3] * y + r[o + 6] * z, r[o + 1] * x + r[o + 4] * y + r[o + 7] * z,
                r[o + 2] * x + r[o + 5] * y + r[o + 8] * z)

    @njit(**JIT)
    def _dual_to_child(wk, wp, o, ot, px, py, pz):
        """The parent's spatial motion wp[o:o+6] (linear, angular) and its derivative wp[ot:ot+6] in the child's
        frame (rotation wk[W_R], its derivative wk[W_RT], offset p): (lin, lin', ang, ang'), lin = R^T (lin_p - p x
        ang_p), lin' = R'^T (lin_p - p x ang_p) + R^T (lin_p' - p x ang_p'), ang = R^T ang_p, ang' likewise."""
        c = _cross(px, py, pz, wp[o + 3], wp[o + 4], wp[o + 5])
        x = (wp[o] - c[0], wp[o + 1] - c[1], wp[o + 2] - c[2])
        ct = _cross(px, py, pz, wp[ot + 3], wp[ot + 4], wp[ot + 5])
        xt = (wp[ot] - ct[0], wp[ot + 1] - ct[1], wp[ot + 2] - ct[2])
        lin = _mtv(wk, W_R, x[0], x[1], x[2])
        r1 = _mtv(wk, W_RT, x[0], x[1], x[2])
        r2 = _mtv(wk, W_R, xt[0], xt[1], xt[2])
        lint = (r1[0] + r2[0], r1[1] + r2[1], r1[2] + r2[2])
        ang = _mtv(wk, W_R, wp[o + 3], wp[o + 4], wp[o + 5])
        r1 = _mtv(wk, W_RT, wp[o + 3], wp[o + 4], wp[o + 5])
        r2 = _mtv(wk, W_R, wp[ot + 3], wp[ot + 4], wp[ot + 5])
        angt = (r1[0] + r2[0], r1[1] + r2[1], r1[2] + r2[2])
        return lin, lint, ang, angt

    @njit(**JIT)
    def _joint_rotation(j, q, out, o, tangent, ot):
        """out[o:o+9] = placement.R exp(axis q) of joint row j; with ``tangent``, out[ot:ot+9] its derivative
        with respect to q (multiply by dq)."""
        ux, uy, uz = j[AXIS], j[AXIS + 1], j[AXIS + 2]
        c, s = math.cos(q), math.sin(q)
        t = 1.0 - c
        e = (c + ux * ux * t, ux * uy * t - s * uz, ux * uz * t + s * uy,
             ux * uy * t + s * uz, c + uy * uy * t, uy * uz * t - s * ux,
             ux * uz * t - s * uy, uy * uz * t + s * ux, c + uz * uz * t)
        for r in range(3):
            for k in range(3):
                out[o + 3 * r + k] = (j[ROT + 3 * r] * e[k] + j[ROT + 3 * r + 1] * e[3 + k]
                                      + j[ROT + 3 * r + 2] * e[6 + k])
        if tangent:
            d = (-s + ux * ux * s, ux * uy * s - c * uz, ux * uz * s + c * uy,
                 ux * uy * s + c * uz, -s + uy * uy * s, uy * uz * s - c * ux,
                 ux * uz * s - c * uy, uy * uz * s + c * ux, -s + uz * uz * s)
            for r in range(3):
                for k in range(3):
                    out[ot + 3 * r + k] = (j[ROT + 3 * r] * d[k] + j[ROT + 3 * r + 1] * d[3 + k]
                                           + j[ROT + 3 * r + 2] * d[6 + k])

    @njit(**JIT)
    def _inertia_times(j, lx, ly, lz, ax, ay, az):
        """Spatial inertia of joint row j times the motion (l, a): (m l - h x a, I_o a + h x l)."""
        m, hx, hy, hz = j[MASS], j[HVEC], j[HVEC + 1], j[HVEC + 2]
        cx, cy, cz = _cross(hx, hy, hz, ax, ay, az)
        fl = (m * lx - cx, m * ly - cy, m * lz - cz)
        ix, iy, iz = _mv(j, IO, ax, ay, az)
        dx, dy, dz = _cross(hx, hy, hz, lx, ly, lz)
        return fl[0], fl[1], fl[2], ix + dx, iy + dy, iz + dz

    @njit(**JIT)
    def _to_pin(perm, x, w, col):
        for i in range(x.size):
            w[int(perm[i]), col] = x[i]

    @njit(**JIT)
    def rnea(dp, ws, q, v, a, tau, gravity):
        """tau (n,) = M(q) a + C(q, v) v + h(q) [N m] (with ``gravity`` False: without h), robot order; q, v, a (n,)
        [rad, rad/s, rad/s^2]."""
        n, jt, perm, w = _views(dp, ws)
        _to_pin(perm, q, w, W_VEC)
        _to_pin(perm, v, w, W_VEC + 1)
        _to_pin(perm, a, w, W_VEC + 2)
        g = 1.0 if gravity else 0.0
        for k in range(n):
            j, wk = jt[k], w[k]
            _joint_rotation(j, wk[W_VEC], wk, W_R, False, 0)
            ux, uy, uz = j[AXIS], j[AXIS + 1], j[AXIS + 2]
            qd, qdd = wk[W_VEC + 1], wk[W_VEC + 2]
            par = int(j[PARENT])
            if par < 0:  # base: at rest, accelerating upwards against gravity (Pinocchio's a_gf[0] = -gravity)
                vl = (0.0, 0.0, 0.0)
                va = (0.0, 0.0, 0.0)
                al = _mtv(wk, W_R, -g * dp[1], -g * dp[2], -g * dp[3])
                aa = (0.0, 0.0, 0.0)
            else:  # the parent's motion in this joint's frame: actInv (R^T ang, R^T (lin - p x ang))
                wp = w[par]
                px, py, pz = j[POS], j[POS + 1], j[POS + 2]
                c = _cross(px, py, pz, wp[W_V + 3], wp[W_V + 4], wp[W_V + 5])
                vl = _mtv(wk, W_R, wp[W_V] - c[0], wp[W_V + 1] - c[1], wp[W_V + 2] - c[2])
                va = _mtv(wk, W_R, wp[W_V + 3], wp[W_V + 4], wp[W_V + 5])
                c = _cross(px, py, pz, wp[W_A + 3], wp[W_A + 4], wp[W_A + 5])
                al = _mtv(wk, W_R, wp[W_A] - c[0], wp[W_A + 1] - c[1], wp[W_A + 2] - c[2])
                aa = _mtv(wk, W_R, wp[W_A + 3], wp[W_A + 4], wp[W_A + 5])
            # v = X v_parent + S qd;  a = X a_parent + S qdd + v x (S qd), S = (0, axis)
            sx, sy, sz = ux * qd, uy * qd, uz * qd
            va = (va[0] + sx, va[1] + sy, va[2] + sz)
            cl = _cross(vl[0], vl[1], vl[2], sx, sy, sz)
            ca = _cross(va[0], va[1], va[2], sx, sy, sz)
            al = (al[0] + cl[0], al[1] + cl[1], al[2] + cl[2])
            aa = (aa[0] + ux * qdd + ca[0], aa[1] + uy * qdd + ca[1], aa[2] + uz * qdd + ca[2])
            for i in range(3):
                wk[W_V + i] = vl[i]
                wk[W_V + 3 + i] = va[i]
                wk[W_A + i] = al[i]
                wk[W_A + 3 + i] = aa[i]
            # f = I a + v x* (I v);  v x* (fl, fa) = (va x fl, va x fa + vl x fl)
            fa_ = _inertia_times(j, al[0], al[1], al[2], aa[0], aa[1], aa[2])
            iv = _inertia_times(j, vl[0], vl[1], vl[2], va[0], va[1], va[2])
            c1 = _cross(va[0], va[1], va[2], iv[0], iv[1], iv[2])
            c2 = _cross(va[0], va[1], va[2], iv[3], iv[4], iv[5])
            c3 = _cross(vl[0], vl[1], vl[2], iv[0], iv[1], iv[2])
            for i in range(3):
                wk[W_F + i] = fa_[i] + c1[i]
                wk[W_F + 3 + i] = fa_[3 + i] + (c2[i] + c3[i])
        for k in range(n - 1, -1, -1):
            j, wk = jt[k], w[k]
            wk[W_VEC + 6] = j[AXIS] * wk[W_F + 3] + j[AXIS + 1] * wk[W_F + 4] + j[AXIS + 2] * wk[W_F + 5]
            par = int(j[PARENT])
            if par >= 0:  # f_parent += X^* f: (R fl, R fa + p x R fl)
                wp = w[par]
                fl = _mv(wk, W_R, wk[W_F], wk[W_F + 1], wk[W_F + 2])
                fa = _mv(wk, W_R, wk[W_F + 3], wk[W_F + 4], wk[W_F + 5])
                c = _cross(j[POS], j[POS + 1], j[POS + 2], fl[0], fl[1], fl[2])
                for i in range(3):
                    wp[W_F + i] += fl[i]
                    wp[W_F + 3 + i] += fa[i] + c[i]
        for i in range(n):
            tau[i] = w[int(perm[i]), W_VEC + 6]

    @njit(**JIT)
    def rnea_dir(dp, ws, q, v, a, dq, dv, da, tau, dtau):
        """tau = rnea(q, v, a) and dtau = d/ds tau(q + s dq, v + s dv, a + s da) at s = 0, i.e.
        T_q dq + T_v dv + M(q) da [N m per unit s], both (n,), robot order, gravity included (its derivative is
        part of T_q). Forward-mode: every quantity of :func:`rnea` carries its derivative along s."""
        n, jt, perm, w = _views(dp, ws)
        _to_pin(perm, q, w, W_VEC)
        _to_pin(perm, v, w, W_VEC + 1)
        _to_pin(perm, a, w, W_VEC + 2)
        _to_pin(perm, dq, w, W_VEC + 3)
        _to_pin(perm, dv, w, W_VEC + 4)
        _to_pin(perm, da, w, W_VEC + 5)
        for k in range(n):
            j, wk = jt[k], w[k]
            _joint_rotation(j, wk[W_VEC], wk, W_R, True, W_RT)
            dqk = wk[W_VEC + 3]
            for i in range(9):
                wk[W_RT + i] *= dqk
            ux, uy, uz = j[AXIS], j[AXIS + 1], j[AXIS + 2]
            qd, qdd, dqd, dqdd = wk[W_VEC + 1], wk[W_VEC + 2], wk[W_VEC + 4], wk[W_VEC + 5]
            par = int(j[PARENT])
            if par < 0:
                vl = (0.0, 0.0, 0.0)
                va = (0.0, 0.0, 0.0)
                vlt = (0.0, 0.0, 0.0)
                vat = (0.0, 0.0, 0.0)
                al = _mtv(wk, W_R, -dp[1], -dp[2], -dp[3])
                alt = _mtv(wk, W_RT, -dp[1], -dp[2], -dp[3])
                aa = (0.0, 0.0, 0.0)
                aat = (0.0, 0.0, 0.0)
            else:
                wp = w[par]
                px, py, pz = j[POS], j[POS + 1], j[POS + 2]
                # value: R^T (lin - p x ang), R^T ang; derivative: R'^T (...) + R^T (lin' - p x ang')
                vl, vlt, va, vat = _dual_to_child(wk, wp, W_V, W_VT, px, py, pz)
                al, alt, aa, aat = _dual_to_child(wk, wp, W_A, W_AT, px, py, pz)
            sx, sy, sz = ux * qd, uy * qd, uz * qd
            stx, sty, stz = ux * dqd, uy * dqd, uz * dqd
            va = (va[0] + sx, va[1] + sy, va[2] + sz)
            vat = (vat[0] + stx, vat[1] + sty, vat[2] + stz)
            cl = _cross(vl[0], vl[1], vl[2], sx, sy, sz)
            ca = _cross(va[0], va[1], va[2], sx, sy, sz)
            clt1 = _cross(vlt[0], vlt[1], vlt[2], sx, sy, sz)
            clt2 = _cross(vl[0], vl[1], vl[2], stx, sty, stz)
            cat1 = _cross(vat[0], vat[1], vat[2], sx, sy, sz)
            cat2 = _cross(va[0], va[1], va[2], stx, sty, stz)
            al = (al[0] + cl[0], al[1] + cl[1], al[2] + cl[2])
            aa = (aa[0] + ux * qdd + ca[0], aa[1] + uy * qdd + ca[1], aa[2] + uz * qdd + ca[2])
            alt = (alt[0] + (clt1[0] + clt2[0]), alt[1] + (clt1[1] + clt2[1]), alt[2] + (clt1[2] + clt2[2]))
            aat = (aat[0] + ux * dqdd + (cat1[0] + cat2[0]), aat[1] + uy * dqdd + (cat1[1] + cat2[1]),
                   aat[2] + uz * dqdd + (cat1[2] + cat2[2]))
            for i in range(3):
                wk[W_V + i] = vl[i]
                wk[W_V + 3 + i] = va[i]
                wk[W_A + i] = al[i]
                wk[W_A + 3 + i] = aa[i]
                wk[W_VT + i] = vlt[i]
                wk[W_VT + 3 + i] = vat[i]
                wk[W_AT + i] = alt[i]
                wk[W_AT + 3 + i] = aat[i]
            # f = I a + v x* (I v), and f' = I a' + v' x* (I v) + v x* (I v')
            ia = _inertia_times(j, al[0], al[1], al[2], aa[0], aa[1], aa[2])
            iat = _inertia_times(j, alt[0], alt[1], alt[2], aat[0], aat[1], aat[2])
            iv = _inertia_times(j, vl[0], vl[1], vl[2], va[0], va[1], va[2])
            ivt = _inertia_times(j, vlt[0], vlt[1], vlt[2], vat[0], vat[1], vat[2])
            c1 = _cross(va[0], va[1], va[2], iv[0], iv[1], iv[2])
            c2 = _cross(va[0], va[1], va[2], iv[3], iv[4], iv[5])
            c3 = _cross(vl[0], vl[1], vl[2], iv[0], iv[1], iv[2])
            d1 = _cross(vat[0], vat[1], vat[2], iv[0], iv[1], iv[2])
            d2 = _cross(vat[0], vat[1], vat[2], iv[3], iv[4], iv[5])
            d3 = _cross(vlt[0], vlt[1], vlt[2], iv[0], iv[1], iv[2])
            e1 = _cross(va[0], va[1], va[2], ivt[0], ivt[1], ivt[2])
            e2 = _cross(va[0], va[1], va[2], ivt[3], ivt[4], ivt[5])
            e3 = _cross(vl[0], vl[1], vl[2], ivt[0], ivt[1], ivt[2])
            for i in range(3):
                wk[W_F + i] = ia[i] + c1[i]
                wk[W_F + 3 + i] = ia[3 + i] + (c2[i] + c3[i])
                wk[W_FT + i] = iat[i] + (d1[i] + e1[i])
                wk[W_FT + 3 + i] = iat[3 + i] + ((d2[i] + d3[i]) + (e2[i] + e3[i]))
        for k in range(n - 1, -1, -1):
            j, wk = jt[k], w[k]
            ux, uy, uz = j[AXIS], j[AXIS + 1], j[AXIS + 2]
            wk[W_VEC + 6] = ux * wk[W_F + 3] + uy * wk[W_F + 4] + uz * wk[W_F + 5]
            wk[W_VEC + 7] = ux * wk[W_FT + 3] + uy * wk[W_FT + 4] + uz * wk[W_FT + 5]
            par = int(j[PARENT])
            if par >= 0:  # f_parent += (R fl, R fa + p x R fl), and its derivative
                wp = w[par]
                px, py, pz = j[POS], j[POS + 1], j[POS + 2]
                fl = _mv(wk, W_R, wk[W_F], wk[W_F + 1], wk[W_F + 2])
                fa = _mv(wk, W_R, wk[W_F + 3], wk[W_F + 4], wk[W_F + 5])
                c = _cross(px, py, pz, fl[0], fl[1], fl[2])
                r1 = _mv(wk, W_RT, wk[W_F], wk[W_F + 1], wk[W_F + 2])
                r2 = _mv(wk, W_R, wk[W_FT], wk[W_FT + 1], wk[W_FT + 2])
                flt = (r1[0] + r2[0], r1[1] + r2[1], r1[2] + r2[2])
                r1 = _mv(wk, W_RT, wk[W_F + 3], wk[W_F + 4], wk[W_F + 5])
                r2 = _mv(wk, W_R, wk[W_FT + 3], wk[W_FT + 4], wk[W_FT + 5])
                ct = _cross(px, py, pz, flt[0], flt[1], flt[2])
                for i in range(3):
                    wp[W_F + i] += fl[i]
                    wp[W_F + 3 + i] += fa[i] + c[i]
                    wp[W_FT + i] += flt[i]
                    wp[W_FT + 3 + i] += (r1[i] + r2[i]) + ct[i]
        for i in range(n):
            tau[i] = w[int(perm[i]), W_VEC + 6]
            dtau[i] = w[int(perm[i]), W_VEC + 7]

    @njit(**JIT)
    def crba(dp, ws, q, M):
        """M (n, n) = M(q) [kg m^2], robot order (composite rigid bodies; symmetric by construction)."""
        n, jt, perm, w = _views(dp, ws)
        Mp = _pin_matrix(ws, n)
        for r in range(n):
            for c in range(n):
                Mp[r, c] = 0.0  # entries of two joints on different branches stay zero
        _to_pin(perm, q, w, W_VEC)
        for k in range(n):
            j, wk = jt[k], w[k]
            _joint_rotation(j, wk[W_VEC], wk, W_R, False, 0)
            wk[W_Y] = j[MASS]
            for i in range(3):
                wk[W_Y + 1 + i] = j[HVEC + i]
            for i in range(9):
                wk[W_Y + 4 + i] = j[IO + i]
        for k in range(n - 1, -1, -1):
            j, wk = jt[k], w[k]
            ux, uy, uz = j[AXIS], j[AXIS + 1], j[AXIS + 2]
            # F = Y S = (axis x h, I_o axis), in joint k's frame, then carried up the ancestors
            fl = _cross(ux, uy, uz, wk[W_Y + 1], wk[W_Y + 2], wk[W_Y + 3])
            fa = _mv(wk, W_Y + 4, ux, uy, uz)
            Mp[k, k] = ux * fa[0] + uy * fa[1] + uz * fa[2]
            a = k
            while int(jt[a, PARENT]) >= 0:
                ja, wa = jt[a], w[a]
                fl = _mv(wa, W_R, fl[0], fl[1], fl[2])
                fa = _mv(wa, W_R, fa[0], fa[1], fa[2])
                c = _cross(ja[POS], ja[POS + 1], ja[POS + 2], fl[0], fl[1], fl[2])
                fa = (fa[0] + c[0], fa[1] + c[1], fa[2] + c[2])
                a = int(ja[PARENT])
                jp = jt[a]
                val = jp[AXIS] * fa[0] + jp[AXIS + 1] * fa[1] + jp[AXIS + 2] * fa[2]
                Mp[a, k] = val
                Mp[k, a] = val
            par = int(j[PARENT])
            if par >= 0:  # Y_parent += Y carried by (R, p): h' = R h + m p, I' = R I R^T - [p][R h] - [R h + m p][p]
                wp = w[par]
                m = wk[W_Y]
                px, py, pz = j[POS], j[POS + 1], j[POS + 2]
                rh = _mv(wk, W_R, wk[W_Y + 1], wk[W_Y + 2], wk[W_Y + 3])
                hp = (rh[0] + m * px, rh[1] + m * py, rh[2] + m * pz)
                wp[W_Y] += m
                for i in range(3):
                    wp[W_Y + 1 + i] += hp[i]
                p3 = (px, py, pz)
                for r in range(3):
                    for c_ in range(3):
                        s = 0.0  # (R I R^T)[r, c_]
                        for u in range(3):
                            t = 0.0
                            for v_ in range(3):
                                t += wk[W_Y + 4 + 3 * u + v_] * wk[W_R + 3 * c_ + v_]
                            s += wk[W_R + 3 * r + u] * t
                        # [a][b] = b a^T - (a . b) I
                        pr = rh[r] * p3[c_]
                        hr = p3[r] * hp[c_]
                        if r == c_:
                            pr -= p3[0] * rh[0] + p3[1] * rh[1] + p3[2] * rh[2]
                            hr -= hp[0] * p3[0] + hp[1] * p3[1] + hp[2] * p3[2]
                        wp[W_Y + 4 + 3 * r + c_] += s - pr - hr
        Mp = _pin_matrix(ws, n)
        for r in range(n):
            for c in range(n):
                M[r, c] = Mp[int(perm[r]), int(perm[c])]
