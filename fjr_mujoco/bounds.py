"""Bounding functions of Assumption 3 as controller inputs.

Assumption 3: |C(q1, q1') q1' + h(q1) + K q1|^2 <= theta0 phi0(q1, q1'), |f1|^2 <= theta1 phi1(q1, q1'),
|f2|^2 <= theta2 phi2(q2, q2'), with unknown theta_i and known smooth phi_i. The controllers only evaluate
phi_i; the theta_i are folded into the single unknown theta that theta-hat estimates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

PhiFn = Callable[[np.ndarray, np.ndarray], float]


@dataclass(frozen=True)
class BoundingFunctions:
    """phi0(q1, q1'), phi1(q1, q1'), phi2(q2, q2'): scalar, nonnegative, smooth; arguments (n,) arrays."""

    phi0: PhiFn
    phi1: PhiFn
    phi2: PhiFn
    description: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PolynomialBounds:
    """phi(q, q') = a + b |q|^2 + s |sin q|^2 + c |q'|^2 + e |q'|^4, the family used throughout.

    Each coefficient is >= 0. C q1' is quadratic in q1' (hence |q1'|^4), h is bounded for revolute joints
    (hence a constant or |sin q|^2), K q1 is linear (|q|^2), viscous friction is linear in the velocity (|q'|^2).
    """

    const: float = 0.0
    q2: float = 0.0
    sin2: float = 0.0
    v2: float = 0.0
    v4: float = 0.0

    def __call__(self, q: np.ndarray, v: np.ndarray) -> float:
        out = self.const
        if self.q2:
            out += self.q2 * float(q @ q)
        if self.sin2:
            s = np.sin(q)
            out += self.sin2 * float(s @ s)
        if self.v2 or self.v4:
            vv = float(v @ v)
            out += self.v2 * vv + self.v4 * vv * vv
        return out

    def as_dict(self) -> dict:
        return {"const": self.const, "q2": self.q2, "sin2": self.sin2, "v2": self.v2, "v4": self.v4}


def polynomial_bounds(phi0: PolynomialBounds, phi1: PolynomialBounds, phi2: PolynomialBounds,
                      **description) -> BoundingFunctions:
    return BoundingFunctions(phi0, phi1, phi2, {"phi0": phi0.as_dict(), "phi1": phi1.as_dict(),
                                                "phi2": phi2.as_dict(), **description})


def paper_single_link_bounds(*, phi1_const: float = 0.0, phi2_const: float = 0.0) -> BoundingFunctions:
    """The paper's Sec. 5 choice: phi0 = sin^2 q1 + q1^2, phi1 = 0, phi2 = q2'^2.

    ``phi1_const``/``phi2_const`` add constants so that bounded disturbances such as case b's
    f1 = -0.5 cos q1, f2 = -0.5 cos q2 are covered (phi1 = 0 cannot bound a nonzero f1).
    """
    return polynomial_bounds(PolynomialBounds(q2=1.0, sin2=1.0), PolynomialBounds(const=phi1_const),
                             PolynomialBounds(const=phi2_const, v2=1.0), source="paper Sec. 5")
