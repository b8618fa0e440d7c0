"""Compiled kernels of the model-based baselines, for the compiled closed loop (:mod:`fjr_mujoco.compiled`).

Each law is the controller's ``compute`` followed by ``advance``, on the controller's own nominal model: the
``pin.Model`` it holds (``controller.nominal.dyn.model``) flattened by
:func:`fjr_mujoco.compiled.dynamics.model_params`,
and its K, J, Bm, D1. Never MuJoCo's ``qM``/``qfrc_bias``: those are the plant's (possibly perturbed, rotors
included). A law is two parts:

* **the model's dynamics** it needs, as one or two CasADi graphs built by running
  :mod:`fjr_mujoco.compiled.dynamics`' RNEA, its forward-mode derivative and CRBA on ``SX``
  (:mod:`fjr_mujoco.compiled.sx_numba`): entries of the model that are exactly 0 or +-1 stay numbers and drop out, every
  other entry is a symbol whose value the kernel's parameters carry. Written out as straight-line numba code
  (``dyn0``, ``dyn1``) in a module of the cache folder, compiled once per *model structure*: a perturbed mass,
  length, inertia, K or D1 reuses the compiled code. Against the generic loops of :mod:`fjr_mujoco.compiled.dynamics`
  this cuts the dynamics' cost 3-10 times (panda_flex: RNEA 171 against 729 ns, this machine).
* **the glue** (``<law>_glue`` here, copied into that module as its ``law``, which calls the generated functions
  by name), written element by element in the Python reference's order of operations.

=========================  ====================================================================================
pd_gravity (Tomei 1991)    dyn0: h(qd) by the RNEA at rest
torque_pd (Albu-Schaeffer) dyn0: h(qd) by the RNEA at rest
composite (Spong 1987)     dyn0: M(q1) acc + C q1' + h by one RNEA
rigid_ct                   dyn0: composite's, at the motor angles: M(q2) acc + C q2' + h by one RNEA
feedback_linearization     dyn0: M (CRBA), C q1' + h, a = M^-1 (...), T_q q1' + T_v q1'' by forward-mode RNEA
                           (exact where Python uses Pinocchio's analytical derivatives), j = M^-1 (...); dyn1:
                           the first-order term T_q v + T_v a + M j at a point of the Taylor path, called for both
                           ends (one copy of the code: a law's machine code competes with MuJoCo's for the
                           instruction cache); N2 by the same
                           central difference with the same step as the Python code; the reference up to the snap
                           (``Kernel.needs_snap``)
command_filtered           dyn0: M, f2 = -M^-1 (C x2 + h + D1 x2 + K x1), G2 = M^-1 K; G2^-1 b as K^-1 M b;
                           the filters' exact zero-order-hold map (scipy's ``expm``) and the compensators' decays
                           exp(-k dt) precomputed per control period (``at_period``)
=========================  ====================================================================================

Linear systems with M are solved by L D L^T without pivoting, one reciprocal per pivot (``sx_numba.factor``; M is
symmetric positive definite). The dynamics are compiled with numba's ``fastmath={"contract"}`` and nothing else of
fast-math: LLVM may fuse a product and the sum it feeds into one multiply-add where the CPU has it (panda_flex,
feedback linearisation: dyn0 1130 -> 1010 ns, dyn1 708 -> 624 ns; with L D L^T dyn0 942 ns; this machine, an AMD
EPYC with FMA). What differs from Python is rounding only: Pinocchio's and this RNEA order their sums differently,
fused multiply-adds round once where two roundings were, BLAS's matrix products and LAPACK's pivoted solves differ
likewise; ``tests/test_fast_baselines.py`` bounds the effect on whole runs.

Parameter vector of every kernel: ``[n, constants_at, X0_at, Y0_at, X1_at, Y1_at, scratch_at, 0, constants...,
X0, Y0, X1, Y1, scratch]``: the head is the named layout :data:`HEADER` and each law's constants
:data:`CONSTANTS` ``[law]``, which ``<law>_kernel`` packs by name and its glue reads by name; X and Y are the
generated functions' inputs and outputs (each X's CasADi inputs end with the model's symbol values, which the glue
never writes; a paired function's second-point inputs follow them), the scratch holds the vectors a law writes
every call: a law allocates nothing. The glue is jitted without numba's on-disk cache: it is inlined into the
law's entry (``codegen.law_entry``), whose cache key covers this module (numba's own cache would not notice a change
in it).
"""

from __future__ import annotations

import math

import numpy as np

from fjr_mujoco.compiled import dynamics as fd
from fjr_mujoco.compiled import sx_numba as sxn
from fjr_mujoco.compiled.codegen import cached_module
from fjr_mujoco.compiled.kernel import Kernel
from fjr_mujoco.compiled.slots import Layout, N, at, joints
from fjr_mujoco.errors import ConfigError

#: see compiled.dynamics.JIT; no on-disk cache (module docstring); inlined by numba into the control callback (a
#: call that passes arrays costs about 40 ns: the slices and array structs of the glue are then the callback's own
#: locals)
LAW_JIT = dict(error_model="numpy", boundscheck=False, inline="always")
VECS = 16  # the law scratch: n-vectors (the matrices a law reads are the generated functions' outputs)

