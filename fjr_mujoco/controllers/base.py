"""Controller interface.

A controller is a plain object with explicit, inspectable state (``state``). The simulation calls
``reset`` once with the first measurement, then per control period ``compute`` (torque from the current
state and measurement; no side effects on the state) followed by ``advance(dt)``, which integrates the
controller's own states (filters, theta-hat) over the period under a zero-order hold of their inputs.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import fields
from typing import NamedTuple

import numpy as np

from fjr_mujoco.errors import GainError
from fjr_mujoco.reference import RefSample


class Measurement(NamedTuple):
    """Sensor readings, each (n,): link angle q1 [rad], link rate q1' [rad/s], rotor angle q2, rotor rate q2'."""

    q1: np.ndarray
    dq1: np.ndarray
    q2: np.ndarray
    dq2: np.ndarray


class ControlOutput(NamedTuple):
    u: np.ndarray
    """(n,) motor torques [N m]."""
    signals: dict[str, np.ndarray | float]
    """Internal signals to log (errors z1..z4, virtual controls, ...)."""


class Controller(ABC):
    """Abstract controller for n flexible joints."""

    name: str = "controller"
    model_reads: str | None = None
    """What the control law reads of the plant's model besides the measurements, the reference and its gains
    (e.g. ``"h(q), K"``; ``"none"``), stated by every controller; :meth:`knowledge` may refine it per instance.
    What its gain rule reads is stated where the rule lives (``rule_reads`` of a gains class or a suggestion)."""
    reference_order: int = 2
    """How many derivatives of q_d the law needs (2: q_d, q_d', q_d''; 3 adds ``RefSample.d3qd``; 4 adds
    ``d4qd``). The simulation loop hands ``reference.sample(t, reference_order)``."""

    def __init__(self, n: int):
        self.n = int(n)

    @abstractmethod
    def reset(self, t: float, meas: Measurement, ref: RefSample) -> None:
        """Initialise the controller states at time t."""

    @abstractmethod
    def compute(self, t: float, meas: Measurement, ref: RefSample) -> ControlOutput:
        """Torque for the current state; remembers what ``advance`` needs."""

    @abstractmethod
    def advance(self, dt: float) -> None:
        """Integrate the controller states over one control period dt [s]."""

    @property
    def state(self) -> dict[str, np.ndarray]:
        """The controller's own states (copies)."""
        return {}

    def describe(self) -> dict:
        return {"name": self.name}

    def knowledge(self) -> str:
        """What this law reads of the model (:attr:`model_reads`; "undeclared" if the class does not say)."""
        return self.model_reads if self.model_reads is not None else "undeclared"


def validate_positive(obj, names: tuple[str, ...] | None = None) -> None:
    """Check that the named (default: all) dataclass fields of ``obj`` are finite and > 0."""
    for f in fields(obj):
        if names is not None and f.name not in names:
            continue
        v = getattr(obj, f.name)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v) or not v > 0:
            raise GainError(f"{type(obj).__name__}: {f.name} must be a finite number > 0, got {v!r}")



def check_theta_bounds(options) -> None:
    """GainError unless ``options.theta_bounds`` (the projection interval of theta-hat) is None or (lo, hi) with
    0 < lo < hi, both finite."""
    tb = options.theta_bounds
    if tb is not None:
        lo, hi = tb
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise GainError(f"{type(options).__name__}: theta_bounds must satisfy 0 < lo < hi, got {tb}")
