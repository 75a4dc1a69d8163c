"""Actuator limits inside the controller: the torque box and the conditioning of the STA.

The controller knows ``tau_max`` per joint and returns a torque in
``[-tau_max, tau_max]``. In acceleration units (the units of the sliding
loop ``ds/dt = u``) the feasible set of the STA output is

    U = { u : |M0 (a_ref + a_eq + B u) + nle0| <= tau_max }   (B = diag(b_in)),

a polytope that moves with ``q``, ``v`` and the reference. Each sample:

1. the law computes its unconstrained ``u`` and torque ``tau`` as without limits;
2. if no ``|tau_j|`` exceeds ``tau_max_j`` nothing else happens (the torque is
   bit-identical to the law without limits);
3. else the commanded acceleration is scaled, ``a_sat = lam a`` with the
   largest ``lam`` in [0, 1] whose torque ``M0 a_sat + nle0`` is in the box
   (:func:`scale_into_limits`): the arm keeps the direction of its request,
   and each joint gets ``u_sat_j = u_j + (a_sat_j - a_j) / b_in_j``, a point
   of ``U``;
4. conditioning: the STA integral of every joint, instead of its own step,
   moves from its value before the sample toward ``u_sat`` by at most its
   usual step ``h k2``. This integrates the sign of the *realizable* sliding
   variable, the ``s`` at which the law would have asked for ``u_sat``, as the
   conditioned super-twisting algorithm of Seeber & Reichhartinger (2020) and
   its implicit discretization by Seeber & Andritsch (Automatica 173, 2025)
   do; the rate recorded as applied is ``u_sat``;
5. the gain schedule of every joint is held at the next sample: the gains
   keep their values and the ramp clock does not advance
   (the schedule's time is the controller's elapsed time minus ``h`` per held
   sample).

docs/theory.md ("Actuator limits") states what this guarantees.

:func:`torque_limits` validates ``tau_max``; the compiled helpers are called
from the controllers' compiled steps (control/bfsta.py, baselines.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from stsmc_pin._jit import jit
from stsmc_pin.control._validate import per_joint
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import joint_array
from stsmc_pin.robot import RobotModel

TorqueLimit = str | float | Sequence[float] | np.ndarray | None
"""What ``tau_max`` accepts: None (no limit), ``"urdf"`` or one bound [N m] or one per joint."""


def torque_limits(value: TorqueLimit, robot: RobotModel, key: str = "tau_max") -> np.ndarray:
    """The per-joint torque bound [N m or N], ``inf`` where a joint has none.

    Args:
        value: None (no limit: all ``inf``), ``"urdf"`` (``robot.effort_limit``),
            one bound for every joint, or one per joint (finite, > 0).
        robot: The controller's model (its ``nv`` and URDF effort limits).
        key: The parameter's name in error messages (e.g.
            ``"simulation.torque_limit"``).

    Raises:
        ParameterError: Naming ``key``: an unknown string, a value that is not
            numeric, not of size 1 or ``nv``, not finite or not > 0 (for
            ``"urdf"``: a URDF whose effort limits are not all finite and > 0).
    """
    nv = robot.nv
    if value is None:
        return np.full(nv, np.inf)
    if isinstance(value, str):
        if value != "urdf":
            raise ParameterError(
                f"{key}: '{value}' not accepted; give None, 'urdf' or {nv} values > 0 [N m]"
            )
        limit = robot.effort_limit
        if limit.shape != (nv,) or not np.all((limit > 0.0) & np.isfinite(limit)):
            raise ParameterError(
                f"{key}: the URDF effort limits must all be > 0 [N m] to be used, got "
                f"{limit.tolist()}; give {nv} values instead"
            )
        return limit
    return joint_array(per_joint(value, key, lambda x: x > 0, "> 0 [N m]"), nv, key)


@jit
def exceeds(tau: np.ndarray, tau_max: np.ndarray) -> bool:
    """Whether some ``|tau_j| > tau_max_j`` (never for nan)."""
    for j in range(tau.shape[0]):  # noqa: SIM110 (a loop Numba compiles)
        if abs(tau[j]) > tau_max[j]:
            return True
    return False


@jit
def clip_torque(tau: np.ndarray, tau_max: np.ndarray, clipped: np.ndarray) -> bool:
    """Clip ``tau`` [N m] in place to ``[-tau_max, tau_max]``; ``clipped[j]``: joint j was.

    Nothing is written when no joint exceeds its bound (nan passes through
    unclipped, for the caller's divergence test).

    Returns:
        Whether any joint was clipped.
    """
    n = tau.shape[0]
    anyclip = False
    for j in range(n):
        if abs(tau[j]) > tau_max[j]:
            anyclip = True
    if not anyclip:
        for j in range(n):
            clipped[j] = False
        return False
    for j in range(n):
        if abs(tau[j]) > tau_max[j]:
            tau[j] = math.copysign(tau_max[j], tau[j])
            clipped[j] = True
        else:
            clipped[j] = False
    return True


@jit
def solve_spd(M: np.ndarray, b: np.ndarray, x: np.ndarray, L: np.ndarray) -> None:
    """Solve ``M x = b`` for a symmetric positive definite ``M`` (upper triangle read).

    Cholesky ``M = L L^T`` into the (n, n) work array ``L``, then two
    triangular solves; ``x`` may be ``b``.
    """
    n = b.shape[0]
    for i in range(n):
        for j in range(i + 1):
            acc = M[j, i]  # upper triangle: M[j, i] with j <= i
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(acc) if acc > 0.0 else math.nan
            else:
                L[i, j] = acc / L[j, j]
    for i in range(n):  # L y = b
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * x[k]
        x[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        acc = x[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]


@jit
def scale_into_limits(
    M: np.ndarray,
    nle: np.ndarray,
    a: np.ndarray,
    tau: np.ndarray,
    tau_max: np.ndarray,
    at_bound: np.ndarray,
    W: np.ndarray,
) -> float:
    """The feasible torque on the segment from holding still to the request.

    ``tau(lam) = M (lam a) + nle = nle + lam (tau - nle)`` for the largest
    ``lam`` in [0, 1] with ``|tau(lam)| <= tau_max``: every joint's
    acceleration is scaled by the same ``lam``, so the arm keeps the
    direction of its request (no coupled joint is thrown by another's clip).
    When no ``lam`` in [0, 1] is feasible (some ``|nle_j| > tau_max_j``: the
    arm cannot hold itself, and no point of the segment is in the box), the
    torque at ``lam = 0`` is clipped and ``a`` is what it gives,
    ``M^-1 (tau - nle)``.

    Args:
        M: Model inertia [kg m^2] (upper triangle read).
        nle: Model ``C v + G`` [N m].
        a: Requested accelerations [rad/s^2]; on return the achieved ones.
        tau: The requested torque ``M a + nle`` [N m]; on return the feasible one.
        tau_max: Bounds [N m].
        at_bound: On return, the joints whose torque sits at its bound.
        W: (nv, nv) work array (used only when the arm cannot hold itself).

    Returns:
        ``lam`` (0 when no point of the segment is in the box).
    """
    n = a.shape[0]
    # Each joint's torque is in its box on an interval of lam; lam is the
    # largest point of [0, 1] in all of them. When nle_j is outside the box
    # that interval does not hold 0, and may hold no point of [0, 1].
    low, lam = 0.0, 1.0
    for j in range(n):
        d = tau[j] - nle[j]
        if d == 0.0:
            if abs(nle[j]) > tau_max[j]:
                lam = -1.0  # this joint's torque cannot move into the box
            continue
        lo = (-tau_max[j] - nle[j]) / d
        hi = (tau_max[j] - nle[j]) / d
        if d < 0.0:
            lo, hi = hi, lo
        low, lam = max(low, lo), min(lam, hi)
    if lam >= low:
        for j in range(n):
            t_j = (tau[j] - nle[j]) * lam + nle[j]
            at_bound[j] = abs(t_j) >= tau_max[j] * (1.0 - 1e-12)  # the binding joints
            tau[j] = math.copysign(tau_max[j], t_j) if at_bound[j] else t_j  # exact bound
            a[j] = a[j] * lam
        return lam
    for j in range(n):
        at_bound[j] = abs(nle[j]) >= tau_max[j]
        tau[j] = math.copysign(tau_max[j], nle[j]) if at_bound[j] else nle[j]
        a[j] = tau[j] - nle[j]
    solve_spd(M, a, a, W)
    return 0.0


@jit
def condition(w: float, u_sat: float, step: float) -> float:
    """The conditioned STA integral after a limited sample [unit of s / s].

    Args:
        w: The integral before the sample.
        u_sat: The rate the limited torque gives.
        step: The integral's largest step, ``h k2``.

    Returns:
        ``w`` moved toward ``u_sat`` by at most ``step``: the STA integrates
        the sign of the realizable sliding variable (the ``s`` at which the
        law would have asked for ``u_sat``, whose sign is that of
        ``w - u_sat``), without overshooting it.
    """
    d = u_sat - w
    return w + (d if abs(d) <= step else math.copysign(step, d))