#: the head of every kernel's parameters: n, where the constants, X0, Y0, X1, Y1 and the scratch start, a spare word
HEADER = Layout("baseline header", (("n", 1), ("constants", 1), ("x0", 1), ("y0", 1), ("x1", 1), ("y1", 1),
                                    ("scratch", 1), ("spare", 1)))
H_N, H_CONSTANTS, H_X0, H_Y0, H_X1, H_Y1, H_SCRATCH = (HEADER.slot(k) for k in HEADER.names[:7])
#: each law's constants (``<law>_kernel`` packs them, its glue reads them by these names)
CONSTANTS = {
    "pd_gravity": Layout("pd_gravity constants", (("K", N), ("kp", N), ("kd", N))),
    "torque_pd": Layout("torque_pd constants", (("K", N), ("kp", N), ("kd", N), ("kt", N))),
    "composite": Layout("composite constants", (("J", N), ("D1", N), ("Bm", N), ("kp", N), ("kd", N), ("kv", N))),
    "feedback_linearization": Layout("feedback_linearization constants", (
        ("K", N), ("J", N), ("Bm", N), ("D1", N), ("k0", 1), ("k1", 1), ("k2", 1), ("k3", 1),
        ("second_order_step", 1))),
    "command_filtered": Layout("command_filtered constants", (
        ("K", N), ("J", N), ("Bm", N), ("D1", N), ("k1", N), ("k2", N), ("k3", N), ("k4", N), ("w", 1),
        ("filter_input", 1), ("wn", 1), ("zeta", 1),
        ("phi", 6), ("decay", N), ("decay2", N), ("decay3", N))),  # command_filtered_at_period
    "rigid_ct": Layout("rigid_ct constants", (("J", N), ("D1", N), ("Bm", N), ("kp", N), ("kd", N))),
}
#: each law's logged signals (n each), in the controller's order
SIGNALS = {
    "pd_gravity": Layout("pd_gravity signals", (("z1", N), ("q2d", N))),
    "torque_pd": Layout("torque_pd signals", (("z1", N), ("tau_J", N), ("u_theta", N))),
    "composite": Layout("composite signals", (("z1", N), ("u_slow", N), ("u_fast", N))),
    "feedback_linearization": Layout("feedback_linearization signals", (("z1", N), ("e1", N), ("e2", N), ("e3", N))),
    "command_filtered": Layout("command_filtered signals", tuple((k, N) for k in ("z1", "z2", "z3", "z4", "v1",
                                                                                   "xi1"))),
    "rigid_ct": Layout("rigid_ct signals", (("z1", N), ("e_motor", N))),
}
#: command_filtered's states: the filters' outputs and rates and the compensators, (3, n) each, row-major
CF_STATE = Layout("command_filtered states", (("xc", "3n"), ("dxc", "3n"), ("xi", "3n")))
PDG_K, PDG_KP, PDG_KD = (CONSTANTS["pd_gravity"].at(k) for k in ("K", "kp", "kd"))
PDG_G_Z1, PDG_G_Q2D = (SIGNALS["pd_gravity"].at(k) for k in SIGNALS["pd_gravity"].names)
TPD_G_Z1, TPD_G_TAU_J, TPD_G_U_THETA = (SIGNALS["torque_pd"].at(k) for k in SIGNALS["torque_pd"].names)
CMP_G_Z1, CMP_G_U_SLOW, CMP_G_U_FAST = (SIGNALS["composite"].at(k) for k in SIGNALS["composite"].names)
FL_G_Z1, FL_G_E1, FL_G_E2, FL_G_E3 = (SIGNALS["feedback_linearization"].at(k)
                                      for k in SIGNALS["feedback_linearization"].names)
CF_G_Z1, CF_G_Z2, CF_G_Z3, CF_G_Z4, CF_G_V1, CF_G_XI1 = (SIGNALS["command_filtered"].at(k)
                                                         for k in SIGNALS["command_filtered"].names)
CF_S_XC, CF_S_DXC, CF_S_XI = (CF_STATE.at(k) for k in CF_STATE.names)
RCT_J, RCT_D1, RCT_BM, RCT_KP, RCT_KD = (CONSTANTS["rigid_ct"].at(k) for k in CONSTANTS["rigid_ct"].names)
RCT_G_Z1, RCT_G_E_MOTOR = (SIGNALS["rigid_ct"].at(k) for k in SIGNALS["rigid_ct"].names)
TPD_K, TPD_KP, TPD_KD, TPD_KT = (CONSTANTS["torque_pd"].at(k) for k in ("K", "kp", "kd", "kt"))
CMP_J, CMP_D1, CMP_BM, CMP_KP, CMP_KD, CMP_KV = (CONSTANTS["composite"].at(k)
                                                 for k in ("J", "D1", "Bm", "kp", "kd", "kv"))
