"""The closed loop: a sampled controller driving the integrated plant.

At each control sample ``t_k = k dt`` the simulator reads the plant state,
samples the reference, asks the controller for a torque and holds it (zero-order
hold) while a :mod:`~stsmc_pin.integrators` integrator advances the plant over
``[t_k, t_k + dt]``: ``substeps`` classic RK4 steps, or Dormand-Prince 5(4)
steps adapted to ``plant_tolerance`` (the configuration's default). Forward
dynamics is ``pin.aba`` on the plant (world convention), called once per
stage, with ``tau + tau_d(t)`` where the disturbance is evaluated at each
stage's time; ``result.meta["aba_calls"]`` counts the calls. The forward
dynamics is the plant's (:func:`stsmc_pin.plant.forward_dynamics`: ABA on
the torque less the joint damping and friction; the armature is in the
model). The plant may differ from the controller's model (e.g.
``robot.perturbed(1.2)``, or joint effects the model leaves out:
``robot.with_joint_effects(friction=2.0)``).

Everything is logged on the control sample grid into arrays preallocated for
the whole run, ``8 (8 nv + 1)`` bytes per sample, and returned as a
:class:`~stsmc_pin.result.Result` whose arrays are views of that log (no
copy), so a run's memory is linear in its duration. A run that diverges (a
non-finite state, ``|v| > v_max``, or a non-finite torque from the
controller), leaves the plant's URDF position or velocity limits, or is
interrupted with Ctrl-C stops there and returns what it computed, with
``status`` ``"diverged"``, ``"limit_exceeded"`` or ``"interrupted"`` and a
message giving the time and the state; so does a run whose adaptive plant
cannot reach the next sample in
:data:`~stsmc_pin.integrators.MAX_STEPS_PER_PERIOD` steps (a tolerance too
small for the arithmetic or the plant), with status ``"step_limit"``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np
from tqdm import tqdm

from stsmc_pin._jit import jit
from stsmc_pin.control.base import Controller
from stsmc_pin.control.limits import TorqueLimit, torque_limits
from stsmc_pin.disturbance import Disturbance
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import joint_array
from stsmc_pin.integrators import AdaptiveRK, FixedStepRK, RungeKutta
from stsmc_pin.models.continuous import nearest_winding
from stsmc_pin.plant import forward_dynamics
from stsmc_pin.reference import Reference
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel

#: Divergence bound on any joint velocity for a model without URDF velocity limits [rad/s or m/s].
DEFAULT_V_MAX = 1e3
#: The default divergence bound is this many times the largest URDF velocity limit.
V_MAX_FACTOR = 2.0
#: Wall time after which an automatic progress bar appears [s].
PROGRESS_AFTER = 2.0
# How often (in control samples) the loop updates the progress bar.
_CLOCK_EVERY = 512
# Samples of the reference evaluated at once when it offers sample_many.
_BLOCK = 1024
#: The logged arrays of a run, in the order of the log's rows.
LOG_ROWS = ("q", "v", "q_ref", "v_ref", "tau", "s", "k1", "k2")


def _torque_limit(torque_limit: TorqueLimit, robot: RobotModel) -> np.ndarray | None:
    """The per-joint torque bound, or None for no bound."""
    if torque_limit is None:
        return None
    return torque_limits(torque_limit, robot, "torque_limit")


def default_v_max(robot: RobotModel) -> float:
    """The default divergence bound [rad/s or m/s]: :data:`V_MAX_FACTOR` times the
    largest URDF velocity limit, :data:`DEFAULT_V_MAX` when no joint has one."""
    limits = robot.velocity_limit
    limits = limits[np.isfinite(limits) & (limits > 0.0)]
    return V_MAX_FACTOR * float(limits.max()) if limits.size else DEFAULT_V_MAX


def _joint_limits(robot: RobotModel) -> np.ndarray:
    """Rows lower, upper position and velocity limit; +-inf where a joint has none.

    ``lower == upper`` (a URDF without limit values) counts as no position limit.
    """
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    limited = hi > lo
    vel = robot.velocity_limit
    return np.stack(
        [
            np.where(limited, lo, -np.inf),
            np.where(limited, hi, np.inf),
            np.where(np.isfinite(vel) & (vel > 0.0), vel, np.inf),
        ]
    )


@jit
def _limit_violation(x: np.ndarray, limits: np.ndarray) -> int:
    """0, ``j + 1`` if joint ``j`` is outside its position limits, ``-(j + 1)`` if
    ``|v_j|`` is above its velocity limit (``x = [q, v]``; the first joint found)."""
    nv = limits.shape[1]
    for j in range(nv):
        if x[j] < limits[0, j] or x[j] > limits[1, j]:
            return j + 1
        if abs(x[nv + j]) > limits[2, j]:
            return -(j + 1)
    return 0


def _violation_message(
    t: float, code: int, x: np.ndarray, limits: np.ndarray, names: list[str]
) -> str:
    nv = limits.shape[1]
    j = abs(code) - 1
    if code > 0:
        q = x[j]
        bound = limits[0, j] if q < limits[0, j] else limits[1, j]
        what = f"position {q:.6g} beyond its URDF limit {bound:.6g} [rad or m]"
    else:
        what = f"velocity {x[nv + j]:.6g} beyond its URDF limit +-{limits[2, j]:.6g} [rad/s or m/s]"
    return (
        f"limit_exceeded at t = {t:.6g} s: joint {names[j]} {what}; "
        f"q = {_fmt(x[:nv])}, v = {_fmt(x[nv:])}"
    )


def _fmt(x: np.ndarray) -> str:
    return np.array2string(np.asarray(x), precision=4, separator=", ", max_line_width=10_000)


def _plain(x: np.ndarray) -> list[float | None]:
    """A JSON-safe list: non-finite entries become None."""
    return [float(e) if math.isfinite(e) else None for e in np.asarray(x, dtype=float)]


def _controller_params(controller: Controller) -> dict[str, Any] | None:
    """The controller's parameter record, if it has one (``params.to_dict()``)."""
    to_dict = getattr(getattr(controller, "params", None), "to_dict", None)
    return to_dict() if callable(to_dict) else None


