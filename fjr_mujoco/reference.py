"""Reference trajectories q_d(t) with their first and second derivatives (Assumption 1)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fjr_mujoco.errors import ConfigError


class RefSample(NamedTuple):
    """Reference at one instant; each field (n,) [rad, rad/s, rad/s^2]."""

    qd: np.ndarray
    dqd: np.ndarray
    ddqd: np.ndarray


class Reference(ABC):
    """A smooth joint-space reference for n joints."""

    n: int

    @abstractmethod
    def __call__(self, t: float) -> RefSample:
        """q_d, q_d', q_d'' at time t [s]."""

    def describe(self) -> dict:
        return {"type": type(self).__name__}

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
        """k-th derivative: amplitude omega^k sin(omega t + phase + k pi/2) (plus the offset for k = 0)."""
        arg = self.omega * t + self.phase
        return tuple((self.offset if k == 0 else 0.0) + self.amplitude * self.omega**k * np.sin(arg + k * np.pi / 2)
                     for k in range(int(order) + 1))

    def describe(self) -> dict:
        return {"type": "Sinusoid", "amplitude": self.amplitude.tolist(), "omega": self.omega.tolist(),
                "phase": self.phase.tolist(), "offset": self.offset.tolist()}


@dataclass(frozen=True, init=False)
class PointToPoint(Reference):
    """Rest-to-rest motion from q0 to q1 over [t0, t0 + T] with a quintic (minimum-jerk) profile.

    Position, velocity and acceleration are continuous everywhere (zero velocity and acceleration at both
    ends); the reference holds q0 before t0 and q1 after t0 + T.
    """

    n: int
    q_start: np.ndarray
    q_end: np.ndarray
    t0: float
    duration: float

    def __init__(self, q_start, q_end, *, t0: float = 0.0, duration: float = 5.0):
        qs = np.atleast_1d(np.asarray(q_start, dtype=float))
        object.__setattr__(self, "n", qs.size)
        object.__setattr__(self, "q_start", _vec("q_start", qs, qs.size))
        object.__setattr__(self, "q_end", _vec("q_end", q_end, qs.size))
        if not (np.isfinite(duration) and duration > 0):
            raise ConfigError(f"reference: duration must be > 0, got {duration}")
        object.__setattr__(self, "t0", float(t0))
        object.__setattr__(self, "duration", float(duration))

    def __call__(self, t: float) -> RefSample:
        s = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        dq = self.q_end - self.q_start
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.duration
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / self.duration**2
        return RefSample(self.q_start + dq * p, dq * dp, dq * ddp)

    def derivatives(self, t: float, order: int) -> tuple[np.ndarray, ...]:
        """Up to order 5 (the quintic); the jerk (order 3) jumps at t0 and t0 + T (60 dq / T^3 at both ends)."""
        if order > 5:
            raise ConfigError(f"PointToPoint: derivatives up to order 5 exist, asked for {order}")
        inside = self.t0 <= t <= self.t0 + self.duration
        s = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        dq, T = self.q_end - self.q_start, self.duration
        polys = [10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4,
                 60 * s - 180 * s**2 + 120 * s**3, 60 - 360 * s + 360 * s**2, -360 + 720 * s, 720.0]
        out = [self.q_start + dq * polys[0]]
        for k in range(1, int(order) + 1):
            out.append(dq * polys[k] / T**k if (inside or k < 3) else np.zeros(self.n))
        return tuple(out)

    def describe(self) -> dict:
        return {"type": "PointToPoint", "q_start": self.q_start.tolist(), "q_end": self.q_end.tolist(),
                "t0": self.t0, "duration": self.duration}
