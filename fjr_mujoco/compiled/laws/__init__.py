"""The built-in laws in compiled form, one module a family: ``dsc`` (Theorem 2 and its variants), ``backstepping``
(Theorem 1, any n), ``baselines`` (the five model-based baselines on their nominal model), ``nonideal`` (the
sensing and actuation wrapper around any of them)."""

from __future__ import annotations


def register_builtin() -> None:
    """Register the built-in controllers' kernel builders (:func:`fjr_mujoco.compiled.kernel.register_kernel`)."""
    from fjr_mujoco.compiled.kernel import register_kernel
    from fjr_mujoco.compiled.laws.backstepping import backstepping_kernel
    from fjr_mujoco.compiled.laws.baselines import builders
    from fjr_mujoco.compiled.laws.dsc import dsc_kernel
    from fjr_mujoco.compiled.laws.nonideal import nonideal_kernel
    from fjr_mujoco.controllers.backstepping import BacksteppingController
    from fjr_mujoco.controllers.dsc import DSCController
    from fjr_mujoco.controllers.dsc_nonadaptive import DSCNonadaptiveController
    from fjr_mujoco.controllers.nonideal import NonIdealController
    register_kernel(DSCNonadaptiveController, dsc_kernel)
    register_kernel(DSCController, dsc_kernel)
    register_kernel(BacksteppingController, backstepping_kernel)
    register_kernel(NonIdealController, nonideal_kernel)
    for cls, builder in builders().items():  # the model-based baselines
        register_kernel(cls, builder)
