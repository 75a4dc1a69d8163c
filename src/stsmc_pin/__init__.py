"""stsmc_pin: BF-STA-TSMC trajectory tracking for any URDF arm, on Pinocchio.

The data flow reads like the modules: :mod:`~stsmc_pin.robot` (a URDF or
example robot, M / C / G from Pinocchio) -> :mod:`~stsmc_pin.reference`
(q_ref, v_ref, a_ref) -> :mod:`~stsmc_pin.control` (BF-STA-TSMC and baselines) ->
:mod:`~stsmc_pin.simulate` (sampled closed loop, integrated plant) ->
:mod:`~stsmc_pin.result` (``run.npz``) -> :mod:`~stsmc_pin.metrics`,
:mod:`~stsmc_pin.figures`, :mod:`~stsmc_pin.replay`.
:mod:`~stsmc_pin.config` and :mod:`~stsmc_pin.cli` wire them together.
"""

from stsmc_pin.config import Experiment, run_experiment
from stsmc_pin.control import Controller, make_controller
from stsmc_pin.disturbance import make_disturbance
from stsmc_pin.errors import (
    ConfigError,
    ParameterError,
    ReplayError,
    ResultFileError,
    RobotModelError,
    StsmcError,
)
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.reference import make_reference
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel, RobotSource, load_robot
from stsmc_pin.simulate import simulate

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "Controller",
    "Experiment",
    "ParameterError",
    "ReplayError",
    "Result",
    "ResultFileError",
    "RobotModel",
    "RobotModelError",
    "RobotSource",
    "StsmcError",
    "__version__",
    "compute_metrics",
    "load_robot",
    "make_controller",
    "make_disturbance",
    "make_reference",
    "run_experiment",
    "simulate",
]
