"""Presets and :func:`make_controller`, the one way to build a controller by name.

Kinds are those of :data:`~stsmc_pin.control.kinds.CONTROLLERS`; the package
declares

* ``"bf-sta"``: :class:`~stsmc_pin.control.bfsta.BfStaController` (keys
  :class:`~stsmc_pin.control.bfsta.BfStaKeys`);
* ``"fixed-sta"``: :class:`~stsmc_pin.control.baselines.FixedGainSta`
  (:class:`~stsmc_pin.control.baselines.FixedStaKeys`);
* ``"ct-pd"``: :class:`~stsmc_pin.control.baselines.ComputedTorquePD`
  (:class:`~stsmc_pin.control.baselines.CtPdKeys`).

Presets (gains in acceleration units, so they apply to any arm):

* ``"paper"``: the default reading of the paper (docs/theory.md). Terminal surface,
  ``beta = 17`` on the first joint and 20 on every other one (the paper's
  ``[17, 20]`` on its 2 joints), ``alpha = 0.9``; BF-STA gain set 1 on every
  joint: k1 ``rho = 7000, zeta = 1, b = 600``, k2 ``rho = 500, zeta = 5,
  b = 100``, ``eps = 0.1``, ``t1 = 0.5 s``, latch mode, ``delta = 0.01``.
* ``"paper-set2-joint2"``: as ``"paper"``, but gain set 2
  (``rho = zeta = 1, b = 50`` for both gains) on the second joint and every
  later one.

For ``"fixed-sta"`` the presets give the barrier values at ``s = 0``, i.e.
the gains the BF-STA settles to: ``k1 = b1, k2 = b2`` (600 and 100 for set 1,
50 and 50 for set 2). For ``"ct-pd"`` both presets give
``Kp = 400 [1/s^2], Kd = 40 [1/s]`` (critically damped at 20 rad/s, the
bandwidth of the paper's surface ``beta``).

On another robot, tune first ``beta`` (the bandwidth of the error on the
surface, bounded by the control rate and the joint's speed), then ``b1, b2``
(k2 above the rate of change of the disturbance in acceleration units,
``|d delta / dt|``, and k1 of the order of ``1.5 sqrt(k2)`` or more), then
``rho`` and ``eps`` (how fast the ramp must grow to bring ``|s|`` below
``eps`` before ``t1``).
"""

from __future__ import annotations

from typing import Any

from stsmc_pin.control.base import Controller
from stsmc_pin.control.baselines import CtPdParams, FixedStaParams  # declares fixed-sta, ct-pd
from stsmc_pin.control.bfsta import BfStaParams  # declares bf-sta
from stsmc_pin.control.kinds import CONTROLLERS, PRESETS, check_preset, record_kind
from stsmc_pin.control.limits import TorqueLimit
from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel

__all__ = [
    "CONTROLLERS",
    "PRESETS",
    "build_controller",
    "controller_params",
    "make_controller",
    "preset_params",
]


