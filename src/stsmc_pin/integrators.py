"""The plant between two control samples: explicit Runge-Kutta schemes, torque held.

Over a control period ``[t0, t1]`` the torque ``tau`` is held (zero-order
hold) and the plant state ``x = [q, v]`` follows ``dq/dt = v``,
``dv/dt = fd(q, v, tau + tau_d(t))``, with ``fd`` the plant's forward
dynamics (ABA) and the disturbance ``tau_d`` evaluated at each stage's time.
An integrator is an object the simulator composes, with ``reset`` and
``period`` like a controller's ``reset`` and ``step``:

- :class:`FixedStepRK`: ``substeps`` equal steps of a tableau per period
  (classic RK4 by default, the package's former plant step);
- :class:`AdaptiveRK`: an embedded pair (Dormand-Prince 5(4) by default)
  whose step size is adapted so that each step's estimated local error is at
  most ``tolerance`` on every ``q`` [rad] and ``v`` [rad/s]; the last step
  of a period is shortened to end on the sample, and the next period starts
  from the step size the controller last proposed.

Both run one implementation of the stages (:func:`_stage`, compiled): a new
Butcher tableau is a new :class:`ButcherTableau` constant, a new way to
choose the steps a new subclass of :class:`RungeKutta`. ``fd`` is called
from Python once per stage; the stage sums, the error norm and the cheap
divergence test are compiled. :attr:`RungeKutta.aba_calls` counts the calls
of ``fd``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from stsmc_pin._jit import jit
from stsmc_pin.disturbance import Disturbance
from stsmc_pin.errors import ParameterError

ForwardDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``a = fd(q, v, tau)`` [rad/s^2]; ``a`` may be a buffer the next call overwrites."""