def _controller_tau_max(controller: Controller) -> list[float | None] | None:
    """The controller's own torque limits, if it has any finite one."""
    tau_max = getattr(controller, "tau_max", None)
    if tau_max is None or not np.any(np.isfinite(tau_max)):
        return None
    return _plain(tau_max)


class _Progress:
    """The run's progress bar (tqdm) on a stream, shown only when enabled."""

    def __init__(self, stream: TextIO, total: float, mode: bool | None) -> None:
        self.enabled = stream.isatty() if mode is None else mode
        self._bar = tqdm(
            total=total,
            file=stream,
            disable=not self.enabled,
            delay=PROGRESS_AFTER if mode is None else 0.0,
            ascii=".#",
            bar_format="simulating [{bar:30}] t = {n:.3f}/{total:g} s  eta {remaining} ",
            # A fixed size: on a terminal that reports none (a bare pty) tqdm
            # would trim the line (under 100 characters) to nothing.
            ncols=120,
            nrows=24,
        )

    def update(self, t: float) -> None:
        """Show the simulated time ``t`` [s]."""
        self._bar.update(t - self._bar.n)

    def close(self) -> None:
        self._bar.close()


# What _log_sample returns when an output has the wrong size (a joint code is +-(j + 1)).
_BAD_OUTPUT = -(2**31)


