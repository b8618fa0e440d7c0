"""The first virtual control x3* shared by both adaptive laws: the printed form and the derived variants.

DSC's x3* (eq. 41) and backstepping's (eq. 19) have the same structure, and the same variants are derived for both
in docs/theory/derivations.md: ``"printed"``; ``"feedforward"`` adds the measured link angle x1; ``"scaled"``
weights the feedback part by W (link_weight); ``"feedforward_scaled"`` does both. :class:`FirstVirtualControl` is
the one definition of those choices and their checks; :class:`~fjr_mujoco.controllers.dsc.DSCOptions` (field
``law``) and :class:`~fjr_mujoco.controllers.backstepping.BacksteppingOptions` (field ``x3_law``) inherit it.
"""

from __future__ import annotations

import numpy as np

from fjr_mujoco.errors import GainError

LAWS = ("printed", "feedforward", "scaled", "feedforward_scaled")


class FirstVirtualControl:
    """Mixin of an options dataclass with a law field (named by ``_LAW_FIELD``) and ``link_weight``."""

    _LAW_FIELD = "law"
    _LAWS_NAME = "laws"  # how messages name the set: "the scaled laws", "the scaled x3 laws"

    @property
    def first_law(self) -> str:
        return getattr(self, self._LAW_FIELD)

    @property
    def feedforward(self) -> bool:
        """x3* carries the measured link angle x1."""
        return self.first_law in ("feedforward", "feedforward_scaled")

    @property
    def scaled(self) -> bool:
        """x3*'s feedback part is weighted by link_weight."""
        return self.first_law in ("scaled", "feedforward_scaled")

    def check_first_virtual_control(self) -> None:
        """GainError unless the law is one of :data:`LAWS` and link_weight is given exactly for the scaled ones
        (a positive number or a tuple of positive numbers [s^2])."""
        who, field, law = type(self).__name__, self._LAW_FIELD, self.first_law
        if law not in LAWS:
            raise GainError(f"{who}: {field} must be one of {LAWS}, got {law!r}")
        w = self.link_weight
        if self.scaled:
            vals = w if isinstance(w, tuple) else (w,)
            if w is None or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                                    and v > 0 for v in vals):
                raise GainError(f"{who}: {field} {law!r} needs link_weight > 0 [s^2] (a number, about "
                                f"1 / max lambda(M^-1 K), or a tuple of n per-joint weights), got {w!r}")
        elif w is not None:
            raise GainError(f"{who}: link_weight is used only by the scaled {self._LAWS_NAME}, got {w!r} with "
                            f"{field} {law!r}")

    def weights(self, n: int) -> np.ndarray:
        """(n,) the diagonal of W (ones for the unscaled laws); a tuple must have n entries."""
        w = self.link_weight if self.scaled else 1.0
        if isinstance(w, tuple):
            if len(w) != n:
                raise GainError(f"{type(self).__name__}: link_weight has {len(w)} entries, the robot {n} joints")
            return np.asarray(w, float)
        return np.full(n, float(w))
