"""Controllers: BF-STA-TSMC and its baselines, sharing :class:`Controller`.

Build one by name with :func:`make_controller`; or from a parameter record
with :func:`build_controller` (records have ``to_dict``/``from_dict``).
"""

from stsmc_pin.control.base import Controller, ControllerSignals
from stsmc_pin.control.baselines import ComputedTorquePD, CtPdParams, FixedGainSta, FixedStaParams
from stsmc_pin.control.bfsta import (
    DEFAULT_DISCRETIZATION,
    BfStaController,
    BfStaParams,
    SlidingStaController,
)
from stsmc_pin.control.factory import (
    CONTROLLERS,
    PRESETS,
    build_controller,
    controller_params,
    make_controller,
    preset_params,
)
from stsmc_pin.control.gains import (
    SWITCH_MODES,
    BarrierGainLaw,
    BarrierGainParams,
    FixedGainLaw,
    FixedGainParams,
    GainLaw,
    GainScheduleParams,
)
from stsmc_pin.control.gains import BarrierGains as BarrierGains  # former names
from stsmc_pin.control.gains import FixedGains as FixedGains
from stsmc_pin.control.gains import GainSchedule as GainSchedule
from stsmc_pin.control.sta import (
    explicit_sta,
    explicit_sta_step,
    implicit_sta,
    implicit_sta_step,
)
from stsmc_pin.control.surface import (
    SURFACES,
    NonsingularSurface,
    NonsingularSurfaceParams,
    Surface,
    TerminalSurface,
    TerminalSurfaceParams,
    make_surface,
    surface_params_from_dict,
)

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_KINDS",
    "DEFAULT_DISCRETIZATION",
    "DISCRETIZATIONS",
    "OVERRIDES",
    "PRESETS",
    "SURFACES",
    "SWITCH_MODES",
    "BarrierGainParams",
    "BarrierGainLaw",
    "BfStaController",
    "BfStaParams",
    "ComputedTorquePD",
    "Controller",
    "ControllerSignals",
    "CtPdParams",
    "FixedGainParams",
    "FixedGainSta",
    "FixedGainLaw",
    "FixedStaParams",
    "GainLaw",
    "GainScheduleParams",
    "NonsingularSurface",
    "NonsingularSurfaceParams",
    "SlidingStaController",
    "Surface",
    "TerminalSurface",
    "TerminalSurfaceParams",
    "build_controller",
    "controller_params",
    "explicit_sta",
    "explicit_sta_step",
    "implicit_sta",
    "implicit_sta_step",
    "make_controller",
    "make_surface",
    "preset_params",
    "surface_params_from_dict",
]


def __getattr__(name: str) -> object:
    """``CONTROLLER_KINDS``, ``OVERRIDES`` and ``DISCRETIZATIONS``: read from the registries when asked."""
    if name in ("CONTROLLER_KINDS", "OVERRIDES"):
        from stsmc_pin.control import factory

        return getattr(factory, name)
    if name == "DISCRETIZATIONS":
        from stsmc_pin.control.sta import SCHEMES

        return SCHEMES.names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