# Step-size controller of AdaptiveRK: safety factor and bounds of the change per step.
_SAFETY, _GROW_MAX, _SHRINK_MAX = 0.9, 5.0, 0.2
# Shortest step AdaptiveRK takes, relative to the control period; a step this
# short is accepted whatever its error (a discontinuous input cannot stall the run).
_MIN_STEP = 1e-9
#: Most steps :class:`AdaptiveRK` takes in one control period (accepted and
#: rejected); beyond it the period ends unfinished (code 3).
MAX_STEPS_PER_PERIOD = 10_000


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta scheme: ``c``, ``a`` (strictly lower), ``b`` and an error row.

    Attributes:
        name: Short name recorded in a run's meta.
        c: Stage times as fractions of the step, shape (s,).
        a: Stage coefficients, shape (s, s), strictly lower triangular.
        b: Weights of the solution that is propagated, shape (s,).
        e: ``b - b_hat``, the weights of the local error estimate (the
            embedded solution ``b_hat`` one order lower), or None.
        error_order: Order of the embedded solution plus one (the error
            estimate scales as ``dt_step^error_order``); 0 without ``e``.
        fsal: The last stage is evaluated at the new state (first same as
            last): it serves as the next step's first stage within a period.
    """

    name: str
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    e: tuple[float, ...] | None = None
    error_order: int = 0
    fsal: bool = False

    @property
    def stages(self) -> int:
        """Number of stages ``s``."""
        return len(self.c)

    def coefficients(self) -> np.ndarray:
        """Rows 1..s-1 of ``a``, then ``b``: row ``i`` forms the state of stage ``i + 1``, shape (s, s)."""
        s = self.stages
        rows = np.zeros((s, s))
        for i in range(1, s):
            rows[i - 1, : len(self.a[i])] = self.a[i]
        rows[s - 1] = self.b
        return rows


RK4 = ButcherTableau(
    "rk4",
    c=(0.0, 0.5, 0.5, 1.0),
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0),
)
"""The classic fourth-order scheme (no error estimate)."""

BOGACKI_SHAMPINE_32 = ButcherTableau(
    "bs32",
    c=(0.0, 0.5, 0.75, 1.0),
    a=((), (0.5,), (0.0, 0.75), (2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0)),
    b=(2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0, 0.0),
    e=(-5.0 / 72.0, 1.0 / 12.0, 1.0 / 9.0, -1.0 / 8.0),
    error_order=3,
    fsal=True,
)
"""Bogacki-Shampine 3(2): third order, four stages, the fourth first-same-as-last."""

DORMAND_PRINCE_54 = ButcherTableau(
    "dp54",
    c=(0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0),
    a=(
        (),
        (0.2,),
        (3.0 / 40.0, 9.0 / 40.0),
        (44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0),
        (19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0),
        (9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0),
        (35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0),
    ),
    b=(35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0),
    e=(
        71.0 / 57600.0,
        0.0,
        -71.0 / 16695.0,
        71.0 / 1920.0,
        -17253.0 / 339200.0,
        22.0 / 525.0,
        -1.0 / 40.0,
    ),
    error_order=5,
    fsal=True,
)
"""Dormand-Prince 5(4): fifth order, seven stages, the seventh first-same-as-last."""

#: Tableaux by name, for :class:`AdaptiveRK` and :class:`FixedStepRK`.
TABLEAUX = {t.name: t for t in (RK4, BOGACKI_SHAMPINE_32, DORMAND_PRINCE_54)}


# What _stage does after forming the next state (``mode``).
_STORE, _REUSE, _ERROR, _ACCEPT = 0, 1, 2, 3
# What a step's stages return for a non-finite torque (nothing else done).
_BAD_TORQUE = -1.0


@jit
def _stage(
    w: np.ndarray, rows: np.ndarray, i: int, a: np.ndarray, dt_step: float, mode: int, v_max2: float
) -> float:
    """Stage ``i`` of a step of ``dt_step`` [s]: store its derivative, form the next stage's state.

    ``w`` rows: ``0 .. s-1`` the stage derivatives ``k_j = [v_j, a_j]``,
    ``s`` the state ``x``, ``s + 1`` the stage state ``y``; stage 0's state
    is ``x``, the others' ``y``. ``rows`` rows: ``0 .. s-1`` form stage
    ``i + 1``'s state ``y = x + dt_step sum_j rows[i, j] k_j`` (row ``s - 1`` is
    ``b``: after the last stage ``y`` is the new state), row ``s`` the error
    weights ``e``. One call per stage, so that each costs one dispatch.

    Args:
        w: The work rows, shape (s + 2, 2 nv).
        rows: The coefficients, shape (s + 1, s).
        i: The stage.
        a: Its acceleration [rad/s^2] (unused when ``mode`` is ``_REUSE``).
        dt_step: The step [s].
        mode: ``_STORE``; ``_REUSE`` (stage 0 already in ``k_0``); on the
            last stage ``_ERROR`` (also estimate the error) or ``_ACCEPT``
            (also accept: ``x = y``).
        v_max2: Bound of the cheap divergence test on ``v.v`` [rad^2/s^2].

    Returns:
        Stage 0: nan if ``a`` is not finite, else 0. Last stage: with
        ``_ERROR`` the error estimate ``max_m |dt_step sum_j e_j k_jm|`` [rad or
        rad/s] (nan if not finite); with ``_ACCEPT`` 2.0 if the cheap
        divergence test fires on the new state (``v.v > v_max2`` or ``x.x``
        not finite), else 0. Otherwise 0.
    """
    s = rows.shape[1]
    n = w.shape[1]
    out = 0.0
    if mode != _REUSE and _store(w, s, i, a) != 0.0:
        return math.nan
    _form(w, rows, i, dt_step)
    if mode == _ERROR:
        for m in range(n):
            acc = 0.0
            for j in range(s):
                acc += rows[s, j] * w[j, m]
            err = abs(dt_step * acc)
            if not err <= out:  # also takes a nan
                out = err
    elif mode == _ACCEPT:
        out = float(_accept(w, False, v_max2))
    return out


@jit
def _store(w: np.ndarray, s: int, i: int, a: np.ndarray) -> float:
    """Store stage ``i``'s derivative ``k_i = [v_i, a]`` (``v_i`` from its state).

    Returns:
        Stage 0: nan if ``a`` is not finite (the only stage tested: a bad
        torque or state shows there first), else 0. Other stages: 0.
    """
    nv = w.shape[1] // 2
    src = s if i == 0 else s + 1
    for m in range(nv):
        w[i, m] = w[src, nv + m]
        w[i, nv + m] = a[m]
    if i == 0:
        acc = 0.0
        for m in range(nv):
            acc += a[m] * 0.0
        if acc != acc:
            return math.nan
    return 0.0


@jit
def _form(w: np.ndarray, rows: np.ndarray, i: int, dt_step: float) -> None:
    """Form stage ``i + 1``'s state ``y = x + dt_step sum_{j <= i} rows[i, j] k_j``."""
    s = rows.shape[1]
    for m in range(w.shape[1]):
        acc = 0.0
        for j in range(i + 1):
            acc += rows[i, j] * w[j, m]
        w[s + 1, m] = w[s, m] + dt_step * acc