@jit
def _log_sample(
    log: np.ndarray,
    k: int,
    x: np.ndarray,
    tau: np.ndarray,
    s: np.ndarray,
    k1: np.ndarray,
    k2: np.ndarray,
    limits: np.ndarray,
) -> int:
    """Write sample ``k`` of ``q, v`` (from ``x = [q, v]``), ``tau, s, k1, k2`` into ``log``,
    then test ``x`` against the joint ``limits`` (one compiled call per sample).

    ``log`` rows are ``[q, v, q_ref, v_ref, tau, s, k1, k2]``; the reference
    rows are written by the caller.

    Returns:
        :data:`_BAD_OUTPUT` if one of ``tau, s, k1, k2`` is not of size nv
        (nothing written then); else what :func:`_limit_violation` returns.
    """
    nv = log.shape[2]
    if tau.shape[0] != nv or s.shape[0] != nv or k1.shape[0] != nv or k2.shape[0] != nv:
        return _BAD_OUTPUT
    for j in range(nv):
        log[0, k, j] = x[j]
        log[1, k, j] = x[nv + j]
        log[4, k, j] = tau[j]
        log[5, k, j] = s[j]
        log[6, k, j] = k1[j]
        log[7, k, j] = k2[j]
    return _limit_violation(x, limits)


def _output_error(nv: int, **arrays: np.ndarray) -> ParameterError:
    """The error for a controller whose torque or signals are not of shape (nv,)."""
    shapes = ", ".join(f"{name} {np.shape(a)}" for name, a in arrays.items())
    return ParameterError(
        f"controller: expected its torque and signals of shape ({nv},), got {shapes}"
    )


def _integrator_meta(stepper: RungeKutta, dt: float) -> dict[str, Any]:
    """What the plant integration was and what it cost (``aba_calls``: forward-dynamics calls)."""
    substeps = stepper.substeps if isinstance(stepper, FixedStepRK) else None
    return {
        "substeps": substeps,
        "plant_dt": None if substeps is None else dt / substeps,
        "plant_tolerance": stepper.tolerance if isinstance(stepper, AdaptiveRK) else None,
        "integrator": stepper.tableau.name,
        "plant_steps": stepper.steps,
        "aba_calls": stepper.aba_calls,
    }


def _step_limit_message(
    stepper: RungeKutta, t: float, t_next: float, q: np.ndarray, v: np.ndarray
) -> str:
    """Why a run stopped at the adaptive plant's step cap: where, and what to change."""
    tolerance = getattr(stepper, "tolerance", math.nan)
    return (
        f"stopped at t = {getattr(stepper, 't_reached', t):.6g} s, q = {_fmt(q)}, "
        f"v = {_fmt(v)}: the plant took {getattr(stepper, 'max_steps', '?')} steps after the "
        f"sample at t = {t:.6g} s without reaching the next one, at plant_tolerance = "
        f"{tolerance:g} [rad and rad/s], which this run cannot meet: raise "
        "simulation.plant_tolerance"
    )


def _integrator(
    integrator: RungeKutta | None, substeps: int | None, plant_tolerance: float | None
) -> RungeKutta:
    """The plant integrator the arguments of :func:`simulate` ask for."""
    if integrator is not None:
        if substeps is not None or plant_tolerance is not None:
            raise ParameterError("integrator: give it alone, without substeps or plant_tolerance")
        if not isinstance(integrator, RungeKutta):
            raise ParameterError(
                f"integrator: expected a FixedStepRK or AdaptiveRK, got {type(integrator).__name__}"
            )
        return integrator
    if plant_tolerance is not None:
        if substeps is not None:
            raise ParameterError(
                "substeps, plant_tolerance: give one (fixed RK4 steps or an error-controlled step)"
            )
        return AdaptiveRK(plant_tolerance)
    return FixedStepRK(1 if substeps is None else substeps)


