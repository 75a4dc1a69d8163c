"""Sliding surfaces and the acceleration that makes ``ds/dt = u``.

Every surface here is a per-joint function ``s = phi(e, de)`` of the tracking
error ``e = q - q_d`` and its rate ``de = v - v_d``. With ``a`` the commanded
acceleration, ``dde = a - a_d``, and the surface turns a requested sliding
rate ``u`` into

    a = a_d + a_eq(e, de) + b_in(e, de) * u

such that ``ds/dt = u`` on the nominal model. The controller then computes
``tau = M0(q) a + nle0(q, v)``. Two surfaces are offered:

* :class:`TerminalSurface` (the paper's, eq. 15-17), ``s`` in [rad/s];
* :class:`NonsingularSurface` (Feng, Yu & Man, Automatica 2002), ``s`` in
  [rad]: its gains are in other units than the terminal surface's.

``sig(x)^a = |x|^a sign(x)`` is always computed from ``|x|`` and the sign, so a
negative ``x`` never meets a fractional power.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from stsmc_pin.control._validate import (
    PerJoint,
    PerJointLike,
    as_plain,
    check_keys,
    joint_array,
    per_joint,
)
from stsmc_pin.errors import ParameterError

SURFACES = ("terminal", "nonsingular")
"""Names of the surfaces, as used by :func:`surface_params_from_dict`."""


@dataclass(frozen=True)
class TerminalSurfaceParams:
    """Terminal surface ``s = de + beta sig(e)^alpha``.

    Attributes:
        beta: Surface slope per joint, > 0 [(rad/s) / rad^alpha].
        alpha: Exponent per joint, 0 < alpha <= 1 (1 gives the linear surface).
        e_min: Floor of ``|e|`` in the term ``|e|^(alpha - 1) de``, > 0 [rad].

    Raises:
        ParameterError: A value that is a bool, not a real number or a 1-D
            list of reals, an empty list, non-finite, or out of its range
            (``beta`` <= 0, ``alpha`` outside (0, 1], ``e_min`` <= 0).
    """

    beta: PerJoint
    alpha: PerJoint = 0.9
    e_min: PerJoint = 1e-6

    def __init__(
        self, beta: PerJointLike, alpha: PerJointLike = 0.9, e_min: PerJointLike = 1e-6
    ) -> None:
        object.__setattr__(self, "beta", per_joint(beta, "beta", lambda x: x > 0, "> 0"))
        object.__setattr__(
            self, "alpha", per_joint(alpha, "alpha", lambda x: (x > 0) & (x <= 1), "in (0, 1]")
        )
        object.__setattr__(self, "e_min", per_joint(e_min, "e_min", lambda x: x > 0, "> 0"))

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form, accepted back by :func:`surface_params_from_dict`."""
        return {
            "surface": "terminal",
            "beta": as_plain(self.beta),
            "alpha": as_plain(self.alpha),
            "e_min": as_plain(self.e_min),
        }