def __getattr__(name: str) -> Any:
    """``CONTROLLER_KINDS`` and ``OVERRIDES``, read from :data:`CONTROLLERS` when asked."""
    if name == "CONTROLLER_KINDS":
        return CONTROLLERS.names()
    if name == "OVERRIDES":
        return {kind: entry.key_names() for kind, entry in CONTROLLERS.items()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _kind(kind: str) -> Any:
    if kind not in CONTROLLERS:
        raise ParameterError(f"kind: expected one of {', '.join(CONTROLLERS)}; got {kind!r}")
    return CONTROLLERS[kind]


def preset_params(
    kind: str, preset: str, nv: int
) -> BfStaParams | FixedStaParams | CtPdParams | Any:
    """The parameter record of ``kind`` for ``preset`` on an ``nv``-joint arm.

    Raises:
        ParameterError: Unknown kind or preset (the message lists the valid ones).
    """
    entry = _kind(kind)
    check_preset(preset)
    return entry.preset(preset, nv)


def controller_params(
    kind: str,
    nv: int,
    *,
    discretization: str | None = None,
    preset: str = "paper",
    **overrides: Any,
) -> BfStaParams | FixedStaParams | CtPdParams | Any:
    """The parameter record :func:`make_controller` would build (same arguments).

    Raises:
        ParameterError: Unknown kind, preset or override key (the message
            lists the valid ones), or an invalid value.
    """
    entry = _kind(kind)
    base = preset_params(kind, preset, nv)
    accepted = entry.key_names()
    unknown = sorted(set(overrides) - set(accepted))
    if unknown:
        raise ParameterError(
            f"{kind}: unknown parameter(s) {', '.join(unknown)}; accepted: {', '.join(accepted)}"
        )
    over = dict(overrides)
    if discretization is not None:
        if not entry.has_sta():
            raise ParameterError(f"discretization: {kind} has no STA; leave it unset")
        over["discretization"] = discretization
    return entry.merged(base, over, nv)


def build_controller(
    robot: RobotModel,
    dt: float,
    params: BfStaParams | FixedStaParams | CtPdParams | Any,
    tau_max: TorqueLimit = None,
) -> Controller:
    """The controller for a parameter record (its type selects the kind).

    Args:
        robot: Nominal model (M0, C0, G0).
        dt: Sample period [s].
        params: The parameter record.
        tau_max: Torque limits (:func:`~stsmc_pin.control.limits.torque_limits`).

    Raises:
        ParameterError: Invalid ``dt``, unknown record type, a per-joint
            parameter whose length is not ``robot.nv``, or invalid ``tau_max``.
    """
    return record_kind(params).build(robot, dt, params, tau_max)


def make_controller(
    kind: str,
    robot: RobotModel,
    dt: float,
    *,
    discretization: str | None = None,
    preset: str = "paper",
    tau_max: TorqueLimit = None,
    **overrides: Any,
) -> Controller:
    """Build a controller by name from a preset and keyword overrides.

    Args:
        kind: A kind of :data:`~stsmc_pin.control.kinds.CONTROLLERS`:
            ``"bf-sta"``, ``"fixed-sta"`` or ``"ct-pd"``, or one declared
            by a plugin.
        robot: Nominal model the controller uses (M0, C0, G0).
        dt: Sample period [s].
        discretization: STA scheme, ``"explicit"``, ``"implicit"`` or
            ``"implicit-dc"``; None: ``DEFAULT_DISCRETIZATION``. Must be None
            for a kind without an STA (``"ct-pd"``).
        preset: ``"paper"`` or ``"paper-set2-joint2"`` (module docstring).
        tau_max: Actuator torque limits: None, ``"urdf"`` (the URDF effort
            limits), one bound or one per joint [N m]; the controller returns
            torques within them (control/limits.py).
        **overrides: Parameters replacing the preset's: the keys of the
            kind (its fields; :data:`OVERRIDES`). Surface: ``surface``
            (``"terminal"`` or ``"nonsingular"``), ``beta``, ``alpha``,
            ``e_min`` (terminal), ``gamma``, ``de_min`` (nonsingular). STA:
            ``delay_compensation``, ``w0``. ``"bf-sta"``: ``k1``, ``k2`` (a
            :class:`GainScheduleParams` or a dict of some of rho, zeta, b, eps,
            merged onto the preset's), ``t1``, ``mode``, ``delta``.
            ``"fixed-sta"``: ``k1``, ``k2`` (numbers or per-joint lists).
            ``"ct-pd"``: ``kp``, ``kd``. Per-joint values are a scalar or a
            list of ``robot.nv`` values.

    Returns:
        A fresh controller (state reset).

    Raises:
        ParameterError: Unknown kind, preset or override (the message lists
            the valid ones), or an invalid value (the message names it).
    """
    params = controller_params(
        kind, robot.nv, discretization=discretization, preset=preset, **overrides
    )
    return build_controller(robot, dt, params, tau_max)
