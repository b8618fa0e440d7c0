"""Controllers: pure control laws mapping (t, measurement, reference) to motor torque. No MuJoCo inside.

Baselines (each with ``X.from_robot(robot, gains=None)`` and ``XGains.for_robot(robot)``): ``pd_gravity``,
``composite``, ``feedback_linearization``, ``torque_pd``, ``command_filtered``, ``rigid_ct`` (model-based: they
keep the nominal model they were built from) and ``dsc_nonadaptive`` (the paper's law with theta-hat frozen).
"""

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.command_filtered import CommandFilteredController, CommandFilteredGains
from fjr_mujoco.controllers.composite import CompositeController, CompositeGains
from fjr_mujoco.controllers.dsc import DSCController, DSCGains, DSCOptions
from fjr_mujoco.controllers.dsc_nonadaptive import DSCNonadaptiveController, DSCNonadaptiveGains
from fjr_mujoco.controllers.feedback_linearization import (
    FeedbackLinearizationController,
    FeedbackLinearizationGains,
)
from fjr_mujoco.controllers.nominal import NominalModel
from fjr_mujoco.controllers.pd_gravity import PDGravityController, PDGravityGains
from fjr_mujoco.controllers.rigid_ct import RigidCTController, RigidCTGains
from fjr_mujoco.controllers.torque_pd import TorquePDController, TorquePDGains

#: Baseline name -> (controller class, gains class); ``cls.from_robot(robot, gains_cls.for_robot(robot))``. The
#: model-based ones (all but dsc_nonadaptive) are registered with the run builder in this order
#: (:data:`fjr_mujoco.run.CONTROLLERS`), from their class's ``description`` and ``source``.
BASELINES = {
    "dsc_nonadaptive": (DSCNonadaptiveController, DSCNonadaptiveGains),
    "pd_gravity": (PDGravityController, PDGravityGains),
    "torque_pd": (TorquePDController, TorquePDGains),
    "composite": (CompositeController, CompositeGains),
    "feedback_linearization": (FeedbackLinearizationController, FeedbackLinearizationGains),
    "command_filtered": (CommandFilteredController, CommandFilteredGains),
    "rigid_ct": (RigidCTController, RigidCTGains),
}

__all__ = ["BASELINES", "CommandFilteredController", "CommandFilteredGains", "CompositeController",
           "CompositeGains", "ControlOutput", "Controller", "DSCController", "DSCGains", "DSCNonadaptiveController",
           "DSCNonadaptiveGains", "DSCOptions", "FeedbackLinearizationController", "FeedbackLinearizationGains",
           "Measurement", "NominalModel", "PDGravityController", "PDGravityGains", "RigidCTController",
           "RigidCTGains", "TorquePDController",
           "TorquePDGains"]