def simulate(
    controller: Controller,
    reference: Reference,
    *,
    duration: float,
    plant: RobotModel | None = None,
    disturbance: Disturbance | None = None,
    substeps: int | None = None,
    plant_tolerance: float | None = None,
    integrator: RungeKutta | None = None,
    q0: Sequence[float] | np.ndarray | None = None,
    v0: Sequence[float] | np.ndarray | None = None,
    torque_limit: TorqueLimit = None,
    v_max: float | None = None,
    check_limits: bool = True,
    progress: bool | None = None,
) -> Result:
    """Simulate the sampled closed loop and log it.

    The controller is reset, then called at ``t_k = k dt`` for
    ``k = 0 .. round(duration / dt)`` (the last call only logs). It receives
    views of the plant state: it must not keep them past the call.

    Args:
        controller: Any :class:`~stsmc_pin.control.base.Controller`; its
            ``dt`` is the control period [s].
        reference: The trajectory to track (same number of joints). One with
            ``sample_many(t)`` (e.g. :class:`~stsmc_pin.reference.SineReference`) is
            evaluated for blocks of samples at once, with the same numbers.
        duration: Simulated time [s], at least one control period.
        plant: The simulated robot; default an independent copy of
            ``controller.robot`` (a perfect model). Give
            ``controller.robot.perturbed(1.2)`` for a plant 20 % heavier.
        disturbance: External torque added to the plant input; default none.
        substeps: Classic RK4 steps per control period (plant step ``dt /
            substeps``); default 1 when ``plant_tolerance`` is not given.
        plant_tolerance: Integrate the plant with Dormand-Prince 5(4) steps
            adapted so that each step's estimated local error is at most
            this, on every ``q`` [rad] and ``v`` [rad/s]
            (:class:`~stsmc_pin.integrators.AdaptiveRK`); exclusive with
            ``substeps``.
        integrator: Any :class:`~stsmc_pin.integrators.RungeKutta` (another
            tableau or step rule); exclusive with the two above.
        q0: Initial positions [rad or m]; default ``plant.home()`` (the middle
            of the joint ranges: ``[0, 0]`` on the paper's arm, its initial
            state in the paper's case).
        v0: Initial velocities [rad/s or m/s]; default zero.
        torque_limit: None (no limit), ``"urdf"`` (the controller model's
            effort limits) or a bound per joint or for all [N m]; the applied
            torque is clipped to ``[-limit, limit]`` and the hits are counted.
            This is the actuator; give the controller its limits too
            (``tau_max``) so that its law accounts for them.
        v_max: Divergence bound on every ``|v|`` [rad/s or m/s]; None:
            :func:`default_v_max` of the plant (from its URDF velocity limits).
        check_limits: Stop with status ``"limit_exceeded"`` at the first
            sample whose state is outside the plant's URDF position or
            velocity limits (the sample is logged).
        progress: None: a progress bar on stderr if it is a terminal and the
            run lasts more than a few seconds of wall time; True: always;
            False: never.

    Returns:
        The logged run. ``status`` is ``"completed"``, ``"diverged"`` (the
        logs stop at the last good sample; ``message`` gives the time and
        state), ``"limit_exceeded"`` (the logs end with the first sample
        outside the limits; ``message`` gives the time, joint, value and
        limit), ``"step_limit"`` (the adaptive plant needed more than its
        step cap between two samples; the logs end with the sample before)
        or ``"interrupted"`` (Ctrl-C). ``meta`` records the
        controller, rates, plant mass scale, clamp and limit hits and the
        wall time.

    Raises:
        ParameterError: Mismatched sizes or an invalid argument (the message
            names it).
    """
    setup = _check_arguments(
        controller,
        reference,
        duration,
        plant,
        disturbance,
        (integrator, substeps, plant_tolerance),
        q0,
        v0,
        torque_limit,
        v_max,
    )
    # One log, array-major: log[i] is the (N, nv) array of LOG_ROWS[i], so the
    # result takes views of it without a copy (8 nv + 1 floats per sample).
    log = np.empty((len(LOG_ROWS), setup.n_samples, setup.plant.nv))
    bar = _Progress(sys.stderr, float(setup.t_grid[-1]), progress)
    wall0 = time.perf_counter()
    try:
        outcome = _run_loop(controller, reference, setup, log, check_limits, bar)
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    n, n_samples = outcome.samples, setup.n_samples
    # Views of the log; a run stopped early copies its rows so the rest is freed.
    arrays = {
        name: log[i, :n] if n == n_samples else log[i, :n].copy() for i, name in enumerate(LOG_ROWS)
    }
    return Result(
        t=setup.t_grid if n == n_samples else setup.t_grid[:n].copy(),
        joint_names=controller.robot.joint_names,
        robot=controller.robot.source,
        status=outcome.status,
        message=outcome.message,
        meta=_run_meta(controller, reference, disturbance, setup, outcome, wall),
        **arrays,
    )


