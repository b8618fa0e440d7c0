"""Template of a law's compiled entry (see :func:`fjr_mujoco.compiled.codegen.law_entry`).

codegen writes a copy of this file with the marked line replaced (the kernel's law) and imports it; numba caches
the compiled copy on disk. The entry is the C function ``void entry(double *buffer, double t)`` that the control
callback calls through the address in the sim buffer (``H_LAW``): it makes the law's views of the buffer, the same
ones the callback reads and writes (the measurement and reference in the scratch words, the parameters, states,
held torque and signals), and runs the law there, inlined with its helpers. As it stands (the DSC law) the file is
importable for linting and reading.
"""
import numpy as np
from numba import carray, cfunc, njit, types

from fjr_mujoco.compiled.buffer import (
    H_DT_CTRL,
    H_IDX,
    H_N,
    H_NSIG,
    H_PARAMS,
    H_SCRATCH,
    H_SIG,
    H_SIZE,
    H_STATE,
    H_U,
    HEADER,
)
from fjr_mujoco.compiled.jit import ptr as _ptr
from fjr_mujoco.compiled.laws.dsc import dsc_law as law  # @LAW


@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def run(b, t):
    n = int(b[H_N])
    p0, s0, i0, u0, g0, sc0 = (int(b[H_PARAMS]), int(b[H_STATE]), int(b[H_IDX]), int(b[H_U]), int(b[H_SIG]),
                               int(b[H_SCRATCH]))
    nsig = int(b[H_NSIG])
    meas = carray(_ptr(b.ctypes.data + 8 * sc0), (4, n), np.float64)  # the callback's views (no reshape)
    ref = carray(_ptr(b.ctypes.data + 8 * (sc0 + 4 * n)), (5, n), np.float64)
    law(t, meas, ref, b[p0:s0], b[s0:i0], b[u0:u0 + n], b[g0:g0 + nsig], b[H_DT_CTRL])


@cfunc(types.void(types.voidptr, types.float64), cache=True)
def entry(bp, t):
    hdr = carray(bp, (HEADER,), np.float64)
    run(carray(bp, (int(hdr[H_SIZE]),), np.float64), t)
