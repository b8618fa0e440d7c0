"""Template of the compiled control callback (see :func:`fjr_mujoco.compiled.codegen._make_callback`).

codegen writes a copy of this file with the marked line replaced (the mjData offsets) and imports it; numba caches
the compiled copy on disk. It is one callback for every law: the law runs through the address the sim buffer holds
(``H_LAW``: the law's entry, compiled on its own from ``law_entry_template.py``), so a new law compiles only its own
code, not this loop (about 20 s of numba typing and LLVM saved per law). As it stands (offsets 0) the file is
importable for linting and reading, and must never be installed: its offsets are not a verified layout.
"""
# ruff: noqa: E501
import math

import numpy as np
from numba import carray, cfunc, njit, types

from fjr_mujoco.compiled.buffer import (
    H_BADQACC0,
    H_CLAMP,
    H_CTRL_EVERY,
    H_DELAYED,
    H_DIST,
    H_DT,
    H_IDX,
    H_J,
    H_JERK,
    H_K,
    H_LAST_T,
    H_LAW,
    H_LIM,
    H_N,
    H_NSIG,
    H_PEAK,
    H_PEAK_APPLIED,
    H_PERIODS,
    H_PREV_PERIOD,
    H_PREV_ROW,
    H_RATED,
    H_REC_ADDR,
    H_REC_EVERY,
    H_REF,
    H_ROWS,
    H_SAT,
    H_SAT_ANY,
    H_SCRATCH,
    H_SIG,
    H_SIZE,
    H_STAGE,
    H_STAGES,
    H_STATUS,
    H_U,
    H_WARN,
    H_WIDTH,
    HEADER,
    STATUS_DIVERGED,
    STATUS_RUNNING,
    STATUS_STAGE_LOST,
    UNSIZED,
)
from fjr_mujoco.compiled.jit import call_law
from fjr_mujoco.compiled.jit import ptr as _ptr
from fjr_mujoco.compiled.layout import MAGIC
from fjr_mujoco.compiled.reference import ref_eval, ref_eval_order4
from fjr_mujoco.robot import USERDATA_WORDS

TIME, NUM, CTRL, QFRC, UD, SENS, ACTF, WORDS, WARN, NW = 0, 0, 0, 0, 0, 0, 0, 1, 0, 0  # @LAYOUT


MAXVAL = 1e10  # mujoco.mjMAXVAL: a control beyond it (or NaN) is "bad", and MuJoCo zeroes every control


@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def bad_ctrl(u, n):
    """MuJoCo's check of the controls before actuation (mj_fwdActuation: mju_isBad on each ctrl, then every ctrl set
    to 0 with mjWARN_BADCTRL): whether any |u_i| > mjMAXVAL or is NaN."""
    for i in range(n):
        if not abs(u[i]) <= MAXVAL:
            return True
    return False


@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def applied(b, c0, n, i, x):
    """MuJoCo's actuator_force of a plain gain-1 motor commanded x: ctrl clipped to ctrlrange, then the force to
    forcerange, each clip as mju_clip (x < lo: lo; x > hi: hi; else x, NaN passing); +-inf where a limit is off."""
    if x < b[c0 + i]:
        x = b[c0 + i]
    elif x > b[c0 + n + i]:
        x = b[c0 + n + i]
    if x < b[c0 + 2 * n + i]:
        x = b[c0 + 2 * n + i]
    elif x > b[c0 + 3 * n + i]:
        x = b[c0 + 3 * n + i]
    return x


