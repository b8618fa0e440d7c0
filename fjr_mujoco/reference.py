"""Reference trajectories q_d(t) with their derivatives (Assumption 1 asks for two; some laws need up to four).

A controller declares how many derivatives it needs (``Controller.reference_order``); the simulation loop then
hands it :meth:`Reference.sample` (``RefSample`` with ``d3qd``/``d4qd`` filled) instead of ``reference(t)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fjr_mujoco.errors import ConfigError


class RefSample(NamedTuple):
    """Reference at one instant; each field (n,) [rad, rad/s, rad/s^2, rad/s^3, rad/s^4].

    ``d3qd`` (jerk) and ``d4qd`` (snap) are None unless the consumer asked for them (:meth:`Reference.sample`).
    """

    qd: np.ndarray
    dqd: np.ndarray
    ddqd: np.ndarray
    d3qd: np.ndarray | None = None
    d4qd: np.ndarray | None = None


class Reference(ABC):
    """A smooth joint-space reference for n joints."""

    n: int

    @abstractmethod
    def __call__(self, t: float) -> RefSample:
        """q_d, q_d', q_d'' at time t [s]."""

    def describe(self) -> dict:
        return {"type": type(self).__name__}

    def sample(self, t: float, order: int = 2) -> RefSample:
        """The reference at t with derivatives up to ``order`` (2, 3 or 4) in one :class:`RefSample`."""
        order = int(order)
        if order <= 2:
            return self(t)
        if order > 4:
            raise ConfigError(f"RefSample carries derivatives up to order 4, asked for {order}")
        d = self.derivatives(t, order)
        return RefSample(d[0], d[1], d[2], d[3], d[4] if order >= 4 else None)

    def derivatives(self, t: float, order: int) -> tuple[np.ndarray, ...]:
        """(q_d and its derivatives up to 'order') at t, each (n,). Controllers that need more than q_d'' (the
        backstepping law needs the jerk) call this; a reference that cannot provide it raises ConfigError."""
        raise ConfigError(f"reference {type(self).__name__} does not provide derivatives of order {order} "
                          "(it implements only q_d and two derivatives); use Sinusoid or PointToPoint or implement "
                          "Reference.derivatives")


def _vec(name: str, v, n: int) -> np.ndarray:
    a = np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"reference parameter '{name}' must be finite, got {a.tolist()}")
    return a


@dataclass(frozen=True, init=False)
class Sinusoid(Reference):
    """q_d,i = offset_i + amplitude_i sin(omega_i t + phase_i); the paper's q_d = 0.5 sin(0.5 t) by default."""

    n: int
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    offset: np.ndarray

    def __init__(self, n: int = 1, *, amplitude=0.5, omega=0.5, phase=0.0, offset=0.0):
        if int(n) < 1:
            raise ConfigError(f"reference: number of joints must be >= 1, got {n}")
        object.__setattr__(self, "n", int(n))
        for k, v in (("amplitude", amplitude), ("omega", omega), ("phase", phase), ("offset", offset)):
            object.__setattr__(self, k, _vec(k, v, self.n))

    def __call__(self, t: float) -> RefSample:
        arg = self.omega * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return RefSample(self.offset + self.amplitude * s, self.amplitude * self.omega * c,
                         -self.amplitude * self.omega**2 * s)

    def derivatives(self, t: float, order: int) -> tuple[np.ndarray, ...]:
        """k-th derivative: amplitude omega^k sin(omega t + phase + k pi/2) (plus the offset for k = 0), with
        sin(x + k pi/2) taken as sin x, cos x, -sin x, -cos x: exact, where adding k pi/2 to x first rounds (by up
        to 1e-14 at x ~ 100), and one sine and one cosine for every order."""
        arg = self.omega * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        phase = (s, c, -s, -c)
        return tuple((self.offset if k == 0 else 0.0) + self.amplitude * self.omega**k * phase[k % 4]
                     for k in range(int(order) + 1))

    def describe(self) -> dict:
        return {"type": "Sinusoid", "amplitude": self.amplitude.tolist(), "omega": self.omega.tolist(),
                "phase": self.phase.tolist(), "offset": self.offset.tolist()}


