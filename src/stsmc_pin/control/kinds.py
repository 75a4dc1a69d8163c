"""The controller registry, :data:`CONTROLLERS`, and what the kinds share.

A controller kind is a :class:`ControllerParams` model registered in
:data:`CONTROLLERS`: its fields are the kind's ``[controller]`` keys (and the
keyword overrides of :func:`~stsmc_pin.control.make_controller`). The
built-in kinds are declared next to their controllers (``"bf-sta"`` in
bfsta.py, ``"fixed-sta"`` and ``"ct-pd"`` in baselines.py); their parameter
records are the nested dataclasses of those modules. A new kind can be its
own record::

    @CONTROLLERS.register("p")
    class PParams(ControllerParams):
        kp: PerJointPositive = 100.0  # [1/s^2]

        @classmethod
        def build(cls, robot, dt, record, tau_max):
            return MyController(robot, dt, record, tau_max)

The presets (``"paper"``, ``"paper-set2-joint2"``) are documented in
:mod:`stsmc_pin.control.factory`; a kind without presets of its own uses its
fields' defaults for every preset.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

from pydantic import Field

from stsmc_pin.control.gains import GainScheduleParams
from stsmc_pin.control.sta import SCHEMES
from stsmc_pin.control.surface import (
    SURFACES,
    NonsingularSurfaceParams,
    SurfaceParams,
    TerminalSurfaceParams,
)
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import (
    Flag,
    Params,
    PerJoint,
    PerJointNonNegative,
    PerJointPositive,
    choice_field,
)
from stsmc_pin.registry import Registry

if TYPE_CHECKING:
    from stsmc_pin.control.base import Controller
    from stsmc_pin.control.limits import TorqueLimit
    from stsmc_pin.robot import RobotModel

PRESETS = ("paper", "paper-set2-joint2")
"""Accepted ``preset`` values of :func:`~stsmc_pin.control.make_controller`."""


class ControllerParams(Params):
    """Base of the controller kinds: the ``[controller]`` keys of one kind.

    A key left unset (None) keeps the preset's value. The class methods turn
    keys into the kind's parameter record and the record into a controller;
    by default the record is the model itself (fields' defaults for every
    preset).
    """

    #: The parameter record a controller of this kind is built from.
    record_type: ClassVar[type] = object
    #: The controller class, called as ``controller_type(robot, dt, record, tau_max)``
    #: by the default :meth:`build`.
    controller_type: ClassVar[Any] = None

    @classmethod
    def has_sta(cls) -> bool:
        """Whether the kind has an STA (and so a ``discretization`` key)."""
        return "discretization" in cls.model_fields

    @classmethod
    def preset(cls, preset: str, nv: int) -> Any:
        """The parameter record of ``preset`` on an ``nv``-joint arm."""
        return cls()

    @classmethod
    def merged(cls, base: Any, overrides: Mapping[str, Any], nv: int) -> Any:
        """``base`` (a record) with ``overrides`` (some keys) applied."""
        return cls.from_dict({**base.to_dict(), **overrides}, nv)

    @classmethod
    def flat(cls, record: Any) -> dict[str, Any]:
        """The ``[controller]`` keys of a record (``kind`` and ``preset`` aside)."""
        return dict(record.to_dict())

    @classmethod
    def build(
        cls, robot: RobotModel, dt: float, record: Any, tau_max: TorqueLimit = None
    ) -> Controller:
        """The controller of ``record`` for ``robot`` at the sample period ``dt`` [s]."""
        if cls.controller_type is None:
            raise NotImplementedError(f"controller kind '{cls.kind}': no build()")
        return cls.controller_type(robot, dt, record, tau_max)


CONTROLLERS: Registry[type[ControllerParams]] = Registry("controller")
"""Controller kinds (``[controller] kind``): name to keys and builder."""


def record_kind(record: object) -> type[ControllerParams]:
    """The kind whose parameter record ``record`` is.

    Raises:
        ParameterError: No declared kind builds from this record's type.
    """
    for _, kind in CONTROLLERS.items():
        record_type = kind if kind.record_type is object else kind.record_type
        if isinstance(record, record_type):
            return kind
    types = ", ".join(
        (k if k.record_type is object else k.record_type).__name__ for _, k in CONTROLLERS.items()
    )
    raise ParameterError(f"params: expected one of {types}; got {record!r}")


# ------------------------------------------------ what the STA kinds share

_SET1 = {"k1": (7000.0, 1.0, 600.0), "k2": (500.0, 5.0, 100.0)}  # rho, zeta, b
_SET2 = {"k1": (1.0, 1.0, 50.0), "k2": (1.0, 1.0, 50.0)}
_EPS = 0.1


def check_preset(preset: str) -> None:
    """Raises ParameterError unless ``preset`` is one of :data:`PRESETS`."""
    if preset not in PRESETS:
        raise ParameterError(f"preset: expected one of {', '.join(PRESETS)}; got {preset!r}")


def paper_surface(nv: int) -> TerminalSurfaceParams:
    """The presets' surface: ``beta = 17`` on the first joint, 20 on the others, ``alpha = 0.9``."""
    beta = 17.0 if nv == 1 else (17.0, *([20.0] * (nv - 1)))
    return TerminalSurfaceParams(beta=beta, alpha=0.9)