@dataclass(frozen=True)
class _Setup:
    """The checked arguments of a run and what follows from them."""

    plant: RobotModel
    dt: float
    duration: float
    stepper: RungeKutta
    v_max: float
    q_init: np.ndarray
    v_init: np.ndarray
    limit: np.ndarray | None
    joint_limits: np.ndarray
    disturbance: Disturbance | None
    t_grid: np.ndarray

    @property
    def n_samples(self) -> int:
        """Control samples of the run, both ends included."""
        return len(self.t_grid)


def _check_arguments(
    controller: Controller,
    reference: Reference,
    duration: float,
    plant: RobotModel | None,
    disturbance: Disturbance | None,
    integration: tuple[RungeKutta | None, int | None, float | None],
    q0: Sequence[float] | np.ndarray | None,
    v0: Sequence[float] | np.ndarray | None,
    torque_limit: TorqueLimit,
    v_max: float | None,
) -> _Setup:
    """The arguments of :func:`simulate`, checked (the error names the first bad one).

    ``integration`` is ``(integrator, substeps, plant_tolerance)``.
    """
    robot = controller.robot
    plant = robot.copy() if plant is None else plant
    nv = plant.nv
    if robot.nv != nv or reference.nv != nv:
        raise ParameterError(
            f"plant/controller/reference: joint counts differ ({nv}, {robot.nv}, {reference.nv})"
        )
    if disturbance is not None and disturbance.nv != nv:
        raise ParameterError(f"disturbance: has {disturbance.nv} joints, the plant has {nv}")
    dt = float(controller.dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ParameterError(f"controller.dt: must be a positive period [s], got {dt}")
    if not (math.isfinite(duration) and duration >= dt):
        raise ParameterError(
            f"duration: must be a finite time >= the control period {dt} s, got {duration}"
        )
    stepper = _integrator(*integration)
    if v_max is None:
        v_max = default_v_max(plant)
    if not (v_max > 0.0):
        raise ParameterError(f"v_max: must be > 0 [rad/s], got {v_max}")
    return _Setup(
        plant=plant,
        dt=dt,
        duration=float(duration),
        stepper=stepper,
        v_max=float(v_max),
        q_init=plant.home() if q0 is None else joint_array(q0, nv, "q0"),
        v_init=np.zeros(nv) if v0 is None else joint_array(v0, nv, "v0"),
        limit=_torque_limit(torque_limit, robot),
        joint_limits=_joint_limits(plant),
        disturbance=None if disturbance is None or disturbance.is_zero else disturbance,
        t_grid=np.arange(int(round(duration / dt)) + 1) * dt,
    )


@dataclass
class _Outcome:
    """How a run ended: status, message, logged samples, the applied-torque limit's hits."""

    status: str
    message: str
    samples: int
    limit_hits: np.ndarray

    def stop(self, status: str, message: str) -> None:
        """End the run with ``status``."""
        self.status, self.message = status, message


def _run_loop(
    controller: Controller,
    reference: Reference,
    setup: _Setup,
    log: np.ndarray,
    check_limits: bool,
    bar: _Progress,
) -> _Outcome:
    """The closed loop, logged into ``log`` sample by sample until the end or a stop."""
    nv, dt, n_samples, t_grid = setup.plant.nv, setup.dt, setup.n_samples, setup.t_grid
    limit, joint_limits, names = setup.limit, setup.joint_limits, controller.robot.joint_names
    # Unchecked: limits no state is outside of.
    checked = (
        joint_limits if check_limits else np.array([[-np.inf], [np.inf], [np.inf]]) * np.ones(nv)
    )
    advance, x = _start_plant(setup)
    q, v = x[:nv], x[nv:]  # views: the plant step moves them
    log_qref, log_vref = log[2], log[3]
    tau_sat = np.zeros(nv)
    out = _Outcome("completed", "", 0, np.zeros(nv, dtype=np.int64))
    limit_hits, n_done = out.limit_hits, 0
    sample, control = reference.sample, controller.step
    # A reference that evaluates a whole time grid at once (same numbers as
    # sample(t)) fills the q_ref/v_ref logs block by block: no per-sample call.
    sample_many = getattr(reference, "sample_many", None)
    next_block, a_block, block0 = 0, log_qref, 0
    # Continuous joints: the reference moved by whole turns to the state's, so that
    # the law's q - q_ref is the short way across +-pi (q and q_ref stay angles).
    robot = controller.robot
    winding = robot.continuous if np.any(robot.continuous) else None
    show = bar.enabled
    controller.reset()
    try:
        for k in range(n_samples):
            t = k * dt
            if sample_many is None:
                q_ref, v_ref, a_ref = sample(t)
                log_qref[k] = q_ref
                log_vref[k] = v_ref
            else:
                if k == next_block:
                    block0, next_block = k, min(k + _BLOCK, n_samples)
                    a_block = _fill_block(sample_many, t_grid, block0, next_block, log)
                q_ref, v_ref, a_ref = log_qref[k], log_vref[k], a_block[k - block0]
            if winding is not None:
                q_ref = nearest_winding(q_ref, q, winding)
            tau_c = control(t, q, v, q_ref, v_ref, a_ref)
            last = k == n_samples - 1
            # The plant step tests the torque (code 1); test it here when the
            # limit would mask it or no step follows.
            if (limit is not None or last) and not math.isfinite(tau_c @ tau_c):
                code = 1
            else:
                # The applied torque (inline: this loop is the simulator's cost).
                if limit is None:
                    tau = tau_c  # used before the controller's next step overwrites it
                else:
                    tau = np.clip(tau_c, -limit, limit, out=tau_sat)
                    limit_hits += tau != tau_c
                signals = controller.signals
                bad = _log_sample(log, k, x, tau, signals.s, signals.k1, signals.k2, checked)
                if bad == _BAD_OUTPUT:
                    raise _output_error(nv, tau=tau, s=signals.s, k1=signals.k1, k2=signals.k2)
                n_done = k + 1
                if bad:
                    out.stop("limit_exceeded", _violation_message(t, bad, x, joint_limits, names))
                    break
                if last:
                    break
                code = advance(t, (k + 1) * dt, tau)
            if code:
                if code == 1:
                    n_done = k
                    out.stop("diverged", _bad_torque_message(t, tau_c, q, v))
                    break
                if code == 3:  # the adaptive plant's step cap: the state is short of t_k+1
                    out.stop(
                        "step_limit", _step_limit_message(setup.stepper, t, (k + 1) * dt, q, v)
                    )
                    break
                # code 2: the cheap test fired, the exact one decides
                if message := _divergence_message(t, (k + 1) * dt, x, v, setup.v_max):
                    out.stop("diverged", message)
                    break
            if show and k % _CLOCK_EVERY == 0:
                bar.update(t)
    except KeyboardInterrupt:
        out.stop("interrupted", _interrupt_message(n_done, t_grid, log[0]))
    out.samples = n_done
    return out


def _start_plant(setup: _Setup) -> tuple[Callable[[float, float, np.ndarray], int], np.ndarray]:
    """Reset the integrator at the initial state: its period step and its state ``[q, v]``."""
    stepper = setup.stepper
    stepper.reset(
        forward_dynamics(setup.plant),
        np.concatenate([setup.q_init, setup.v_init]),
        setup.disturbance,
        setup.v_max,
    )
    return stepper.period, stepper.x


def _interrupt_message(n_done: int, t_grid: np.ndarray, log_q: np.ndarray) -> str:
    t_last = t_grid[n_done - 1] if n_done else 0.0
    return f"interrupted at t = {t_last:.6g} s, q = {_fmt(log_q[max(n_done - 1, 0)])}"


def _fill_block(
    sample_many: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]],
    t_grid: np.ndarray,
    start: int,
    stop: int,
    log: np.ndarray,
) -> np.ndarray:
    """Log the reference of samples ``start:stop`` at once; return their accelerations."""
    q_blk, v_blk, a_blk = sample_many(t_grid[start:stop])
    log[2, start:stop] = q_blk
    log[3, start:stop] = v_blk
    return a_blk


