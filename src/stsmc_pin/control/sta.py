"""One sample of the super-twisting algorithm (STA), element-wise over joints.

Continuous time, per joint, for the sliding dynamics ``ds/dt = u + delta``:

    u = -k1 sig(s)^(1/2) + w,    dw/dt = -k2 sign(s)

Sampled with period ``h`` (the torque, hence ``u``, held in between):

* ``"explicit"`` (forward Euler): ``u_k = -k1 sig(s_k)^(1/2) + w_k``,
  ``w_(k+1) = w_k - h k2 sign(s_k)``. Chatters with ``|s| ~ (h k1 / 2)^2``.
* ``"implicit"`` (backward Euler, Brogliato, Polyakov & Efimov, IEEE TAC
  2020): with ``z = s_k + h w_k`` find ``s+`` and ``sigma`` in ``Sign(s+)``
  with ``s+ + h k1 sig(s+)^(1/2) + h^2 k2 sigma = z``; then
  ``w_(k+1) = w_k - h k2 sigma`` and ``u_k = -k1 sig(s+)^(1/2) + w_(k+1)``,
  so that ``s+ = s_k + h u_k``. For ``|z| <= h^2 k2``: ``s+ = 0``,
  ``sigma = z / (h^2 k2)``; else ``s+ = sign(z) x^2``, ``sigma = sign(z)``
  with ``x`` the positive root of ``x^2 + h k1 x + h^2 k2 - |z| = 0``,
  written without cancellation as
  ``x = 2 (|z| - h^2 k2) / (h k1 + sqrt(h^2 k1^2 + 4 (|z| - h^2 k2)))``.
* ``"implicit-dc"``: the implicit step with the disturbance ``d`` measured
  over the last sample added to the prediction, ``z = s_k + h (w_k + d)``
  (the controller computes ``d``), so ``s+ = s_k + h (u_k + d)``.

:func:`explicit_sta` and :func:`implicit_sta` are the step of one joint,
compiled; :func:`explicit_sta_step` and :func:`implicit_sta_step` apply them
over arrays, for use and tests in isolation. In the controllers' compiled
step a discretization is a step object, a record whose type is the scheme
(:class:`ExplicitStep`, :class:`ImplicitStep`, :class:`ImplicitDcStep`, each
holding its period ``h``): :func:`sta_update` runs the scheme of its type,
and :func:`uses_disturbance` says whether the controller must measure ``d``
for it. A new scheme is a new record type with those two functions
registered for it, and a :class:`Discretization` in :data:`SCHEMES`.

Units follow those of ``s``; below, those of the terminal surface (``s`` in
[rad/s]): ``w`` and ``u`` in [rad/s^2], ``k1`` in [(rad/s)^(1/2)/s], ``k2``
in [rad/s^3]. With the non-singular surface (``s`` in [rad]), ``w`` and ``u``
are in [rad/s], ``k1`` in [rad^(1/2)/s] and ``k2`` in [rad/s^2]. On prismatic
joints, m instead of rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from stsmc_pin._jit import fmax, jit, kind_function, sign
from stsmc_pin.registry import Registry

_TINY = float(np.finfo(float).tiny)


@jit
def explicit_sta(s: float, w: float, h: float, k1: float, k2: float) -> tuple[float, float]:
    """Forward-Euler STA step of one joint.

    Args:
        s: Sliding variable at the sample [rad/s].
        w: Integral state at the sample [rad/s^2].
        h: Sample period [s].
        k1: First gain [(rad/s)^(1/2)/s].
        k2: Second gain [rad/s^3].

    Returns:
        ``(u, w_next)``: the sliding rate to apply over the sample and the
        integral state at the next sample [rad/s^2].
    """
    u = w - k1 * math.copysign(math.sqrt(abs(s)), s)  # u uses w_k, before w is advanced
    return u, w - sign(s) * k2 * h


@jit
def implicit_sta(
    s: float, w: float, h: float, k1: float, k2: float, d: float
) -> tuple[float, float, float, float]:
    """Backward-Euler STA step of one joint (``d != 0``: the ``"implicit-dc"`` variant).

    Args:
        s: Sliding variable at the sample (or its delay-compensated
            prediction) [rad/s].
        w: Integral state at the sample [rad/s^2].
        h: Sample period [s].
        k1: First gain, >= 0 [(rad/s)^(1/2)/s].
        k2: Second gain, >= 0 [rad/s^3].
        d: Disturbance rate measured over the last sample [rad/s^2] (0 for
            ``"implicit"``).

    Returns:
        ``(s_next, u, w_next, sigma)``: the predicted ``s+`` [rad/s], the
        sliding rate to apply [rad/s^2], the next integral state [rad/s^2]
        and the selection of ``Sign(s+)`` used, in [-1, 1].
    """
    z = (w + d) * h + s
    hk2 = k2 * h
    thr = fmax(hk2 * h, _TINY)  # h^2 k2, so that z / max(thr, |z|) below is never 0 / 0
    az = abs(z)
    dd = fmax(az - thr, 0.0)  # zero in the inner region, so x = 0 there
    # x = 2 dd / (h k1 + sqrt(h^2 k1^2 + 4 dd)) = dd / (c + sqrt(c^2 + dd)), c = h k1 / 2.
    c = k1 * (0.5 * h)
    x = dd / fmax(math.sqrt(c * c + dd) + c, _TINY)  # c = 0 and dd = 0 together
    sx = math.copysign(x, z)  # sig(s+)^(1/2)
    sigma = z / fmax(thr, az)  # z / (h^2 k2) inside, sign(z) outside
    w_next = w - hk2 * sigma
    return sx * x, w_next - k1 * sx, w_next, sigma


@jit
def _explicit_many(
    s: np.ndarray, w: np.ndarray, h: np.ndarray, k1: np.ndarray, k2: np.ndarray, out: np.ndarray
) -> None:
    for i in range(s.size):
        out[0, i], out[1, i] = explicit_sta(s[i], w[i], h[i], k1[i], k2[i])


@jit
def _implicit_many(
    s: np.ndarray,
    w: np.ndarray,
    h: np.ndarray,
    k1: np.ndarray,
    k2: np.ndarray,
    d: np.ndarray,
    out: np.ndarray,
) -> None:
    for i in range(s.size):
        out[0, i], out[1, i], out[2, i], out[3, i] = implicit_sta(
            s[i], w[i], h[i], k1[i], k2[i], d[i]
        )


def _flat(*arrays: object) -> tuple[tuple[int, ...], list[np.ndarray]]:
    b = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrays))
    return b[0].shape, [np.array(x).ravel() for x in b]  # copies: broadcasts are read-only


def explicit_sta_step(
    s: np.ndarray, w: np.ndarray, h: float | np.ndarray, k1: np.ndarray, k2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Forward-Euler STA step over arrays (:func:`explicit_sta` element-wise).

    Returns:
        ``(u, w_next)``, of the broadcast shape of the arguments.
    """
    shape, (s, w, h, k1, k2) = _flat(s, w, h, k1, k2)
    out = np.zeros((2, s.size))
    _explicit_many(s, w, h, k1, k2, out)
    return out[0].reshape(shape), out[1].reshape(shape)