@jit
def _next_stage(w: np.ndarray, rows: np.ndarray, i: int, a: np.ndarray, dt_step: float) -> float:
    """A stage before the last one of a plain step: :func:`_stage` with ``_STORE``, fewer arguments.

    Returns:
        As :func:`_stage`: nan at stage 0 if ``a`` is not finite, else 0.
    """
    if _store(w, rows.shape[1], i, a) != 0.0:
        return math.nan
    _form(w, rows, i, dt_step)
    return 0.0


@jit
def _accept(w: np.ndarray, fsal: bool, v_max2: float) -> int:
    """``x = y``; with ``fsal`` the last stage's derivative becomes stage 0's.

    Returns:
        2 if the cheap divergence test fires on the new state (``v.v >
        v_max2`` or ``x.x`` not finite), else 0.
    """
    s = w.shape[0] - 2
    n = w.shape[1]
    nv = n // 2
    xx, vv = 0.0, 0.0
    for m in range(n):
        y = w[s + 1, m]
        w[s, m] = y
        xx += y * y
        if m >= nv:
            vv += y * y
    if fsal:
        for m in range(n):
            w[0, m] = w[s - 1, m]
    return 0 if (vv <= v_max2 and math.isfinite(xx)) else 2


class RungeKutta:
    """Explicit Runge-Kutta steps of the plant; subclasses choose the steps of a period.

    After :meth:`reset`, :attr:`x` is the plant state ``[q, v]`` that
    :meth:`period` moves in place.

    Args:
        tableau: The scheme.

    Attributes:
        tableau: The scheme.
        x: The plant state ``[q, v]`` [rad, rad/s], shape (2 nv,).
        aba_calls: Calls of the forward dynamics since :meth:`reset`.
        steps: Accepted steps since :meth:`reset`.
    """

    def __init__(self, tableau: ButcherTableau) -> None:
        self.tableau = tableau
        self.x = np.zeros(0)
        self.aba_calls = 0
        self.steps = 0
        s = self._s = tableau.stages
        self._rows = np.zeros((s + 1, s))
        self._rows[:s] = tableau.coefficients()
        if tableau.e is not None:
            self._rows[s] = tableau.e
        # Stages 1 .. s-2 as (i, c_i, new input); a stage at the time of the one
        # before reuses its input.
        c = tableau.c
        self._middle = tuple((i, c[i], c[i] != c[i - 1]) for i in range(1, s - 1))
        self._c_last, self._new_last = c[s - 1], c[s - 1] != c[s - 2]

    def describe(self) -> dict[str, Any]:
        """Plain-data record of the scheme and its step rule."""
        return {"scheme": self.tableau.name}

    def reset(
        self,
        fd: ForwardDynamics,
        x0: np.ndarray,
        disturbance: Disturbance | None = None,
        v_max: float = math.inf,
    ) -> None:
        """Start a run from the state ``x0 = [q, v]``.

        Args:
            fd: The plant's forward dynamics ``a = fd(q, v, tau)``.
            x0: Initial state [rad, rad/s], shape (2 nv,).
            disturbance: Added to the torque at every stage's time; None for none.
            v_max: The cheap divergence test's bound on ``|v|`` [rad/s].
        """
        n = x0.shape[0]
        nv = n // 2
        s = self.tableau.stages
        self._fd = fd
        self._dist = None if disturbance is None or disturbance.is_zero else disturbance
        self._v_max2 = v_max * v_max
        self._w = np.zeros((s + 2, n))
        self.x = self._w[s]
        self.x[:] = x0
        y = self._w[s + 1]
        self._xq, self._xv, self._yq, self._yv = self.x[:nv], self.x[nv:], y[:nv], y[nv:]
        self._u = np.zeros(nv)
        self.aba_calls = 0
        self.steps = 0
        self._stages = self._make_stages()
        self._restart()

    def _restart(self) -> None:
        """Reset what a subclass carries from one period to the next (nothing here)."""

    def _make_stages(self) -> Callable[[float, float, np.ndarray, bool, int], float]:
        """The stages of one step, as a closure over this run's buffers (no attribute look-ups).

        The closure ``stages(t, dt_step, tau, reuse, last)`` runs the stages of
        one step of ``dt_step`` [s] from ``(t, x)`` with the held torque ``tau``
        [N m] and puts the candidate state in ``y``. ``reuse``: stage 0's
        derivative is already in ``k_0`` (first same as last, or a retry of a
        rejected step); ``last``: the last stage's mode, ``_ERROR`` or
        ``_ACCEPT``. It returns as :func:`_stage` for the last stage, or
        ``_BAD_TORQUE`` if ``tau`` is not finite (nothing else done; tested
        only when stage 0's acceleration is not finite, so a finite step pays
        nothing).
        """
        fd, dist, w, rows, v2, stage = (
            self._fd,
            self._dist,
            self._w,
            self._rows,
            self._v_max2,
            _stage,
        )
        xq, xv, yq, yv, u_buf = self._xq, self._xv, self._yq, self._yv, self._u
        middle, c_last, new_last, i_last = self._middle, self._c_last, self._new_last, len(rows) - 2
        add, isfinite, total = np.add, math.isfinite, np.sum

        def stages(t: float, dt_step: float, tau: np.ndarray, reuse: bool, last: int) -> float:
            u = tau
            if reuse:
                stage(w, rows, 0, tau, dt_step, _REUSE, v2)
            else:
                if dist is not None:
                    u = add(tau, dist(t), out=u_buf)
                if stage(w, rows, 0, fd(xq, xv, u), dt_step, _STORE, v2) != 0.0 and not isfinite(
                    float(total(tau))
                ):
                    return _BAD_TORQUE
            for i, c, new in middle:
                if dist is not None and new:
                    u = add(tau, dist(t + c * dt_step), out=u_buf)
                stage(w, rows, i, fd(yq, yv, u), dt_step, _STORE, v2)
            if dist is not None and new_last:
                u = add(tau, dist(t + c_last * dt_step), out=u_buf)
            return stage(w, rows, i_last, fd(yq, yv, u), dt_step, last, v2)

        return stages

    def period(self, t0: float, t1: float, tau: np.ndarray) -> int:
        """Advance :attr:`x` from ``t0`` to ``t1`` [s] with ``tau`` [N m] held.

        Returns:
            0; 1 if ``tau`` is not finite (``x`` untouched); 2 if the cheap
            divergence test fires on the new state (``v.v > v_max^2`` or
            ``x.x`` not finite; the caller decides with the exact test).
        """
        raise NotImplementedError