FL_K, FL_J, FL_BM, FL_D1, FL_K0, FL_K1, FL_K2, FL_K3, FL_STEP = (
    CONSTANTS["feedback_linearization"].at(k) for k in CONSTANTS["feedback_linearization"].names)
(CF_K, CF_J, CF_BM, CF_D1, CF_K1, CF_K2, CF_K3, CF_K4, CF_W, CF_FILTER, CF_WN, CF_ZETA, CF_PHI, CF_DECAY) = (
    CONSTANTS["command_filtered"].at(k) for k in CONSTANTS["command_filtered"].names[:14])
#: the names a glue reads, imported by the generated module that holds it (_law_source)
_GLUE_NAMES = ("LAW_JIT", "_matvec", "_max_abs", "_parts", "_vec", "at", "joints",
               *(k for k, v in tuple(globals().items())
                 if k.split("_")[0] in ("PDG", "TPD", "CMP", "FL", "CF", "RCT") and isinstance(v, int | tuple)))

if fd.njit is not None:
    njit = fd.njit

    @njit(**LAW_JIT)
    def _parts(p):
        """(n, constants, X0, Y0, X1, Y1, law scratch) of a kernel parameter vector (layout: module docstring)."""
        n = int(p[H_N])
        c0, x0, y0, x1, y1, s0 = (int(p[H_CONSTANTS]), int(p[H_X0]), int(p[H_Y0]), int(p[H_X1]), int(p[H_Y1]),
                                  int(p[H_SCRATCH]))
        return n, p[c0:x0], p[x0:y0], p[y0:x1], p[x1:y1], p[y1:s0], p[s0:]

    @njit(**LAW_JIT)
    def _vec(sc, k, n):
        o = k * n
        return sc[o:o + n]

    @njit(**LAW_JIT)
    def _matvec(M, x, out):
        """out = M x for M (n, n) stored row-major in a flat array (no reshape: numba's costs a call, ~20 ns),
        each row summed in index order."""
        n = x.size
        for r in range(n):
            s = 0.0
            for c in range(n):
                s += M[r * n + c] * x[c]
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

    # ---- pd_gravity and torque_pd: gravity compensation at qd (dyn0: qd -> h(qd)) ------------------------------
    @njit(**LAW_JIT)
    def pd_gravity_glue(dyn0, dyn1, t, meas, ref, p, st, u, sig, dt):
        """PDGravityController.compute. Constants: K, kp, kd (n each). sig: z1, q2d."""
        n, c, X, g, _, _, _ = _parts(p)
        K, kp, kd = joints(c, PDG_K, n), joints(c, PDG_KP, n), joints(c, PDG_KD, n)
        for i in range(n):
            X[i] = ref[0, i]
        dyn0(X, g)
        for i in range(n):
            q2d = ref[0, i] + g[i] / K[i]
            u[i] = kp[i] * (q2d - meas[2, i]) - kd[i] * meas[3, i] + g[i]
            sig[at(PDG_G_Z1, n) + i] = meas[0, i] - ref[0, i]
            sig[at(PDG_G_Q2D, n) + i] = q2d

    @njit(**LAW_JIT)
    def torque_pd_glue(dyn0, dyn1, t, meas, ref, p, st, u, sig, dt):
        """TorquePDController.compute. Constants: K, kp, kd, kt (n each). sig: z1, tau_J, u_theta."""
        n, c, X, g, _, _, _ = _parts(p)
        K, kp, kd, kt = joints(c, TPD_K, n), joints(c, TPD_KP, n), joints(c, TPD_KD, n), joints(c, TPD_KT, n)
        for i in range(n):
            X[i] = ref[0, i]
        dyn0(X, g)
        for i in range(n):
            q2d = ref[0, i] + g[i] / K[i]
            tau_j = K[i] * (meas[2, i] - meas[0, i])
            u_theta = kp[i] * (q2d - meas[2, i]) - kd[i] * meas[3, i] + g[i]
            u[i] = (1 + kt[i]) * u_theta - kt[i] * tau_j
            sig[at(TPD_G_Z1, n) + i] = meas[0, i] - ref[0, i]
            sig[at(TPD_G_TAU_J, n) + i] = tau_j
            sig[at(TPD_G_U_THETA, n) + i] = u_theta

    # ---- composite (dyn0: q, v, acc -> M acc + C v + h in one RNEA) ----------------------------------------------
    @njit(**LAW_JIT)
    def composite_glue(dyn0, dyn1, t, meas, ref, p, st, u, sig, dt):
        """CompositeController.compute. Constants: J, D1, Bm, kp, kd, kv (n each). sig: z1, u_slow, u_fast."""
        n, c, X, tau, _, _, _ = _parts(p)
        J, D1, Bm = joints(c, CMP_J, n), joints(c, CMP_D1, n), joints(c, CMP_BM, n)
        kp, kd, kv = joints(c, CMP_KP, n), joints(c, CMP_KD, n), joints(c, CMP_KV, n)
        q, v = meas[0], meas[1]
        for i in range(n):
            e, de = q[i] - ref[0, i], v[i] - ref[1, i]
            X[i] = q[i]
            X[n + i] = v[i]
            X[2 * n + i] = ref[2, i] - kd[i] * de - kp[i] * e
            sig[at(CMP_G_Z1, n) + i] = e
        dyn0(X, tau)
        for i in range(n):
            u_s = tau[i] + J[i] * X[2 * n + i] + (D1[i] + Bm[i]) * v[i]
            u_f = kv[i] * (v[i] - meas[3, i])
            u[i] = u_s + u_f
            sig[at(CMP_G_U_SLOW, n) + i] = u_s
            sig[at(CMP_G_U_FAST, n) + i] = u_f

    # ---- rigid computed torque on the motor angles (dyn0: composite's q, v, acc -> M acc + C v + h) ----------
    @njit(**LAW_JIT)
    def rigid_ct_glue(dyn0, dyn1, t, meas, ref, p, st, u, sig, dt):
        """RigidCTController.compute. Constants: J, D1, Bm, kp, kd (n each). sig: z1, e_motor."""
        n, c, X, tau, _, _, _ = _parts(p)
        J, D1, Bm = joints(c, RCT_J, n), joints(c, RCT_D1, n), joints(c, RCT_BM, n)
        kp, kd = joints(c, RCT_KP, n), joints(c, RCT_KD, n)
        q, v = meas[2], meas[3]
        for i in range(n):
            e, de = q[i] - ref[0, i], v[i] - ref[1, i]
            X[i] = q[i]
            X[n + i] = v[i]
            X[2 * n + i] = ref[2, i] - kd[i] * de - kp[i] * e
            sig[at(RCT_G_Z1, n) + i] = meas[0, i] - ref[0, i]
            sig[at(RCT_G_E_MOTOR, n) + i] = e
        dyn0(X, tau)
        for i in range(n):
            u[i] = tau[i] + J[i] * X[2 * n + i] + (D1[i] + Bm[i]) * v[i]

    # ---- feedback linearisation --------------------------------------------------------------------------------
    @njit(**LAW_JIT)
    def feedback_linearization_glue(dyn0, dyn1, t, meas, ref, p, st, u, sig, dt):
        """FeedbackLinearizationController.compute (link_derivatives, snap_free_term). dyn0: q, v, q2, q2' -> a, j, M
        (row-major); dyn1: q, v, a, j and (s, s^2/2, s^3/6) -> the first-order term T_q q(s)' + T_v q(s)'' + M j on
        the Taylor path, for s = h and s = -h at once: one copy of the code on two-lane vectors
        (fjr_mujoco.compiled.f64x2), each packed operation doing both ends (panda_flex: 348 ns against 630 ns for two
        calls; a law's machine code also competes with MuJoCo's for the instruction cache: 1.38 of rollout with
        both ends in one scalar function, 1.20 with one scalar end called twice). Constants: K, J,
        Bm, D1 (n each), k0, k1, k2, k3, second_order_step. ref: rows qd to the snap (5, n). sig: z1, e1, e2, e3."""
        n, c, X0, Y0, X1, Y1, sc = _parts(p)
        K, J, Bm, D1 = joints(c, FL_K, n), joints(c, FL_J, n), joints(c, FL_BM, n), joints(c, FL_D1, n)
        k0, k1, k2, k3, step = (c[at(FL_K0, n)], c[at(FL_K1, n)], c[at(FL_K2, n)], c[at(FL_K3, n)],
                                c[at(FL_STEP, n)])
        b, mw = _vec(sc, 0, n), _vec(sc, 1, n)
        fpm = sc[2 * n:4 * n]
        q, v, q2, dq2 = meas[0], meas[1], meas[2], meas[3]
        for i in range(n):
            X0[i] = q[i]
            X0[n + i] = v[i]
            X0[2 * n + i] = q2[i]
            X0[3 * n + i] = dq2[i]
        dyn0(X0, Y0)  # link_derivatives: a = M^-1 (tau_s - C v - h - D1 v), j = M^-1 (K (q2' - v) - T_q v - ...)
        a, jv, M = Y0[0:n], Y0[n:2 * n], Y0[2 * n:2 * n + n * n]  # M row-major
        for i in range(n):
            X1[i] = q[i]
            X1[n + i] = v[i]
            X1[2 * n + i] = a[i]
        # snap_free_term: central difference of the first-order term along the Taylor path, the Python step
        scale = 1.0
        for x in (_max_abs(v), _max_abs(a) ** 0.5):
            if x > scale:  # Python's max(): a NaN never replaces the running value
                scale = x
        mj = _max_abs(jv)
        if mj > scale * scale * scale:  # as the Python code: the cube root (a pow) only where it can matter
            x = mj ** (1 / 3)
            if x > scale:
                scale = x
        h = step / scale
        for i in range(n):
            X1[3 * n + i] = jv[i]
        e = X1.size - 3  # s and its powers at s = h (lane 0), then at s = -h (lane 1, the last three words)
        for k, o in ((0, 4 * n), (1, e)):
            s = h if k == 0 else -h
            X1[o] = s
            X1[o + 1] = s * s / 2
            X1[o + 2] = s * s * s / 6
        dyn1(X1, Y1)  # both ends at once, on two-lane vectors
        for k in range(2):
            for i in range(n):
                fpm[k * n + i] = Y1[2 * i + k]
        # compute: w = qd'''' - k3 e3 - k2 e2 - k1 e1 - k0 e0, q2'' = a + K^-1 (M w + N2 + D1 j)
        for i in range(n):
            e0, e1, e2, e3 = q[i] - ref[0, i], v[i] - ref[1, i], a[i] - ref[2, i], jv[i] - ref[3, i]
            b[i] = ref[4, i] - k3 * e3 - k2 * e2 - k1 * e1 - k0 * e0
            sig[at(FL_G_Z1, n) + i] = e0
            sig[at(FL_G_E1, n) + i] = e1
            sig[at(FL_G_E2, n) + i] = e2
            sig[at(FL_G_E3, n) + i] = e3
        _matvec(M, b, mw)
        for i in range(n):
            n2 = (fpm[i] - fpm[n + i]) / (2 * h)
            ddq2 = a[i] + (mw[i] + n2 + D1[i] * jv[i]) / K[i]
            u[i] = J[i] * ddq2 + Bm[i] * dq2[i] + K[i] * (q2[i] - q[i])

    # ---- command-filtered backstepping -------------------------------------------------------------------------
    @njit(**LAW_JIT)
    def command_filtered_glue(dyn0, dyn1, t, meas, ref, p, st, u, sig, dt):
        """CommandFilteredController.compute then advance. dyn0: x1, x2 -> f2 = -M^-1 (C x2 + h + D1 x2 + K x1),
        G2 = M^-1 K and M (both row-major). Constants: K, J, Bm, D1, k1, k2, k3, k4 (n each), w, filter_input (1.0:
        that compensator form, else cascade), wn, zeta, then (filled by command_filtered_at_period) the filter map
        phi[0, 0:3], phi[1, 0:3] and exp(-k_i dt) for the three compensators (3 n). st: xc (3, n), dxc (3, n),
        xi (3, n) row-major. sig: z1, z2, z3, z4, v1, xi1."""
        n, c, X0, Y0, _, _, sc = _parts(p)
        K, J, Bm = joints(c, CF_K, n), joints(c, CF_J, n), joints(c, CF_BM, n)
        k1, k2, k3, k4 = joints(c, CF_K1, n), joints(c, CF_K2, n), joints(c, CF_K3, n), joints(c, CF_K4, n)
        wgt, filt = c[at(CF_W, n)], c[at(CF_FILTER, n)]
        o = at(CF_PHI, n)
        phi = c[o:o + 6]
        o = at(CF_DECAY, n)
        dec = c[o:o + 3 * n]  # decay, decay2, decay3: (3, n) row-major, as every matrix here (no reshape: _matvec)
        o0, o1, o2 = at(CF_S_XC, n), at(CF_S_DXC, n), at(CF_S_XI, n)
        xc, dxc, xi = st[o0:o0 + 3 * n], st[o1:o1 + 3 * n], st[o2:o2 + 3 * n]
        b, tmp, gx, v2, x3_0 = _vec(sc, 0, n), _vec(sc, 1, n), _vec(sc, 2, n), _vec(sc, 3, n), _vec(sc, 4, n)
        x0 = sc[5 * n:8 * n]
        x1, x2, x3, x4 = meas[0], meas[1], meas[2], meas[3]
        sub = 1.0 if filt != 0.0 else 0.0
        for i in range(n):
            X0[i] = x1[i]
            X0[n + i] = x2[i]
        dyn0(X0, Y0)  # _virtual's f2 and G2, and M
        f2, G2, M = Y0[0:n], Y0[n:n + n * n], Y0[n + n * n:n + 2 * n * n]
        for i in range(n):
            z1 = x1[i] - ref[0, i]
            v1 = z1 - xi[i]
            x0[i] = -k1[i] * z1 + ref[1, i] - sub * xi[n + i]
            z2 = x2[i] - xc[i]
            v2[i] = z2 - xi[n + i]
            b[i] = -k2[i] * z2 + dxc[i] - f2[i] - v1
            sig[at(CF_G_Z1, n) + i] = z1
            sig[at(CF_G_Z2, n) + i] = z2
            sig[at(CF_G_V1, n) + i] = v1
            sig[at(CF_G_XI1, n) + i] = xi[i]
        _matvec(M, b, x3_0)  # G2^-1 b = K^-1 M b (G2 = M^-1 K, K diagonal)
        for i in range(n):
            x3_0[i] = x3_0[i] / K[i]
        for i in range(n):  # G2^T v2
            s = 0.0
            for r in range(n):
                s += G2[r * n + i] * v2[r]
            gx[i] = s
        for i in range(n):
            x0[n + i] = x3_0[i] - sub * xi[2 * n + i]
            z3 = x3[i] - xc[n + i]
            v3 = z3 - xi[2 * n + i]
            x0[2 * n + i] = -k3[i] * z3 + dxc[n + i] - wgt * gx[i]
            z4 = x4[i] - xc[2 * n + i]
            f4 = -(Bm[i] * x4[i] + K[i] * (x3[i] - x1[i])) / J[i]
            u[i] = J[i] * (-k4[i] * z4 + dxc[2 * n + i] - f4 - v3)
            sig[at(CF_G_Z3, n) + i] = z3
            sig[at(CF_G_Z4, n) + i] = z4
        # advance: compensators exact in their own decay, inputs held; filters by the exact map
        for i in range(n):
            tmp[i] = xc[n + i] - x0[n + i]
        _matvec(G2, tmp, gx)  # G2 (x3c - x3^0)
        if sub == 0.0:  # cascade: + G2 xi3 (and xi2 into xi1's input)
            _matvec(G2, xi[2 * n:3 * n], tmp)
        for i in range(n):
            w0 = xc[i] - x0[i]
            w1 = gx[i]
            w2 = xc[2 * n + i] - x0[2 * n + i]
            if sub == 0.0:
                w0 += xi[n + i]
                w1 += tmp[i]
            xi[i] = w0 / k1[i] + (xi[i] - w0 / k1[i]) * dec[i]
            xi[n + i] = w1 / k2[i] + (xi[n + i] - w1 / k2[i]) * dec[n + i]
            xi[2 * n + i] = w2 / k3[i] + (xi[2 * n + i] - w2 / k3[i]) * dec[2 * n + i]
        for i in range(3 * n):
            a, da, x = xc[i], dxc[i], x0[i]
            xc[i] = phi[0] * a + phi[1] * da + phi[2] * x
            dxc[i] = phi[3] * a + phi[4] * da + phi[5] * x