def implicit_sta_step(
    s: np.ndarray,
    w: np.ndarray,
    h: float | np.ndarray,
    k1: np.ndarray,
    k2: np.ndarray,
    d: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Backward-Euler STA step over arrays (:func:`implicit_sta` element-wise).

    Returns:
        ``(s_next, u, w_next, sigma)``, of the broadcast shape of the
        arguments: the predicted ``s+``, the sliding rate to apply, the next
        integral state and the selection of ``Sign(s+)``.
    """
    shape, (s, w, h, k1, k2, dist) = _flat(s, w, h, k1, k2, 0.0 if d is None else d)
    out = np.zeros((4, s.size))
    _implicit_many(s, w, h, k1, k2, dist, out)
    s_next, u, w_next, sigma = (row.reshape(shape) for row in out)
    return s_next, u, w_next, sigma


class ExplicitStep(NamedTuple):
    """The ``"explicit"`` (forward-Euler) STA step of period ``h`` [s]."""

    h: float


class ImplicitStep(NamedTuple):
    """The ``"implicit"`` (backward-Euler) STA step of period ``h`` [s]."""

    h: float


class ImplicitDcStep(NamedTuple):
    """The ``"implicit-dc"`` STA step of period ``h`` [s]: implicit, plus the measured ``d``."""

    h: float


StaStep = ExplicitStep | ImplicitStep | ImplicitDcStep
"""The STA discretizations' step objects."""


@dataclass(frozen=True)
class Discretization:
    """An STA discretization: its name and its step object's type.

    Attributes:
        name: Its ``discretization`` value.
        summary: What it does, one line.
        step: The type of its step object (``step(h)``), for which
            :func:`sta_update` and :func:`uses_disturbance` are registered.
    """

    name: str
    summary: str
    step: type[StaStep]


SCHEMES: Registry[Discretization] = Registry("discretization")
"""STA discretizations, by name."""
for _scheme in (
    Discretization("explicit", "forward Euler (the paper's eq. 19 sampled)", ExplicitStep),
    Discretization(
        "implicit", "backward Euler, set-valued Sign (no chattering from the step)", ImplicitStep
    ),
    Discretization(
        "implicit-dc", "implicit, compensating the measured disturbance", ImplicitDcStep
    ),
):
    SCHEMES.add(_scheme.name, _scheme)


def __getattr__(name: str) -> object:
    """``DISCRETIZATIONS``: the names in :data:`SCHEMES` when asked (plugins' included)."""
    if name == "DISCRETIZATIONS":
        return SCHEMES.names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def sta_step(discretization: str, h: float) -> StaStep:
    """The step object of the discretization named ``discretization``, period ``h`` [s]."""
    return SCHEMES.get(discretization).step(h)


@kind_function
def sta_update(
    scheme: StaStep, s: float, w: float, k1: float, k2: float, d: float
) -> tuple[float, float]:
    """One joint's STA step by the scheme's kind.

    Args:
        scheme: The step object (its type is the discretization; ``scheme.h``
            the period [s]).
        s: Sliding variable where the step starts [rad/s].
        w: Integral state at the sample [rad/s^2].
        k1: First gain [(rad/s)^(1/2)/s].
        k2: Second gain [rad/s^3].
        d: Disturbance rate measured over the last sample [rad/s^2] (0 unless
            :func:`uses_disturbance` is true for the scheme).

    Returns:
        ``(u, w_next)``: the sliding rate to apply over the sample and the
        integral state at the next sample [rad/s^2].
    """
    raise NotImplementedError  # the function registered for the record's type runs instead


@kind_function
def uses_disturbance(scheme: StaStep) -> bool:
    """Whether the scheme's step takes the disturbance ``d`` measured over the last sample."""
    raise NotImplementedError  # the function registered for the record's type runs instead


@sta_update.register(ExplicitStep)
@jit
def _explicit_update(
    scheme: ExplicitStep, s: float, w: float, k1: float, k2: float, d: float
) -> tuple[float, float]:
    return explicit_sta(s, w, scheme.h, k1, k2)


@sta_update.register(ImplicitStep)
@jit
def _implicit_update(
    scheme: ImplicitStep, s: float, w: float, k1: float, k2: float, d: float
) -> tuple[float, float]:
    _, u, w_next, _ = implicit_sta(s, w, scheme.h, k1, k2, 0.0)
    return u, w_next


@sta_update.register(ImplicitDcStep)
@jit
def _implicit_dc_update(
    scheme: ImplicitDcStep, s: float, w: float, k1: float, k2: float, d: float
) -> tuple[float, float]:
    _, u, w_next, _ = implicit_sta(s, w, scheme.h, k1, k2, d)
    return u, w_next


@uses_disturbance.register(ExplicitStep)
@uses_disturbance.register(ImplicitStep)
@jit
def _without_disturbance(scheme: ExplicitStep | ImplicitStep) -> bool:
    return False


@uses_disturbance.register(ImplicitDcStep)
@jit
def _with_disturbance(scheme: ImplicitDcStep) -> bool:
    return True