@dataclass(frozen=True)
class NonsingularSurfaceParams:
    """Non-singular terminal surface ``s = e + (1 / beta) sig(de)^gamma``.

    Feng, Yu & Man write ``gamma = p / q`` with odd p > q; any real
    1 < gamma < 2 is accepted here since ``sig`` handles the sign.

    Attributes:
        beta: Surface weight per joint, > 0 [(rad/s)^gamma / rad].
        gamma: Exponent per joint, 1 < gamma < 2.
        de_min: Floor of ``|de|`` in the input gain ``|de|^(1 - gamma)``, > 0
            [rad/s].

    Raises:
        ParameterError: A value that is a bool, not a real number or a 1-D
            list of reals, an empty list, non-finite, or out of its range
            (``beta`` <= 0, ``gamma`` outside (1, 2), ``de_min`` <= 0).
    """

    beta: PerJoint
    gamma: PerJoint = 5.0 / 3.0
    de_min: PerJoint = 1e-3

    def __init__(
        self, beta: PerJointLike, gamma: PerJointLike = 5.0 / 3.0, de_min: PerJointLike = 1e-3
    ) -> None:
        object.__setattr__(self, "beta", per_joint(beta, "beta", lambda x: x > 0, "> 0"))
        object.__setattr__(
            self, "gamma", per_joint(gamma, "gamma", lambda x: (x > 1) & (x < 2), "in (1, 2)")
        )
        object.__setattr__(self, "de_min", per_joint(de_min, "de_min", lambda x: x > 0, "> 0"))

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form, accepted back by :func:`surface_params_from_dict`."""
        return {
            "surface": "nonsingular",
            "beta": as_plain(self.beta),
            "gamma": as_plain(self.gamma),
            "de_min": as_plain(self.de_min),
        }


SurfaceParams = TerminalSurfaceParams | NonsingularSurfaceParams


def surface_params_from_dict(data: dict[str, object]) -> SurfaceParams:
    """Build surface parameters from a dict such as ``to_dict()`` returns.

    The key ``"surface"`` (default ``"terminal"``) selects the surface; the
    other keys are the fields of the matching parameter record.

    Raises:
        ParameterError: Unknown surface, unknown key or invalid value.
    """
    fields = dict(data)
    kind = fields.pop("surface", "terminal")
    if kind == "terminal":
        check_keys(fields, ("beta", "alpha", "e_min"), "terminal surface")
        return TerminalSurfaceParams(**fields)  # type: ignore[arg-type]
    if kind == "nonsingular":
        check_keys(fields, ("beta", "gamma", "de_min"), "nonsingular surface")
        return NonsingularSurfaceParams(**fields)  # type: ignore[arg-type]
    raise ParameterError(f"surface: expected one of {', '.join(SURFACES)}; got {kind!r}")


class Surface(Protocol):
    """A sliding surface evaluated in place, for one robot's joints.

    Attributes:
        s: Sliding variable of the last :meth:`update`, shape (nv,):
            [rad/s] for the terminal surface, [rad] for the non-singular one
            (m instead of rad on prismatic joints).
    """

    s: np.ndarray

    def update(self, e: np.ndarray, de: np.ndarray) -> None:
        """Evaluate ``s`` (and the terms :meth:`command` needs) at ``(e, de)``."""

    def command(self, a_d: np.ndarray, u: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Write into ``out`` the acceleration that gives ``ds/dt = u`` [rad/s^2]."""
        ...


