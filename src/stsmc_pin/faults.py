"""Faults of a real control loop, as wrappers around any controller.

Each wrapper implements :class:`~stsmc_pin.control.base.Controller` around an
inner controller, so :func:`~stsmc_pin.simulate.simulate` runs it unchanged:

* :class:`MeasurementNoise`: seeded Gaussian noise on the measured ``q`` and
  ``v`` before the inner controller sees them (the plant and the log keep the
  true state);
* :class:`ComputationDelay`: the torque computed at sample ``k`` is applied
  from sample ``k + samples`` on (zero torque until the first one arrives),
  as when the computation takes a whole sample period.

Wrappers nest (``ComputationDelay(MeasurementNoise(c, ...))``) and forward
``robot``, ``dt``, ``signals`` and any other attribute (``params``,
``discretization``) to the inner controller; ``reset()`` resets the inner
controller and the fault's own state (the noise generator is re-seeded, so a
reset run repeats bit for bit). Torque saturation needs no wrapper: it is
``simulate(..., torque_limit=...)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from pydantic import Field
from typing_extensions import Self

from stsmc_pin.control.base import Controller, ControllerSignals
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import Count, Params, PerJointNonNegative, expand, joint_array
from stsmc_pin.registry import Registry
from stsmc_pin.robot import RobotModel

#: Default seed of the measurement noise of ``[faults]``.
DEFAULT_NOISE_SEED = 1


class _ControllerWrapper:
    """Forwards the :class:`Controller` interface to ``inner``."""

    def __init__(self, controller: Controller) -> None:
        if not callable(getattr(controller, "step", None)) or not hasattr(controller, "robot"):
            raise ParameterError(
                f"controller: expected a Controller (robot, dt, signals, reset, step), "
                f"got {type(controller).__name__}"
            )
        self.inner = controller

    @property
    def robot(self) -> RobotModel:
        """The inner controller's nominal model."""
        return self.inner.robot

    @robot.setter
    def robot(self, value: RobotModel) -> None:
        self.inner.robot = value

    @property
    def dt(self) -> float:
        """The inner controller's sample period [s]."""
        return self.inner.dt

    @dt.setter
    def dt(self, value: float) -> None:
        self.inner.dt = value

    @property
    def signals(self) -> ControllerSignals:
        """The inner controller's signals of the last step."""
        return self.inner.signals

    @signals.setter
    def signals(self, value: ControllerSignals) -> None:
        self.inner.signals = value

    @property
    def kind(self) -> str:
        """What the run's record calls the controller: the inner one's kind."""
        return str(getattr(self.inner, "kind", type(self.inner).__name__))

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes not found here: params, discretization, preset...
        if name == "inner":  # not set yet (during unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self, t0: float | None = None) -> None:
        """Reset the inner controller (``t0``: its start time [s], None: its first step)."""
        if t0 is None:  # any Controller, also one whose reset takes no argument
            self.inner.reset()
        else:
            self.inner.reset(t0)


class MeasurementNoise(_ControllerWrapper):
    """Gaussian noise on the measured positions and velocities.

    At every step the inner controller receives ``q + sigma_q n_q`` and
    ``v + sigma_v n_v`` with ``n_q, n_v`` independent standard normal draws
    from a generator seeded with ``seed`` (re-seeded by :meth:`reset`).

    Args:
        controller: The controller the noisy measurements go to.
        sigma_q: Standard deviation of the position noise [rad or m], one
            value or one per joint, >= 0.
        sigma_v: Standard deviation of the velocity noise [rad/s or m/s], one
            value or one per joint, >= 0.
        seed: Seed of the noise generator (``numpy.random.default_rng``).

    Raises:
        ParameterError: A negative, non-finite or wrong-length sigma, or a
            seed that is not a non-negative integer.
    """

    def __init__(
        self,
        controller: Controller,
        sigma_q: float | Sequence[float] | np.ndarray,
        sigma_v: float | Sequence[float] | np.ndarray,
        seed: int = 0,
    ) -> None:
        super().__init__(controller)
        nv = controller.robot.nv
        self.sigma_q = joint_array(sigma_q, nv, "sigma_q", low=0.0)
        self.sigma_v = joint_array(sigma_v, nv, "sigma_v", low=0.0)
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ParameterError(f"seed: expected an integer >= 0, got {seed!r}")
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        self._q = np.zeros(nv)
        self._v = np.zeros(nv)

    def reset(self, t0: float | None = None) -> None:
        """Reset the inner controller and re-seed the noise."""
        super().reset(t0)
        self._rng = np.random.default_rng(self.seed)

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        q_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> np.ndarray:
        """The inner controller's torque for the noisy measurement of ``(q, v)`` [N m]."""
        rng = self._rng
        rng.standard_normal(out=self._q)
        self._q *= self.sigma_q
        self._q += q
        rng.standard_normal(out=self._v)
        self._v *= self.sigma_v
        self._v += v
        return self.inner.step(t, self._q, self._v, q_ref, v_ref, a_ref)


