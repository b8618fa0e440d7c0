"""References in compiled form: Sinusoid and PointToPoint (degree 5), and either blended in from the initial state
(Blended, the soft start), as a parameter row and their evaluation with the arithmetic of
:mod:`fjr_mujoco.reference`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fjr_mujoco.errors import ConfigError
from fjr_mujoco.reference import Blended, PointToPoint, Reference, Sinusoid

REF_SINUSOID, REF_P2P, REF_BLEND = 1, 2, 3


def ref_params(reference: Reference) -> np.ndarray:
    """[kind, n, ...] of a compilable reference; ConfigError otherwise."""
    n = reference.n
    if type(reference) is Blended:  # [3, n, T, q_start, the task's row]
        if type(reference.inner) is Blended:
            raise ConfigError("reference: a blend of a blended reference has no compiled form")
        return np.concatenate([[REF_BLEND, n, reference.duration], reference.q_start, ref_params(reference.inner)])
    if type(reference) is Sinusoid:  # + amplitude omega^k (k = 0..4) as Sinusoid.derivatives computes them
        return np.concatenate([[REF_SINUSOID, n], reference.amplitude, reference.omega, reference.phase,
                               reference.offset, *(reference.amplitude * reference.omega**k for k in range(5))])
    if type(reference) is PointToPoint:  # + T^k (k = 1..4) as PointToPoint.derivatives computes them
        if reference.degree != 5:
            raise ConfigError(f"reference PointToPoint of degree {reference.degree} has no compiled form (degree 5 "
                              "has)")
        T = reference.duration
        return np.concatenate([[REF_P2P, n, reference.t0, T], reference.q_start, reference.q_end,
                               [T**k for k in range(1, 5)]])
    raise ConfigError(f"reference {type(reference).__name__} has no compiled form (Sinusoid, PointToPoint have)")



@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def _weights(t, T):
    """reference.blend_weights, the same operations."""
    s = t / T
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    s5 = s4 * s
    T2 = T * T
    T3 = T2 * T
    return (10.0 * s3 - 15.0 * s4 + 6.0 * s5, (30.0 * s2 - 60.0 * s3 + 30.0 * s4) / T,
            (60.0 * s - 180.0 * s2 + 120.0 * s3) / T2, (60.0 - 360.0 * s + 360.0 * s2) / T3,
            (-360.0 + 720.0 * s) / (T3 * T))


@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def _blend(rp, t, out, rows):
    """reference.blend_rows in place on the first ``rows`` rows of out (t < T), the same operations."""
    n = int(rp[1])
    p, dp, ddp, d3p, d4p = _weights(max(t, 0.0), rp[2])
    for i in range(n):
        e = out[0, i] - rp[3 + i]
        r1 = out[1, i]
        r2 = out[2, i]
        out[0, i] = rp[3 + i] + p * e
        out[1, i] = p * r1 + dp * e
        out[2, i] = p * r2 + 2.0 * dp * r1 + ddp * e
        if rows > 3:
            r3 = out[3, i]
            out[3, i] = p * r3 + 3.0 * dp * r2 + 3.0 * ddp * r1 + d3p * e
            if rows > 4:
                out[4, i] = p * out[4, i] + 4.0 * dp * r3 + 6.0 * ddp * r2 + 4.0 * d3p * r1 + d4p * e


@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def ref_eval(rp, t, out, jerk):
    """Reference at t into out (4, n): qd, qd', qd'' and (if jerk) qd'''; same arithmetic as reference.py."""
    if int(rp[0]) == REF_BLEND:
        n = int(rp[1])
        _task_eval(rp[3 + n:], t, out, jerk)
        if t < rp[2]:
            _blend(rp, t, out, 4 if jerk else 3)
    else:
        _task_eval(rp, t, out, jerk)


@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def _task_eval(rp, t, out, jerk):
    """ref_eval of a Sinusoid or PointToPoint row."""
    n = int(rp[1])
    if int(rp[0]) == REF_SINUSOID:
        a, w, ph, off = rp[2:2 + n], rp[2 + n:2 + 2 * n], rp[2 + 2 * n:2 + 3 * n], rp[2 + 3 * n:2 + 4 * n]
        for i in range(n):
            arg = w[i] * t + ph[i]
            s, c = math.sin(arg), math.cos(arg)
            out[0, i] = off[i] + a[i] * s
            out[1, i] = a[i] * w[i] * c
            out[2, i] = -a[i] * w[i] ** 2 * s
            if jerk:  # Sinusoid.derivatives: sin(x + 3 pi/2) = -cos x
                out[3, i] = a[i] * w[i] ** 3 * -c
    else:
        t0, T = rp[2], rp[3]
        q0, q1 = rp[4:4 + n], rp[4 + n:4 + 2 * n]
        s = min(max((t - t0) / T, 0.0), 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        inside = t0 <= t <= t0 + T
        p3 = 60 - 360 * s + 360 * s**2
        for i in range(n):
            dq = q1[i] - q0[i]
            out[0, i] = q0[i] + dq * p
            out[1, i] = dq * dp
            out[2, i] = dq * ddp
            if jerk:
                out[3, i] = dq * p3 / T**3 if inside else 0.0

# the quintic's coefficients and those of its derivatives, padded with zeros at the high end (which leaves
# numpy's Horner evaluation, polyval, unchanged)
_P5 = np.array([[0.0, 0.0, 0.0, 10.0, -15.0, 6.0], [0.0, 0.0, 30.0, -60.0, 30.0, 0.0],
                [0.0, 60.0, -180.0, 120.0, 0.0, 0.0], [60.0, -360.0, 360.0, 0.0, 0.0, 0.0],
                [-360.0, 720.0, 0.0, 0.0, 0.0, 0.0]])

@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def ref_eval_order4(rp, t, out):
    """Reference at t into out (5, n), qd .. qd'''', with the arithmetic of Reference.sample(t, 4) (that is
    Sinusoid.derivatives and PointToPoint.derivatives, degree 5, whose rows 0-2 round differently from
    __call__'s); the powers omega^k, T^k come precomputed (_ref_params)."""
    if int(rp[0]) == REF_BLEND:
        n = int(rp[1])
        _task_order4(rp[3 + n:], t, out)
        if t < rp[2]:
            _blend(rp, t, out, 5)
    else:
        _task_order4(rp, t, out)


@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def _task_order4(rp, t, out):
    """ref_eval_order4 of a Sinusoid or PointToPoint row."""
    n = int(rp[1])
    if int(rp[0]) == REF_SINUSOID:
        w, ph, off = rp[2 + n:2 + 2 * n], rp[2 + 2 * n:2 + 3 * n], rp[2 + 3 * n:2 + 4 * n]
        aw = rp[2 + 4 * n:2 + 9 * n]  # (5, n) row-major (no reshape: numba's is a call, ~20 ns)
        for i in range(n):
            arg = w[i] * t + ph[i]
            s, c = math.sin(arg), math.cos(arg)
            out[0, i] = off[i] + aw[i] * s
            out[1, i] = 0.0 + aw[n + i] * c
            out[2, i] = 0.0 + aw[2 * n + i] * -s
            out[3, i] = 0.0 + aw[3 * n + i] * -c
            out[4, i] = 0.0 + aw[4 * n + i] * s
    else:
        t0, T = rp[2], rp[3]
        q0, q1 = rp[4:4 + n], rp[4 + n:4 + 2 * n]
        inside = t0 <= t <= t0 + T
        s = min(max((t - t0) / T, 0.0), 1.0)
        for k in range(5):
            c0 = _P5[k, 5] + s * 0
            for i in range(4, -1, -1):
                c0 = _P5[k, i] + c0 * s
            for i in range(n):
                dq = q1[i] - q0[i]
                if k == 0:
                    out[0, i] = q0[i] + dq * c0
                else:  # derivatives of order > 2 are zero outside the move
                    out[k, i] = dq * c0 / rp[4 + 2 * n + k - 1] if (inside or k <= 2) else 0.0