# ---------------------------------------------------------------------------------------------------------------
# the model's dynamics as CasADi graphs (fjr_mujoco.compiled.sx_numba): (inputs, outputs, paired inputs) of one or two
# functions per law
# ---------------------------------------------------------------------------------------------------------------
def _sx_gravity(n, dp, ex):
    import casadi as ca
    q = ca.SX.sym("q", n)
    g = sxn.rnea(dp, ca.vertsplit(q), [0.0] * n, [0.0] * n, True)
    return [([q], [ca.vertcat(*g)], ())]


def _sx_composite(n, dp, ex):
    import casadi as ca
    q, v, acc = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("acc", n)
    tau = sxn.rnea(dp, ca.vertsplit(q), ca.vertsplit(v), ca.vertsplit(acc), True)
    return [([q, v, acc], [ca.vertcat(*tau)], ())]


def _rows(M) -> list:
    return [x for r in M for x in r]


def _sx_feedback_linearization(n, dp, ex):
    """dyn0: link_derivatives' a, j and M; dyn1: the first-order term T_q q' + T_v q'' + M q''' at the Taylor path's
    point s (q(s) = q + s v + s^2/2 a + s^3/6 j, its rate and acceleration), s and its powers given, evaluated at two
    points s at once (the inputs that differ between them: the third entry of each function, as
    sx_numba.numba_source's ``paired``)."""
    import casadi as ca
    K, D1 = ex
    ins = [ca.SX.sym(nm, n) for nm in ("q", "v", "q2", "dq2")]
    q, v, q2, dq2 = (ca.vertsplit(x) for x in ins)
    M = sxn.crba(dp, q)
    lu = sxn.factor(M)
    bias = sxn.rnea(dp, q, v, [0.0] * n, True)
    a = sxn.solve(lu, [K[i] * (q2[i] - q[i]) - bias[i] - D1[i] * v[i] for i in range(n)])
    _, d = sxn.rnea_dir(dp, q, v, a, v, a, [0.0] * n)
    j = sxn.solve(lu, [K[i] * (dq2[i] - v[i]) - d[i] - D1[i] * a[i] for i in range(n)])
    f0 = (ins, [ca.vertcat(*a), ca.vertcat(*j), ca.vertcat(*_rows(M))], ())
    ins = [ca.SX.sym(nm, n) for nm in ("q", "v", "a", "j")] + [ca.SX.sym("s", 3)]
    q, v, a, j, (s, c2, c3) = (ca.vertsplit(x) for x in ins)
    qs = [q[i] + s * v[i] + c2 * a[i] + c3 * j[i] for i in range(n)]
    vs = [v[i] + s * a[i] + c2 * j[i] for i in range(n)]
    as_ = [a[i] + s * j[i] for i in range(n)]
    paired = (4 * n, 4 * n + 1, 4 * n + 2)  # s, s^2/2, s^3/6 differ between the two ends
    return [f0, (ins, [ca.vertcat(*sxn.rnea_dir(dp, qs, vs, as_, vs, as_, j)[1])], paired)]