def preset_gain(name: str, index: int, preset: str, nv: int) -> float | tuple[float, ...]:
    """Value ``index`` (0 rho, 1 zeta, 2 b) of gain ``name`` (k1, k2) of ``preset``, per joint."""
    first = _SET1[name][index]
    if preset == "paper" or nv == 1:
        return first
    return (first, *([_SET2[name][index]] * (nv - 1)))


def preset_schedule(name: str, preset: str, nv: int) -> GainScheduleParams:
    """The gain schedule ``name`` (k1, k2) of ``preset``."""
    rho, zeta, b = (preset_gain(name, i, preset, nv) for i in range(3))
    return GainScheduleParams(rho=rho, zeta=zeta, b=b, eps=_EPS)


def override_surface(base: SurfaceParams, over: dict[str, Any]) -> SurfaceParams:
    """``base`` with the surface keys of ``over`` applied (they are popped)."""
    kind = over.pop(
        "surface", "terminal" if isinstance(base, TerminalSurfaceParams) else "nonsingular"
    )
    beta = over.pop("beta", base.beta)
    if kind == "terminal":
        if "gamma" in over or "de_min" in over:
            raise ParameterError("gamma, de_min: only for surface='nonsingular'")
        alpha = over.pop("alpha", getattr(base, "alpha", 0.9))
        e_min = over.pop("e_min", getattr(base, "e_min", 1e-6))
        return TerminalSurfaceParams(beta=beta, alpha=alpha, e_min=e_min)
    if kind == "nonsingular":
        if "alpha" in over or "e_min" in over:
            raise ParameterError("alpha, e_min: only for surface='terminal'")
        gamma = over.pop("gamma", getattr(base, "gamma", 5.0 / 3.0))
        de_min = over.pop("de_min", getattr(base, "de_min", 1e-3))
        return NonsingularSurfaceParams(beta=beta, gamma=gamma, de_min=de_min)
    raise ParameterError(f"surface: expected one of {', '.join(SURFACES)}; got {kind!r}")


def sta_options(over: dict[str, Any]) -> dict[str, Any]:
    """The STA keys of ``over`` (popped): discretization, delay_compensation, w0."""
    return {k: over.pop(k) for k in ("discretization", "delay_compensation", "w0") if k in over}


def flat_sta(record: Any) -> dict[str, Any]:
    """The ``[controller]`` keys of an STA record (``to_dict`` flattened)."""
    data = record.to_dict()
    flat: dict[str, Any] = {}
    surface = dict(data.pop("surface"))
    flat["surface"] = surface.pop("surface")
    flat.update(surface)
    gains = data.pop("gains")
    flat.update(data)
    flat.update(gains)
    return flat


class StaKeys(ControllerParams):
    """The keys of every STA kind: its surface and its discretization."""

    surface: choice_field(SURFACES) | None = Field(  # type: ignore[valid-type]
        None, description="terminal or nonsingular (terminal)"
    )
    beta: PerJointPositive | None = Field(None, description="surface slope")
    alpha: PerJoint | None = Field(None, description="terminal exponent, in (0, 1] (0.9)")
    e_min: PerJointPositive | None = Field(None, description="terminal floor of |e| [rad] (1e-6)")
    gamma: PerJoint | None = Field(None, description="nonsingular exponent, in (1, 2) (5/3)")
    de_min: PerJointPositive | None = Field(
        None, description="nonsingular floor of |de| [rad/s] (1e-3)"
    )
    discretization: choice_field(SCHEMES) | None = Field(  # type: ignore[valid-type]
        None, description="STA scheme (the package's default)"
    )
    delay_compensation: Flag | None = Field(None, description="start each step from s + h u")
    w0: PerJoint | None = Field(None, description="initial STA integral state (0)")

    @classmethod
    def flat(cls, record: Any) -> dict[str, Any]:
        return flat_sta(record)


class ScheduleKeys(Params):
    """A gain schedule table (``[controller.k1]``), merged onto the preset's."""

    rho: PerJointNonNegative | None = Field(None, description="ramp slope [gain unit / s]")
    zeta: PerJointPositive | None = Field(None, description="ramp intercept [gain unit]")
    b: PerJointPositive | None = Field(None, description="barrier value at s = 0 [gain unit]")
    eps: PerJointPositive | None = Field(None, description="barrier half-width [unit of s]")


def override_schedule(base: GainScheduleParams, value: object, name: str) -> GainScheduleParams:
    """``base`` with ``value`` (a :class:`GainScheduleParams` or some of its keys) applied."""
    if isinstance(value, GainScheduleParams):
        return value
    if isinstance(value, ScheduleKeys):
        value = value.to_dict()
    if isinstance(value, Mapping):
        return GainScheduleParams.from_dict({**base.to_dict(), **value}, name)
    raise ParameterError(
        f"{name}: expected a GainScheduleParams or a table with some of rho, zeta, b, eps; got {value!r}"
    )
