"""Controllers: pure control laws mapping (t, measurement, reference) to motor torque. No MuJoCo inside."""

from fjr_mujoco.controllers.base import Controller, ControlOutput, Measurement
from fjr_mujoco.controllers.dsc import DSCController, DSCGains, DSCOptions

__all__ = ["ControlOutput", "Controller", "DSCController", "DSCGains", "DSCOptions", "Measurement"]