def _sx_command_filtered(n, dp, ex):
    """dyn0: _virtual's f2 = -M^-1 (C x2 + h + D1 x2 + K x1), G2 = M^-1 K, and M."""
    import casadi as ca
    K, D1 = ex
    ins = [ca.SX.sym("x1", n), ca.SX.sym("x2", n)]
    x1, x2 = (ca.vertsplit(x) for x in ins)
    M = sxn.crba(dp, x1)
    lu = sxn.factor(M)
    bias = sxn.rnea(dp, x1, x2, [0.0] * n, True)
    f2 = sxn.solve(lu, [bias[i] + D1[i] * x2[i] + K[i] * x1[i] for i in range(n)])
    cols = [sxn.solve(lu, [K[i] if i == col else 0.0 for i in range(n)]) for col in range(n)]
    G2 = [[cols[c][r] for c in range(n)] for r in range(n)]
    return [(ins, [ca.vertcat(*[-x for x in f2]), ca.vertcat(*_rows(G2)), ca.vertcat(*_rows(M))], ())]


#: law -> (graph builder, whether K and D1 enter the graphs)
_SX = {"pd_gravity": (_sx_gravity, False), "torque_pd": (_sx_gravity, False), "composite": (_sx_composite, False),
       "feedback_linearization": (_sx_feedback_linearization, True),
       "command_filtered": (_sx_command_filtered, True), "rigid_ct": (_sx_composite, False)}