class FixedStepRK(RungeKutta):
    """``substeps`` equal steps per control period.

    Args:
        substeps: Steps per period (step ``(t1 - t0) / substeps``).
        tableau: The scheme; default classic RK4.

    Raises:
        ParameterError: ``substeps`` is not an integer >= 1.
    """

    def __init__(self, substeps: int = 1, tableau: ButcherTableau = RK4) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise ParameterError(f"substeps: expected an integer >= 1, got {substeps!r}")
        super().__init__(tableau)
        self.substeps = int(substeps)

    def describe(self) -> dict[str, Any]:
        """Plain-data record: the scheme and ``substeps``."""
        return {"scheme": self.tableau.name, "substeps": self.substeps}

    def _restart(self) -> None:
        """Choose the period step: one plain step when it takes one and no disturbance acts."""
        self._period = (
            self._single_step()
            if self.substeps == 1 and self._dist is None
            else self._substep_period
        )

    def period(self, t0: float, t1: float, tau: np.ndarray) -> int:
        """As :meth:`RungeKutta.period`: ``substeps`` steps of ``(t1 - t0) / substeps``."""
        return self._period(t0, t1, tau)

    def _single_step(self) -> Callable[[float, float, np.ndarray], int]:
        """The period as one step with the stages inline (the simulator's default plant).

        The same calls as :meth:`_substep_period` with one step and no disturbance,
        without its loop and tests: this runs once per sample.
        """
        fd, w, rows, v2 = self._fd, self._w, self._rows, self._v_max2
        stage, next_stage = _stage, _next_stage
        xq, xv, yq, yv = self._xq, self._xv, self._yq, self._yv
        middle, i_last, s = tuple(m[0] for m in self._middle), len(rows) - 2, self._s
        isfinite, total = math.isfinite, np.sum

        def period(t0: float, t1: float, tau: np.ndarray) -> int:
            dt_step = t1 - t0
            if next_stage(w, rows, 0, fd(xq, xv, tau), dt_step) != 0.0 and not isfinite(
                float(total(tau))
            ):
                self.aba_calls += 1
                return 1
            for i in middle:
                next_stage(w, rows, i, fd(yq, yv, tau), dt_step)
            self.steps += 1
            self.aba_calls += s
            return int(stage(w, rows, i_last, fd(yq, yv, tau), dt_step, _ACCEPT, v2))

        return period

    def _substep_period(self, t0: float, t1: float, tau: np.ndarray) -> int:
        """``substeps`` steps through the general stages (a disturbance at each stage's time)."""
        n, stages = self.substeps, self._stages
        dt_step = (t1 - t0) / n
        code = 0.0
        for j in range(n):
            code = stages(t0 + j * dt_step, dt_step, tau, False, _ACCEPT)
            if code == _BAD_TORQUE:
                self.aba_calls += 1
                return 1
        self.steps += n
        self.aba_calls += n * self._s
        return int(code)