# inline="always" here and on the reference evaluation (numba IR inlining): the callback is one function, with no
# calls that pass arrays (each cost about 40 ns, measured when the law was inlined here: the step went from 140 to
# 74 ns for the single link's PD law); the law is one call through a raw address, with the buffer's address and t
# only (its entry makes its own views, and inlines the law and its helpers); the generated dynamics (dyn0, dyn1,
# pieces) stay calls. The numpy error
# model (a division by zero gives inf/nan, as numpy does in the Python reference) applies to all the inlined code.
@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def step(b, t, sens, ctrl, qfrc, nbad, rec, di, actf):
    if b[H_STATUS] != STATUS_RUNNING:
        return
    k = int(b[H_K])
    if nbad != int(b[H_BADQACC0]):  # MuJoCo flagged the previous step (and would have reset the data)
        return
    stages = int(b[H_STAGES])
    if stages > 1:  # RK4: this step's call number s (0 inside its mj_forward, 1-3 its further stages)
        s = int(b[H_STAGE])
        b[H_STAGE] = (s + 1) % stages
        # each call's time as MuJoCo computes it (t0 + dt C, C = 1/2, 1/2, 1; the next step starts at t0 + dt,
        # checked on MuJoCo 4.1.0): any other time means a call out of the stage order, which this count would
        # misplace
        want = b[H_LAST_T] + b[H_DT] * (1.0 if s == 0 or s == 3 else 0.5)
        if (s > 0 or k > 0) and t != want:
            b[H_STATUS] = STATUS_STAGE_LOST
            return
        if s > 0:  # zero-order hold over the stages: ctrl and qfrc_applied keep what call 0 wrote, and the law,
            return  # its states, the record and the counters move once per step (the Python loop's mj_step)
    n = int(b[H_N])
    i0, r0, pk0, u0, g0, l0, sc0 = (int(b[H_IDX]), int(b[H_REF]), int(b[H_PEAK]), int(b[H_U]), int(b[H_SIG]),
                                    int(b[H_LIM]), int(b[H_SCRATCH]))
    nsig = int(b[H_NSIG])
    delayed = b[H_DELAYED] != 0.0
    if delayed and k > 0:  # the previous step's applied torque (buffer.py, H_DELAYED): actuator_force still holds it
        prow, c0, pa0, st0, ra0 = (int(b[H_PREV_ROW]), int(b[H_IDX]) + 4 * n, int(b[H_PEAK_APPLIED]), int(b[H_SAT]),
                                   int(b[H_RATED]))
        clamped = False
        for i in range(n):
            x = actf[int(b[c0 + i])]
            if prow >= 0:
                rec[prow, 1 + 8 * n + i] = x
            if abs(x) > b[pa0 + i]:
                b[pa0 + i] = abs(x)
            if b[H_PREV_PERIOD] != 0.0 and abs(x) >= b[ra0 + i]:  # a delayed motor: clamped = at its rating
                b[st0 + i] += 1
                clamped = True
        if clamped:
            b[H_SAT_ANY] += 1
    meas = carray(_ptr(b.ctypes.data + 8 * sc0), (4, n), np.float64)  # views into the scratch words (no reshape)
    ref = carray(_ptr(b.ctypes.data + 8 * (sc0 + 4 * n)), (5, n), np.float64)
    idx = b[i0:i0 + 7 * n]
    for r in range(4):
        for i in range(n):
            meas[r, i] = sens[int(idx[r * n + i])]
    if b[H_JERK] == 2:  # the snap, with Reference.sample(t, 4)'s arithmetic
        ref_eval_order4(b[r0:], t, ref)
    else:
        ref_eval(b[r0:], t, ref, b[H_JERK] != 0)
    u = b[u0:u0 + n]
    sig = b[g0:g0 + nsig]
    if k % int(b[H_CTRL_EVERY]) == 0:
        call_law(np.int64(b[H_LAW]), b.ctypes.data, t)  # the law on meas, ref and the buffer's sections
    lim_a, lim_r, lim_u = b[l0], b[l0 + 1], b[l0 + 2]
    ok = True
    for i in range(n):  # as the Python loop: |x| <= limit fails for NaN
        if not (abs(meas[0, i]) <= lim_a and abs(meas[2, i]) <= lim_a and abs(meas[1, i]) <= lim_r
                and abs(meas[3, i]) <= lim_r and abs(u[i]) <= lim_u):
            ok = False
    th = b[l0 + 3]  # position of theta_hat in sig, or -1
    if th >= 0 and not math.isfinite(sig[int(th)]):
        ok = False
    if ok:
        for i in range(n):
            a = abs(u[i])
            if a > b[pk0 + i]:
                b[pk0 + i] = a
    j = int(b[H_J])
    row = -1
    if (not ok or k % int(b[H_REC_EVERY]) == 0) and j < int(b[H_ROWS]):
        rec[j, 0] = t
        for r in range(4):
            for i in range(n):
                rec[j, 1 + r * n + i] = meas[r, i]
        for r in range(3):
            for i in range(n):
                rec[j, 1 + (4 + r) * n + i] = ref[r, i]
        for i in range(n):
            rec[j, 1 + 7 * n + i] = u[i]
        c0 = int(b[H_CLAMP])
        zeroed = bad_ctrl(u, n)  # MuJoCo applies nothing then
        for i in range(n):  # the applied torque (none at the row a run stops at: the Python loop takes no step; on
            # a delayed motor it is filled in the next step)
            rec[j, 1 + 8 * n + i] = (0.0 if zeroed else applied(b, c0, n, i, u[i])) if ok and not delayed else math.nan
        for i in range(nsig):
            rec[j, 1 + 9 * n + i] = sig[i]
        b[H_J] = j + 1
        row = j
    b[H_LAST_T] = t
    b[H_K] = k + 1
    if not ok:
        b[H_STATUS] = STATUS_DIVERGED
        w0 = int(b[H_WARN])
        for i in range(NW):  # MuJoCo's warning counters where the Python loop stops (no replay needed)
            b[w0 + i] = di[WARN + 2 * i + 1]
        for i in range(n):
            ctrl[int(idx[4 * n + i])] = 0.0
        return
    for i in range(n):
        ctrl[int(idx[4 * n + i])] = u[i]
    c0, pa0, st0 = int(b[H_CLAMP]), int(b[H_PEAK_APPLIED]), int(b[H_SAT])
    period = k % int(b[H_CTRL_EVERY]) == 0
    if period:
        b[H_PERIODS] += 1
    if delayed:  # its applied torque is known in the next step
        b[H_PREV_ROW] = row
        b[H_PREV_PERIOD] = 1.0 if period else 0.0
    clamped = False
    zeroed = bad_ctrl(u, n)
    for i in range(0 if delayed else n):  # peak applied torque over every step, periods in which MuJoCo clamps
        x = 0.0 if zeroed else applied(b, c0, n, i, u[i])
        if abs(x) > b[pa0 + i]:
            b[pa0 + i] = abs(x)
        if period and x != u[i]:
            b[st0 + i] += 1
            clamped = True
    if clamped:
        b[H_SAT_ANY] += 1
    d0 = int(b[H_DIST])
    for f in range(2):  # f1 on the links (q1, q1'), f2 on the rotors (q2, q2'): qfrc_applied = -f, as the Python loop
        o = d0 + f * (4 + 5 * n)
        if b[o] != 0.0:
            for i in range(n):
                q = meas[2 * f, i]
                val = 0.0
                first = True
                if b[o + 1] != 0.0:
                    val = b[o + 4 + i] * math.cos(q)
                    first = False
                if b[o + 2] != 0.0:
                    val = b[o + 4 + n + i] if first else val + b[o + 4 + n + i]
                    first = False
                if b[o + 3] != 0.0:
                    sv = b[o + 4 + 2 * n + i] * math.sin(b[o + 4 + 3 * n + i] * t + b[o + 4 + 4 * n + i])
                    val = sv if first else val + sv
                qfrc[int(idx[(5 + f) * n + i])] = -val