_MODULES: dict[tuple, tuple] = {}


def _law_source(law: str) -> str:
    """``<law>_glue``'s source as ``law(t, meas, ref, p, st, u, sig, dt)`` calling the module's ``dyn0`` and ``dyn1``:
    called by name, not passed in, so the callback that calls it can be cached (numba cannot cache code that holds
    a function object as a value)."""
    import inspect
    import textwrap
    src = textwrap.dedent(inspect.getsource(globals()[f"{law}_glue"].py_func))
    head = f"def {law}_glue(dyn0, dyn1, t, meas, ref, p, st, u, sig, dt):"
    if head not in src:
        raise ConfigError(f"fast_baselines: {law}_glue's signature is not {head!r}")
    return src.replace(head, "def law(t, meas, ref, p, st, u, sig, dt):  # no on-disk cache: inlined into the entry")


def generated(law: str, nominal):
    """(module holding ``dyn0``, ``dyn1`` and ``law``, [(X words, Y words) of each dynamics function], the model's
    symbol values) of ``law`` on ``nominal``: the graphs are built, written out and compiled once per model
    structure (:func:`fjr_mujoco.compiled.sx_numba.model_symbols`) and process; numba's cache keeps the compiled
    dynamics across processes."""
    import casadi as ca

    build, with_kd = _SX[law]
    dp0 = fd.model_params(nominal.dyn.model, nominal.dyn._perm)
    extra = (nominal.K, nominal.D1) if with_kd else ()
    vals, signature = sxn.structure(dp0, *extra)
    key = (law, signature)
    if key not in _MODULES:
        dp, ex, syms, _, _ = sxn.model_symbols(dp0, *extra)
        P = ca.vertcat(*syms) if syms else ca.SX(0, 1)
        parts, sizes = [], []
        for k, (ins, outs, paired) in enumerate(build(nominal.n, dp, ex)):
            f = ca.Function(f"dyn{k}", [*ins, P], outs, {"cse": True})
            parts.append(sxn.numba_source(f, f"dyn{k}", paired=paired, contract=True))
            sizes.append((*sxn.sizes(f, paired), sxn.sizes(f)[0]))  # X, Y words; the end of the symbol values
        if len(parts) == 1:
            parts.append("dyn1 = dyn0\n")
        text = "\n".join([
            f'"""Generated by compiled.laws.baselines from CasADi {ca.__version__}: {law} on one model structure',
            f'(n = {nominal.n}): its dynamics, then its glue as written in compiled.laws.baselines. Do not edit."""',
            "# ruff: noqa", "import math", "", "from numba import njit", "",
            f"from fjr_mujoco.compiled.laws.baselines import {', '.join(_GLUE_NAMES)}", sxn.PAIRED_IMPORTS, "",
            "",
            "\n\n".join(parts), "", _law_source(law)])
        mod = cached_module(text, f"fjr_{law}_n{nominal.n}", "laws", (ca.__version__,))
        _MODULES[key] = (mod, sizes)
    mod, sizes = _MODULES[key]
    return mod, sizes, vals