POINT_TO_POINT_DEGREES = (5, 7, 9)


def _rest_to_rest(degree: int) -> np.polynomial.Polynomial:
    """p(s) on [0, 1] with p(0) = 0, p(1) = 1 and derivatives 1..m zero at both ends, m = (degree - 1)/2:
    p(s) = s^(m+1) sum_k C(m+k, k) (1-s)^k (degree 5: 10 s^3 - 15 s^4 + 6 s^5)."""
    from math import comb

    m = (degree - 1) // 2
    s = np.polynomial.Polynomial([0.0, 1.0])
    return s ** (m + 1) * sum(comb(m + k, k) * (1 - s) ** k for k in range(m + 1))


@dataclass(frozen=True, init=False)
class PointToPoint(Reference):
    """Rest-to-rest motion from q0 to q1 over [t0, t0 + T] with a polynomial profile of odd ``degree``.

    degree 5 (default, the quintic / minimum-jerk profile): position, velocity and acceleration continuous
    everywhere (zero velocity and acceleration at both ends); the jerk jumps at t0 and t0 + T.
    degree 7: the jerk is continuous too (zero at both ends), the snap (4th derivative) jumps.
    degree 9: derivatives up to the snap continuous (all zero at both ends), the 5th jumps. A law that feeds
    the snap forward (feedback linearisation, ``reference_order = 4``) needs degree 9 for a reference whose
    every fed-forward derivative is continuous; with degree 5 or 7 it receives the one-sided values (a bounded
    jump in torque at the ends, no impulse). The reference holds q0 before t0 and q1 after t0 + T.
    """

    n: int
    q_start: np.ndarray
    q_end: np.ndarray
    t0: float
    duration: float
    degree: int

    def __init__(self, q_start, q_end, *, t0: float = 0.0, duration: float = 5.0, degree: int = 5):
        qs = np.atleast_1d(np.asarray(q_start, dtype=float))
        object.__setattr__(self, "n", qs.size)
        object.__setattr__(self, "q_start", _vec("q_start", qs, qs.size))
        object.__setattr__(self, "q_end", _vec("q_end", q_end, qs.size))
        if not (np.isfinite(duration) and duration > 0):
            raise ConfigError(f"reference: duration must be > 0, got {duration}")
        if degree not in POINT_TO_POINT_DEGREES:
            raise ConfigError(f"reference: PointToPoint degree must be one of {POINT_TO_POINT_DEGREES}, got {degree!r}")
        object.__setattr__(self, "t0", float(t0))
        object.__setattr__(self, "duration", float(duration))
        object.__setattr__(self, "degree", int(degree))
        p = _rest_to_rest(self.degree)
        object.__setattr__(self, "_polys", tuple(p.deriv(k) if k else p for k in range(self.degree + 1)))

    def __call__(self, t: float) -> RefSample:
        if self.degree != 5:
            return RefSample(*self.derivatives(t, 2))
        s = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        dq = self.q_end - self.q_start
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.duration
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / self.duration**2
        return RefSample(self.q_start + dq * p, dq * dp, dq * ddp)

    def derivatives(self, t: float, order: int) -> tuple[np.ndarray, ...]:
        """Up to order ``degree``. Outside [t0, t0 + T] every derivative is zero; at the ends the derivatives
        of order > (degree - 1)/2 are discontinuous (degree 5: the jerk jumps by 60 dq / T^3)."""
        if order > self.degree:
            raise ConfigError(f"PointToPoint (degree {self.degree}): derivatives up to order {self.degree} exist, "
                              f"asked for {order}")
        inside = self.t0 <= t <= self.t0 + self.duration
        s = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        dq, T = self.q_end - self.q_start, self.duration
        m = (self.degree - 1) // 2
        out = [self.q_start + dq * float(self._polys[0](s))]
        for k in range(1, int(order) + 1):
            out.append(dq * float(self._polys[k](s)) / T**k if (inside or k <= m) else np.zeros(self.n))
        return tuple(out)

    def describe(self) -> dict:
        return {"type": "PointToPoint", "q_start": self.q_start.tolist(), "q_end": self.q_end.tolist(),
                "t0": self.t0, "duration": self.duration, "degree": self.degree}


