"""fjr_mujoco: a MuJoCo testbed for adaptive tracking control of flexible-joint robots."""

from fjr_mujoco.errors import (
    ConfigError,
    ConventionError,
    FjrError,
    GainError,
    ModelError,
    ModelNotFoundError,
    RenderError,
    SimulationError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "ConventionError",
    "FjrError",
    "GainError",
    "ModelError",
    "ModelNotFoundError",
    "RenderError",
    "SimulationError",
    "__version__",
]