# ---------------------------------------------------------------------------------------------------------------
# builders
# ---------------------------------------------------------------------------------------------------------------
def _kernel_for(law: str, c, constants: dict, nstate: int, pack, signals, **kw) -> Kernel:
    """The Kernel of ``law`` on the controller's nominal model (parameter layout: module docstring), its
    ``constants`` by name (:data:`CONSTANTS`)."""
    n = c.nominal.n
    mod, sizes, vals = generated(law, c.nominal)
    body = CONSTANTS[law].pack(n, constants)
    blocks = []
    for nx, ny, end in (sizes + [(0, 0, 0)])[:2]:
        x = np.zeros(nx)
        if nx:
            x[end - vals.size:end] = vals  # the model's symbol values: the last input of every dynamics function
        blocks += [x, np.zeros(ny)]
    starts = np.cumsum([HEADER.size(n), body.size, *(b.size for b in blocks)])
    head = HEADER.pack(n, dict(zip(("constants", "x0", "y0", "x1", "y1", "scratch"), starts[:6], strict=True))
                       | {"n": n, "spare": 0.0})
    p = np.concatenate([head, body, *blocks, np.zeros(VECS * n)])
    return Kernel(f"{law}_{mod.__name__}", mod.law, p, nstate, pack, signals, **kw)