class TerminalSurface:
    """The terminal surface of the paper, with the ``e_min`` guard.

    ``s = de + beta sig(e)^alpha``, hence
    ``ds/dt = dde + beta alpha |e|^(alpha - 1) de`` and

        a = a_d - beta alpha max(|e|, e_min)^(alpha - 1) de + u.

    ``ds/dt = u`` holds exactly while ``|e| >= e_min``; the floor keeps the
    term finite when ``e`` crosses zero with ``de != 0`` (``0^(alpha - 1)`` is
    infinite). ``s`` itself uses the exact ``sig(e)^alpha``.

    Args:
        params: Surface parameters.
        nv: Number of joints.

    Attributes:
        s: Sliding variable [rad/s], shape (nv,).
        a_eq: Equivalent acceleration ``-beta alpha |e|^(alpha-1) de`` [rad/s^2].

    Raises:
        ParameterError: ``beta``, ``alpha`` or ``e_min`` given as a list whose
            length is not ``nv``.
    """

    def __init__(self, params: TerminalSurfaceParams, nv: int) -> None:
        self.params = params
        self.beta = joint_array(params.beta, nv, "beta")
        self.alpha = joint_array(params.alpha, nv, "alpha")
        self.e_min = joint_array(params.e_min, nv, "e_min")
        self._alpha_m1 = self.alpha - 1.0
        self._neg_beta_alpha = -self.beta * self.alpha
        self.s = np.zeros(nv)
        self.a_eq = np.zeros(nv)
        self._abs = np.zeros(nv)
        self._tmp = np.zeros(nv)

    def update(self, e: np.ndarray, de: np.ndarray) -> None:
        """Evaluate ``s`` and ``a_eq`` at ``(e [rad], de [rad/s])``."""
        ae, tmp = self._abs, self._tmp
        np.abs(e, out=ae)
        np.power(ae, self.alpha, out=tmp)
        np.copysign(tmp, e, out=tmp)  # sig(e)^alpha
        np.multiply(self.beta, tmp, out=self.s)
        self.s += de
        np.maximum(ae, self.e_min, out=ae)
        np.power(ae, self._alpha_m1, out=ae)
        np.multiply(ae, de, out=self.a_eq)
        self.a_eq *= self._neg_beta_alpha

    def command(self, a_d: np.ndarray, u: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out = a_d + a_eq + u`` [rad/s^2]; ``u`` in [rad/s^2]."""
        np.add(a_d, self.a_eq, out=out)
        out += u
        return out


class NonsingularSurface:
    """The non-singular terminal surface of Feng, Yu & Man (Automatica 2002).

    ``s = e + (1 / beta) sig(de)^gamma`` with 1 < gamma < 2, hence

        ds/dt = de + (gamma / beta) |de|^(gamma - 1) dde.

    Solving ``ds/dt = u`` for ``dde`` gives
    ``dde = (beta / gamma) |de|^(1 - gamma) (u - de)``, and since
    ``|de|^(1 - gamma) de = sig(de)^(2 - gamma)`` the commanded acceleration is

        a = a_d - (beta / gamma) sig(de)^(2 - gamma)
                + (beta / gamma) max(|de|, de_min)^(1 - gamma) u.

    The first (equivalent) term is Feng's and is bounded. The input gain
    ``|de|^(1 - gamma)`` is unbounded at ``de = 0``, because ``s`` cannot be
    moved there at all (the ``dde`` coefficient of ``ds/dt`` vanishes); it is
    floored at ``de_min``. Then ``ds/dt = r u`` with
    ``r = min(1, (|de| / de_min)^(gamma - 1))``: exactly ``u`` while
    ``|de| >= de_min``, a reduced rate of the same sign below.

    ``s`` is in [rad], ``u`` in [rad/s]: STA gains tuned for the terminal
    surface do not carry over.

    Args:
        params: Surface parameters.
        nv: Number of joints.

    Attributes:
        s: Sliding variable [rad], shape (nv,).
        a_eq: Equivalent acceleration [rad/s^2].
        b_in: Input gain from ``u`` to the acceleration [1/s].

    Raises:
        ParameterError: ``beta``, ``gamma`` or ``de_min`` given as a list
            whose length is not ``nv``.
    """

    def __init__(self, params: NonsingularSurfaceParams, nv: int) -> None:
        self.params = params
        self.beta = joint_array(params.beta, nv, "beta")
        self.gamma = joint_array(params.gamma, nv, "gamma")
        self.de_min = joint_array(params.de_min, nv, "de_min")
        self._inv_beta = 1.0 / self.beta
        self._beta_over_gamma = self.beta / self.gamma
        self._neg_beta_over_gamma = -self._beta_over_gamma
        self._two_m_gamma = 2.0 - self.gamma
        self._one_m_gamma = 1.0 - self.gamma
        self.s = np.zeros(nv)
        self.a_eq = np.zeros(nv)
        self.b_in = np.zeros(nv)
        self._abs = np.zeros(nv)
        self._tmp = np.zeros(nv)

    def update(self, e: np.ndarray, de: np.ndarray) -> None:
        """Evaluate ``s``, ``a_eq`` and ``b_in`` at ``(e [rad], de [rad/s])``."""
        ade, tmp = self._abs, self._tmp
        np.abs(de, out=ade)
        np.power(ade, self.gamma, out=tmp)
        np.copysign(tmp, de, out=tmp)  # sig(de)^gamma
        np.multiply(self._inv_beta, tmp, out=self.s)
        self.s += e
        np.power(ade, self._two_m_gamma, out=tmp)
        np.copysign(tmp, de, out=tmp)  # sig(de)^(2 - gamma)
        np.multiply(self._neg_beta_over_gamma, tmp, out=self.a_eq)
        np.maximum(ade, self.de_min, out=ade)
        np.power(ade, self._one_m_gamma, out=ade)
        np.multiply(self._beta_over_gamma, ade, out=self.b_in)

    def command(self, a_d: np.ndarray, u: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out = a_d + a_eq + b_in u`` [rad/s^2]; ``u`` in [rad/s]."""
        np.multiply(self.b_in, u, out=out)
        out += a_d
        out += self.a_eq
        return out


def make_surface(params: SurfaceParams, nv: int) -> TerminalSurface | NonsingularSurface:
    """The surface evaluator for ``params`` on ``nv`` joints.

    Raises:
        ParameterError: A per-joint value whose length is not ``nv``.
    """
    if isinstance(params, TerminalSurfaceParams):
        return TerminalSurface(params, nv)
    return NonsingularSurface(params, nv)