def blend_weights(t: float, duration: float) -> tuple[float, float, float, float, float]:
    """The quintic blend p(s) = 10 s^3 - 15 s^4 + 6 s^5, s = t / duration, and its time derivatives up to the
    4th, as explicit products (the compiled reference computes them with the same operations)."""
    s = t / duration
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    s5 = s4 * s
    T2 = duration * duration
    T3 = T2 * duration
    p = 10.0 * s3 - 15.0 * s4 + 6.0 * s5
    dp = (30.0 * s2 - 60.0 * s3 + 30.0 * s4) / duration
    ddp = (60.0 * s - 180.0 * s2 + 120.0 * s3) / T2
    d3p = (60.0 - 360.0 * s + 360.0 * s2) / T3
    d4p = (-360.0 + 720.0 * s) / (T3 * duration)
    return p, dp, ddp, d3p, d4p


def blend_rows(rows: list, q_start: np.ndarray, w: tuple) -> list:
    """The blended rows q_start + p (qd - q_start) and their derivatives (Leibniz) from the task's rows, each
    sum written left to right as the compiled reference writes it."""
    p, dp, ddp, d3p, d4p = w
    e = rows[0] - q_start
    out = [q_start + p * e]
    if len(rows) > 1:
        out.append(p * rows[1] + dp * e)
    if len(rows) > 2:
        out.append(p * rows[2] + 2.0 * dp * rows[1] + ddp * e)
    if len(rows) > 3:
        out.append(p * rows[3] + 3.0 * dp * rows[2] + 3.0 * ddp * rows[1] + d3p * e)
    if len(rows) > 4:
        out.append(p * rows[4] + 4.0 * dp * rows[3] + 6.0 * ddp * rows[2] + 4.0 * d3p * rows[1] + d4p * e)
    return out


@dataclass(frozen=True, init=False)
class Blended(Reference):
    """A soft start: the task reference ``inner`` blended in from ``q_start`` (the measured link angles at t = 0)
    over [0, ``duration``]: q_b = q_start + p(t / T) (q_d - q_start) with the quintic p (p, p', p'' zero at t = 0;
    p = 1, p' = p'' = 0 at T), so q_b(0) = q_start with zero velocity and acceleration whatever the task's, and
    q_b = q_d exactly from T on. Derivatives by Leibniz' rule from the task's (up to the 4th; the jerk jumps by
    60 (q_d(0) - q_start) / T^3 at t = 0, as a degree-5 move's does)."""

    n: int
    inner: Reference
    q_start: np.ndarray
    duration: float

    def __init__(self, inner: Reference, q_start, duration: float):
        object.__setattr__(self, "n", inner.n)
        object.__setattr__(self, "inner", inner)
        object.__setattr__(self, "q_start", _vec("q_start", q_start, inner.n))
        if not (np.isfinite(duration) and duration > 0):
            raise ConfigError(f"reference: the blend duration must be > 0 s, got {duration}")
        object.__setattr__(self, "duration", float(duration))

    def __call__(self, t: float) -> RefSample:
        r = self.inner(t)
        if t >= self.duration:
            return r
        return RefSample(*blend_rows([r.qd, r.dqd, r.ddqd], self.q_start, blend_weights(max(t, 0.0),
                                                                                        self.duration)))

    def derivatives(self, t: float, order: int) -> tuple[np.ndarray, ...]:
        d = self.inner.derivatives(t, order)
        if t >= self.duration:
            return d
        return tuple(blend_rows(list(d), self.q_start, blend_weights(max(t, 0.0), self.duration)))

    def describe(self) -> dict:
        return {"type": "Blended", "duration": self.duration, "q_start": self.q_start.tolist(),
                "inner": self.inner.describe()}