class ComputationDelay(_ControllerWrapper):
    """The torque reaches the plant ``samples`` control periods after its measurement.

    The inner controller runs at every sample on the current measurement; the
    torque returned is the one it computed ``samples`` samples earlier (zero
    before that). One sample is what a controller whose computation takes
    its whole period gives; the BF-STA's ``delay_compensation=True`` is made
    for exactly that case.

    Args:
        controller: The controller whose output is delayed.
        samples: Delay in control periods, an integer >= 0 (0: no delay).

    Raises:
        ParameterError: ``samples`` not an integer >= 0.
    """

    def __init__(self, controller: Controller, samples: int = 1) -> None:
        super().__init__(controller)
        if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples < 0:
            raise ParameterError(f"samples: expected an integer >= 0, got {samples!r}")
        self.samples = int(samples)
        nv = controller.robot.nv
        # Ring of the last `samples` torques; slot k % samples holds tau_(k - samples).
        self._queue = np.zeros((self.samples, nv))
        self._out = np.zeros(nv)
        self._k = 0

    @property
    def delay(self) -> float:
        """The delay [s]."""
        return self.samples * float(self.dt)

    def reset(self, t0: float | None = None) -> None:
        """Reset the inner controller and empty the queue (zero torque pending)."""
        super().reset(t0)
        self._queue.fill(0.0)
        self._k = 0

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        q_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> np.ndarray:
        """The torque the inner controller computed ``samples`` samples ago [N m]."""
        tau = self.inner.step(t, q, v, q_ref, v_ref, a_ref)
        if self.samples == 0:
            return tau
        slot = self._queue[self._k % self.samples]
        np.copyto(self._out, slot)
        # Non-finite torques travel through the queue too, so a diverging inner
        # controller is still reported (late, as the plant would see it).
        np.copyto(slot, tau)
        self._k += 1
        return self._out


# ------------------------------------------------------------- the kinds


class FaultParams(Params):
    """Base of the fault kinds: each contributes its keys to the ``[faults]`` table."""

    def active(self) -> bool:
        """Whether the fault changes anything (else the controller is not wrapped)."""
        raise NotImplementedError

    def resolved(self, nv: int) -> Self:
        """This record with per-joint values spelled out for ``nv`` joints."""
        return self

    def wrap(self, controller: Controller) -> Controller:
        """``controller`` inside this fault."""
        raise NotImplementedError


FAULTS: Registry[type[FaultParams]] = Registry("fault")
"""Fault kinds, wrapped around the controller in this order (the first innermost)."""


@FAULTS.register("noise")
class NoiseParams(FaultParams):
    """:class:`MeasurementNoise`."""

    sigma_q: PerJointNonNegative = Field(
        0.0, description="standard deviation of Gaussian noise on the measured positions [rad]"
    )
    sigma_v: PerJointNonNegative = Field(
        0.0, description="the same on the measured velocities [rad/s]"
    )
    noise_seed: Count = Field(
        DEFAULT_NOISE_SEED, description="seed of that noise (a run repeats bit for bit)"
    )

    def active(self) -> bool:
        return bool(np.any(np.asarray(self.sigma_q)) or np.any(np.asarray(self.sigma_v)))

    def resolved(self, nv: int) -> Self:
        return self.model_copy(
            update={"sigma_q": expand(self.sigma_q, nv), "sigma_v": expand(self.sigma_v, nv)}
        )

    def wrap(self, controller: Controller) -> Controller:
        return MeasurementNoise(controller, self.sigma_q, self.sigma_v, seed=self.noise_seed)


@FAULTS.register("delay")
class DelayParams(FaultParams):
    """:class:`ComputationDelay`."""

    delay: Count = Field(
        0,
        description="computation delay [control samples]: the torque computed at sample k is "
        "applied from sample k + delay (zero before); delay_compensation is made for one",
    )

    def active(self) -> bool:
        return self.delay > 0

    def wrap(self, controller: Controller) -> Controller:
        return ComputationDelay(controller, self.delay)


def with_faults(controller: Controller, faults: Sequence[FaultParams]) -> Controller:
    """``controller`` wrapped in each active fault of ``faults``, the first innermost."""
    for fault in faults:
        if fault.active():
            controller = fault.wrap(controller)
    return controller