def _signals(law: str, n: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
    return SIGNALS[law].signals(n)


def _no_state(_controller) -> np.ndarray:
    return np.zeros(0)


def pd_gravity_kernel(c) -> Kernel:
    nm = c.nominal
    return _kernel_for("pd_gravity", c, dict(K=nm.K, kp=c.kp, kd=c.kd), 0, _no_state,
                       _signals("pd_gravity", c.n))


def torque_pd_kernel(c) -> Kernel:
    nm = c.nominal
    return _kernel_for("torque_pd", c, dict(K=nm.K, kp=c.kp, kd=c.kd, kt=c.kt), 0, _no_state,
                       _signals("torque_pd", c.n))


def composite_kernel(c) -> Kernel:
    nm = c.nominal
    return _kernel_for("composite", c, dict(J=nm.J, D1=nm.D1, Bm=nm.Bm, kp=c.kp, kd=c.kd, kv=c.kv), 0, _no_state,
                       _signals("composite", c.n))


def rigid_ct_kernel(c) -> Kernel:
    nm = c.nominal
    return _kernel_for("rigid_ct", c, dict(J=nm.J, D1=nm.D1, Bm=nm.Bm, kp=c.kp, kd=c.kd), 0, _no_state,
                       _signals("rigid_ct", c.n))


def feedback_linearization_kernel(c) -> Kernel:
    nm = c.nominal
    k0, k1, k2, k3 = c.k
    return _kernel_for("feedback_linearization", c, dict(K=nm.K, J=nm.J, Bm=nm.Bm, D1=nm.D1, k0=k0, k1=k1, k2=k2,
                                                         k3=k3, second_order_step=c.second_order_step), 0,
                       _no_state, _signals("feedback_linearization", c.n), needs_snap=True)


def command_filtered_at_period(p: np.ndarray, dt: float) -> np.ndarray:
    """The command-filtered parameters for the control period dt [s]: the filter map's two used rows and the
    compensators' decays exp(-k_i dt) written into their reserved words, computed with scipy's expm and numpy's
    exp exactly as CommandFilteredController._filter_map and advance compute them."""
    from scipy.linalg import expm
    n = int(p[H_N])
    out = p.copy()
    c = out[int(p[H_CONSTANTS]):int(p[H_X0])]
    lay = CONSTANTS["command_filtered"]

    def get(name):
        return c[lay.span(name, n)]

    wn, zeta = float(get("wn")[0]), float(get("zeta")[0])
    A = np.array([[0.0, 1.0, 0.0], [-wn**2, -2 * zeta * wn, wn**2], [0.0, 0.0, 0.0]])
    phi = expm(A * dt)
    c[lay.span("phi", n)] = np.concatenate([phi[0], phi[1]])
    for k, d in (("k1", "decay"), ("k2", "decay2"), ("k3", "decay3")):
        c[lay.span(d, n)] = np.exp(-get(k) * dt)
    return out


def command_filtered_kernel(c) -> Kernel:
    from fjr_mujoco.controllers.command_filtered import COMPENSATORS
    if c.compensator not in COMPENSATORS:
        raise ConfigError(f"command_filtered: compensator {c.compensator!r} has no compiled form ({COMPENSATORS})")
    nm, g, n = c.nominal, c.gains, c.n

    def pack(ctl) -> np.ndarray:
        return CF_STATE.pack(n, dict(xc=ctl.xc, dxc=ctl.dxc, xi=ctl.xi))  # (3, n) each, row-major

    k1, k2, k3, k4 = c.k
    zeros = np.zeros(n)
    constants = dict(K=nm.K, J=nm.J, Bm=nm.Bm, D1=nm.D1, k1=k1, k2=k2, k3=k3, k4=k4, w=g.w,
                     filter_input=float(c.compensator == "filter_input"), wn=g.wn, zeta=g.zeta,
                     phi=np.zeros(6), decay=zeros, decay2=zeros, decay3=zeros)  # command_filtered_at_period
    return _kernel_for("command_filtered", c, constants, CF_STATE.size(n), pack,
                       _signals("command_filtered", n),
                       at_period=command_filtered_at_period)


def builders() -> dict:
    """Controller class -> kernel builder, for :func:`fjr_mujoco.compiled.kernel.register_kernel`: the function
    ``<name>_kernel`` of this module for every baseline ``name`` of :data:`fjr_mujoco.controllers.BASELINES` that
    has one (docs/contributing.md)."""
    from fjr_mujoco.controllers import BASELINES
    here = globals()
    return {cls: here[f"{name}_kernel"] for name, (cls, _gains) in BASELINES.items() if f"{name}_kernel" in here}