@cfunc(types.void(types.voidptr, types.voidptr), cache=True)
def callback(m, d):
    dw = carray(d, (WORDS,), np.int64)
    if dw[UD] == 0:
        return
    ud = carray(_ptr(dw[UD]), (USERDATA_WORDS,), np.int64)
    if ud[0] != MAGIC or ud[1] == 0:
        return
    hdr = carray(_ptr(ud[1]), (HEADER,), np.float64)
    b = carray(_ptr(ud[1]), (int(hdr[H_SIZE]),), np.float64)
    rows, width = int(b[H_ROWS]), int(b[H_WIDTH])
    rec = carray(_ptr(np.int64(b[H_REC_ADDR])), (rows, width), np.float64)
    df = carray(d, (WORDS,), np.float64)
    di = carray(d, (2 * WORDS,), np.int32)
    sens = carray(_ptr(dw[SENS]), (UNSIZED,), np.float64)  # read only at the robot's sensor addresses
    ctrl = carray(_ptr(dw[CTRL]), (UNSIZED,), np.float64)  # written only at the robot's actuator ids
    qfrc = carray(_ptr(dw[QFRC]), (UNSIZED,), np.float64)  # written only at the robot's link and rotor dofs
    actf = carray(_ptr(dw[ACTF]), (UNSIZED,), np.float64)  # read only at the robot's actuator ids
    step(b, df[TIME], sens, ctrl, qfrc, di[NUM], rec, di, actf)
