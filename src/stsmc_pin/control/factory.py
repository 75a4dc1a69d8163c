"""Presets and :func:`make_controller`, the one way to build a controller by name.

Kinds:

* ``"bf-sta"``: :class:`~stsmc_pin.control.bfsta.BfStaController`;
* ``"fixed-sta"``: :class:`~stsmc_pin.control.baselines.FixedGainSta`;
* ``"ct-pd"``: :class:`~stsmc_pin.control.baselines.ComputedTorquePD`.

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

from collections.abc import Mapping
from typing import Any

from stsmc_pin.control.base import Controller
from stsmc_pin.control.baselines import ComputedTorquePD, CtPdParams, FixedGainSta, FixedStaParams
from stsmc_pin.control.bfsta import BfStaController, BfStaParams
from stsmc_pin.control.gains import BarrierGainParams, FixedGainParams, GainSchedule
from stsmc_pin.control.limits import TorqueLimit
from stsmc_pin.control.surface import (
    NonsingularSurfaceParams,
    SurfaceParams,
    TerminalSurfaceParams,
)
from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel

CONTROLLER_KINDS = ("bf-sta", "fixed-sta", "ct-pd")
"""Accepted ``kind`` values of :func:`make_controller`."""

PRESETS = ("paper", "paper-set2-joint2")
"""Accepted ``preset`` values of :func:`make_controller`."""

_SET1 = {"k1": (7000.0, 1.0, 600.0), "k2": (500.0, 5.0, 100.0)}  # rho, zeta, b
_SET2 = {"k1": (1.0, 1.0, 50.0), "k2": (1.0, 1.0, 50.0)}
_EPS = 0.1

_SURFACE_KEYS = ("surface", "beta", "alpha", "e_min", "gamma", "de_min")
_STA_KEYS = ("discretization", "delay_compensation", "w0")
OVERRIDES = {
    "bf-sta": (*_SURFACE_KEYS, "k1", "k2", "t1", "mode", "delta", *_STA_KEYS),
    "fixed-sta": (*_SURFACE_KEYS, "k1", "k2", *_STA_KEYS),
    "ct-pd": ("kp", "kd"),
}
"""Keyword overrides :func:`make_controller` accepts, per kind."""


def _check_kind_preset(kind: str, preset: str) -> None:
    if kind not in CONTROLLER_KINDS:
        raise ParameterError(f"kind: expected one of {', '.join(CONTROLLER_KINDS)}; got {kind!r}")
    if preset not in PRESETS:
        raise ParameterError(f"preset: expected one of {', '.join(PRESETS)}; got {preset!r}")


def _paper_beta(nv: int) -> float | tuple[float, ...]:
    return 17.0 if nv == 1 else (17.0, *([20.0] * (nv - 1)))


def _per_joint_set(name: str, index: int, preset: str, nv: int) -> float | tuple[float, ...]:
    """Value ``index`` (0 rho, 1 zeta, 2 b) of gain ``name`` for every joint."""
    first = _SET1[name][index]
    if preset == "paper" or nv == 1:
        return first
    return (first, *([_SET2[name][index]] * (nv - 1)))


def preset_params(kind: str, preset: str, nv: int) -> BfStaParams | FixedStaParams | CtPdParams:
    """The parameter record of ``kind`` for ``preset`` on an ``nv``-joint arm.

    Raises:
        ParameterError: Unknown kind or preset (the message lists the valid ones).
    """
    _check_kind_preset(kind, preset)
    if kind == "ct-pd":
        return CtPdParams(kp=400.0, kd=40.0)
    surface = TerminalSurfaceParams(beta=_paper_beta(nv), alpha=0.9)
    if kind == "fixed-sta":
        return FixedStaParams(
            surface,
            FixedGainParams(
                k1=_per_joint_set("k1", 2, preset, nv), k2=_per_joint_set("k2", 2, preset, nv)
            ),
        )
    schedules = {
        name: GainSchedule(
            rho=_per_joint_set(name, 0, preset, nv),
            zeta=_per_joint_set(name, 1, preset, nv),
            b=_per_joint_set(name, 2, preset, nv),
            eps=_EPS,
        )
        for name in ("k1", "k2")
    }
    return BfStaParams(surface, BarrierGainParams(schedules["k1"], schedules["k2"], t1=0.5))


def _override_surface(base: SurfaceParams, over: dict[str, Any]) -> SurfaceParams:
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
    raise ParameterError(f"surface: expected one of terminal, nonsingular; got {kind!r}")


def _override_schedule(base: GainSchedule, value: object, name: str) -> GainSchedule:
    if isinstance(value, GainSchedule):
        return value
    if isinstance(value, Mapping):
        return GainSchedule.from_dict({**base.to_dict(), **value}, name)
    raise ParameterError(
        f"{name}: expected a GainSchedule or a table with some of rho, zeta, b, eps; got {value!r}"
    )


def controller_params(
    kind: str,
    nv: int,
    *,
    discretization: str | None = None,
    preset: str = "paper",
    **overrides: Any,
) -> BfStaParams | FixedStaParams | CtPdParams:
    """The parameter record :func:`make_controller` would build (same arguments).

    Raises:
        ParameterError: Unknown kind, preset or override key (the message
            lists the valid ones), or an invalid value.
    """
    params = preset_params(kind, preset, nv)
    over = dict(overrides)
    unknown = sorted(set(over) - set(OVERRIDES[kind]))
    if unknown:
        raise ParameterError(
            f"{kind}: unknown parameter(s) {', '.join(unknown)}; accepted: {', '.join(OVERRIDES[kind])}"
        )
    if isinstance(params, CtPdParams):
        if discretization is not None:
            raise ParameterError("discretization: ct-pd has no STA; leave it unset")
        return CtPdParams(kp=over.get("kp", params.kp), kd=over.get("kd", params.kd))
    if discretization is not None:
        over["discretization"] = discretization
    surface = _override_surface(params.surface, over)
    sta = {k: over.pop(k) for k in _STA_KEYS if k in over}
    if isinstance(params, FixedStaParams):
        gains = FixedGainParams(
            k1=over.pop("k1", params.gains.k1), k2=over.pop("k2", params.gains.k2)
        )
        return FixedStaParams(surface, gains, **sta)
    g = params.gains
    barrier = BarrierGainParams(
        k1=_override_schedule(g.k1, over.pop("k1", g.k1), "k1"),
        k2=_override_schedule(g.k2, over.pop("k2", g.k2), "k2"),
        t1=over.pop("t1", g.t1),
        mode=over.pop("mode", g.mode),
        delta=over.pop("delta", g.delta),
    )
    return BfStaParams(surface, barrier, **sta)


def build_controller(
    robot: RobotModel,
    dt: float,
    params: BfStaParams | FixedStaParams | CtPdParams,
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
    if isinstance(params, BfStaParams):
        return BfStaController(robot, dt, params, tau_max)
    if isinstance(params, FixedStaParams):
        return FixedGainSta(robot, dt, params, tau_max)
    if isinstance(params, CtPdParams):
        return ComputedTorquePD(robot, dt, params, tau_max)
    raise ParameterError(
        f"params: expected BfStaParams, FixedStaParams or CtPdParams; got {params!r}"
    )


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
        kind: ``"bf-sta"``, ``"fixed-sta"`` or ``"ct-pd"``.
        robot: Nominal model the controller uses (M0, C0, G0).
        dt: Sample period [s].
        discretization: STA scheme, ``"explicit"``, ``"implicit"`` or
            ``"implicit-dc"``; None: ``DEFAULT_DISCRETIZATION``. Must be None
            for ``"ct-pd"``.
        preset: ``"paper"`` or ``"paper-set2-joint2"`` (module docstring).
        tau_max: Actuator torque limits: None, ``"urdf"`` (the URDF effort
            limits), one bound or one per joint [N m]; the controller returns
            torques within them (control/limits.py).
        **overrides: Parameters replacing the preset's, per kind (see
            :data:`OVERRIDES`). Surface: ``surface`` (``"terminal"`` or
            ``"nonsingular"``), ``beta``, ``alpha``, ``e_min`` (terminal),
            ``gamma``, ``de_min`` (nonsingular). STA: ``delay_compensation``,
            ``w0``. ``"bf-sta"``: ``k1``, ``k2`` (a :class:`GainSchedule` or a
            dict of some of rho, zeta, b, eps, merged onto the preset's),
            ``t1``, ``mode``, ``delta``. ``"fixed-sta"``: ``k1``, ``k2``
            (numbers or per-joint lists). ``"ct-pd"``: ``kp``, ``kd``.
            Per-joint values are a scalar or a list of ``robot.nv`` values.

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