def _bad_torque_message(t: float, tau_c: np.ndarray, q: np.ndarray, v: np.ndarray) -> str:
    return (
        f"diverged at t = {t:.6g} s: the controller returned a non-finite torque "
        f"{_fmt(tau_c)} at q = {_fmt(q)}, v = {_fmt(v)}"
    )


def _divergence_message(t: float, t_next: float, x: np.ndarray, v: np.ndarray, v_max: float) -> str:
    """Why the state at ``t_next`` diverged, or "" if the exact test clears it."""
    if not np.all(np.isfinite(x)):
        reason = "non-finite state"
    elif np.max(np.abs(v)) > v_max:
        reason = f"|v| > v_max = {v_max:g}"
    else:
        return ""
    return (
        f"diverged at t = {t_next:.6g} s: {reason}, q = {_fmt(x[: v.shape[0]])}, v = {_fmt(v)} "
        f"(last logged sample t = {t:.6g} s)"
    )


def _run_meta(
    controller: Controller,
    reference: Reference,
    disturbance: Disturbance | None,
    setup: _Setup,
    outcome: _Outcome,
    wall: float,
) -> dict[str, Any]:
    """The run's record: controller, rates, plant, limits and hits, wall time."""
    robot, plant, n, dt = controller.robot, setup.plant, outcome.samples, setup.dt
    signals = controller.signals
    return {
        "controller": str(getattr(controller, "kind", type(controller).__name__)),
        "discretization": getattr(controller, "discretization", None),
        "controller_params": _controller_params(controller),
        "rate_hz": 1.0 / dt,
        "dt": dt,
        **_integrator_meta(setup.stepper, dt),
        "duration": setup.duration,
        "t_end": float(setup.t_grid[n - 1]) if n else 0.0,
        "samples": n,
        "plant_mass_scale": plant.mass_scale.tolist(),
        "plant_joint_effects": plant.joint_effects(),
        "model_joint_effects": robot.joint_effects(),
        "reference": reference.describe() if hasattr(reference, "describe") else {},
        "disturbance": disturbance.describe() if disturbance is not None else {"kind": "none"},
        "continuous_joints": [
            j for j, c in zip(robot.joint_names, robot.continuous, strict=True) if c
        ],
        "q0": setup.q_init.tolist(),
        "v0": setup.v_init.tolist(),
        "torque_limit": None if setup.limit is None else _plain(setup.limit),
        "tau_max": _controller_tau_max(controller),
        "effort_limit": _plain(robot.effort_limit),
        "velocity_limit": _plain(setup.joint_limits[2]),
        "torque_limit_hits": outcome.limit_hits.tolist(),
        "barrier_clamp_hits": np.asarray(signals.clamp_count, dtype=np.int64).tolist(),
        "v_max": setup.v_max,
        "wall_time_s": wall,
    }
