"""stsmc_pin: BF-STA-TSMC trajectory tracking for any URDF arm, on Pinocchio."""

from stsmc_pin.errors import (
    ConfigError,
    ParameterError,
    ResultFileError,
    RobotModelError,
    StsmcError,
)
from stsmc_pin.robot import RobotModel, RobotSource, load_robot

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "ParameterError",
    "ResultFileError",
    "RobotModel",
    "RobotModelError",
    "RobotSource",
    "StsmcError",
    "__version__",
    "load_robot",
]