class AdaptiveRK(RungeKutta):
    """Steps adapted so that each step's estimated local error is at most ``tolerance``.

    The error of a step is the largest ``|x - x_hat|`` over the state's
    entries (``q`` in rad, ``v`` in rad/s), ``x_hat`` the embedded solution;
    the propagated solution is the higher-order one. A rejected step is
    retried shorter; an accepted one proposes the next step
    ``dt_step 0.9 err^(-1/error_order)`` (at most 5x longer). Periods end exactly
    on the samples: the step that would pass the sample is shortened, and the
    next period starts from the step proposed before that.

    A period that needs more than ``max_steps`` attempts (a tolerance the
    arithmetic cannot meet, a plant too stiff for it) stops there: ``x`` is
    the state reached at :attr:`t_reached`, and :meth:`period` returns 3.

    Args:
        tolerance: Local error bound per step [rad and rad/s], > 0.
        tableau: An embedded pair; default Dormand-Prince 5(4).
        max_steps: Most steps tried in one period (accepted or rejected), >= 1.

    Raises:
        ParameterError: ``tolerance`` not a finite number > 0, a tableau
            without an error estimate, or ``max_steps`` not an integer >= 1.
    """

    def __init__(
        self,
        tolerance: float,
        tableau: ButcherTableau = DORMAND_PRINCE_54,
        max_steps: int = MAX_STEPS_PER_PERIOD,
    ) -> None:
        if isinstance(tolerance, bool) or not (
            isinstance(tolerance, float | int) and math.isfinite(tolerance) and tolerance > 0
        ):
            raise ParameterError(
                f"plant_tolerance: expected a finite number > 0 [rad and rad/s], got {tolerance!r}"
            )
        if tableau.e is None:
            raise ParameterError(
                f"tableau: '{tableau.name}' has no error estimate (an embedded pair is needed)"
            )
        if (
            isinstance(max_steps, bool)
            or not isinstance(max_steps, int | np.integer)
            or max_steps < 1
        ):
            raise ParameterError(f"max_steps: expected an integer >= 1, got {max_steps!r}")
        super().__init__(tableau)
        self.tolerance = float(tolerance)
        self.max_steps = int(max_steps)
        #: Where the last period stopped [s] (its end, unless it returned 3).
        self.t_reached = 0.0
        self._exponent = -1.0 / tableau.error_order
        self._dt_next = math.inf

    def describe(self) -> dict[str, Any]:
        """Plain-data record: the scheme and the tolerance."""
        return {"scheme": self.tableau.name, "tolerance": self.tolerance}

    def _restart(self) -> None:
        self._dt_next = math.inf  # the first period tries one step

    def period(self, t0: float, t1: float, tau: np.ndarray) -> int:
        """As :meth:`RungeKutta.period`: steps adapted to the tolerance, the last ending at ``t1``.

        Returns:
            As :meth:`RungeKutta.period`, or 3 when :attr:`max_steps` steps
            did not reach ``t1`` (``x`` is the state at :attr:`t_reached`).
        """
        span = t1 - t0
        dt_min, tol, fsal = _MIN_STEP * span, self.tolerance, self.tableau.fsal
        expo = self._exponent
        stages, s, calls = self._stages, self._s, 0
        t, dt_next = t0, min(self._dt_next, span)
        reuse = False  # a new torque: stage 0 is evaluated afresh
        code, tries = 0, 0
        while True:
            if tries == self.max_steps:
                self.t_reached, self._dt_next = t, dt_next
                self.aba_calls += calls
                return 3
            tries += 1
            proposed = dt_next
            remaining = t1 - t
            last = dt_next >= remaining * (1.0 - 1e-12)
            dt_step = remaining if last else dt_next
            err = stages(t, dt_step, tau, reuse, _ERROR)
            calls += s - 1 if reuse else s
            if err == _BAD_TORQUE:
                self.aba_calls += 1
                return 1
            err /= tol
            if err <= 1.0 or dt_step <= dt_min or err != err:  # a nan state is the caller's to see
                code = _accept(self._w, fsal, self._v_max2)
                self.steps += 1
                grow = _GROW_MAX if err == 0.0 else min(_GROW_MAX, _SAFETY * err**expo)
                dt_next = max(dt_step * grow, dt_min) if grow == grow else dt_step
                if last:
                    # Shortened to end on the sample: keep the longer proposal.
                    if dt_step < proposed:
                        dt_next = max(dt_next, proposed)
                    break
                t += dt_step
                reuse = fsal
            else:
                dt_next = max(dt_step * max(_SHRINK_MAX, _SAFETY * err**expo), dt_min)
                reuse = True
        self._dt_next = dt_next
        self.t_reached = t1
        self.aba_calls += calls
        return code
