"""Sliding surfaces and the acceleration that makes ``ds/dt = u``.

Every surface here is a per-joint function ``s = phi(e, de)`` of the tracking
error ``e = q - q_ref`` and its rate ``de = v - v_ref``. With ``a`` the commanded
acceleration, ``dde = a - a_ref``, and the surface turns a requested sliding
rate ``u`` into

    a = a_ref + a_eq(e, de) + b_in(e, de) * u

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
from typing import NamedTuple

import numpy as np

from stsmc_pin._jit import fmax, jit, kind_function, sig
from stsmc_pin.control._validate import (
    PerJoint,
    PerJointLike,
    check_keys,
    joint_vector,
    per_joint,
    plain_fields,
)
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import joint_array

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
        return {"surface": "terminal", **plain_fields(self)}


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
        return {"surface": "nonsingular", **plain_fields(self)}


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


class TerminalSurfaceRecord(NamedTuple):
    """The terminal surface's parameters, packed for the compiled step (a surface kind).

    Attributes:
        beta: Surface slope per joint [(rad/s) / rad^alpha].
        alpha: Exponent per joint.
        e_min: Floor of ``|e|`` per joint [rad].
    """

    beta: np.ndarray
    alpha: np.ndarray
    e_min: np.ndarray


class NonsingularSurfaceRecord(NamedTuple):
    """The non-singular surface's parameters, packed for the compiled step (a surface kind).

    Attributes:
        beta: Surface weight per joint [(rad/s)^gamma / rad].
        gamma: Exponent per joint.
        de_min: Floor of ``|de|`` per joint [rad/s].
    """

    beta: np.ndarray
    gamma: np.ndarray
    de_min: np.ndarray


SurfaceRecord = TerminalSurfaceRecord | NonsingularSurfaceRecord
"""The surface kinds of the compiled step."""


def surface_record(params: SurfaceParams, nv: int) -> SurfaceRecord:
    """The surface's parameters as the record of its kind, one value per joint.

    Raises:
        ParameterError: A per-joint value whose length is not ``nv``.
    """
    record: type[SurfaceRecord] = (
        TerminalSurfaceRecord
        if isinstance(params, TerminalSurfaceParams)
        else NonsingularSurfaceRecord
    )
    return record(*(joint_array(getattr(params, n), nv, n) for n in record._fields))


@kind_function
def surface_terms(
    surface: SurfaceRecord, j: int, e: float, de: float
) -> tuple[float, float, float]:
    """Joint ``j``'s ``s``, ``a_eq`` and ``b_in`` at ``(e [rad], de [rad/s])``, by the surface's kind.

    Args:
        surface: The surface's record.
        j: Joint index.
        e: Position error [rad].
        de: Velocity error [rad/s].

    Returns:
        ``(s, a_eq, b_in)`` such that ``a = a_ref + a_eq + b_in u`` gives
        ``ds/dt = u``: ``s`` in [rad/s] (terminal) or [rad] (non-singular),
        ``a_eq`` in [rad/s^2], ``b_in`` 1 (terminal) or in [1/s].
    """
    raise NotImplementedError  # the function registered for the record's type runs instead


@surface_terms.register(TerminalSurfaceRecord)
@jit
def terminal_terms(
    surface: TerminalSurfaceRecord, j: int, e: float, de: float
) -> tuple[float, float, float]:
    """:func:`surface_terms` of the terminal surface ``s = de + beta sig(e)^alpha``."""
    beta, alpha, e_min = surface.beta[j], surface.alpha[j], surface.e_min[j]
    s = beta * sig(e, alpha) + de
    a_eq = (fmax(abs(e), e_min) ** (alpha - 1.0) * de) * (-beta * alpha)
    return s, a_eq, 1.0


@surface_terms.register(NonsingularSurfaceRecord)
@jit
def nonsingular_terms(
    surface: NonsingularSurfaceRecord, j: int, e: float, de: float
) -> tuple[float, float, float]:
    """:func:`surface_terms` of the non-singular surface ``s = e + sig(de)^gamma / beta``."""
    beta, gamma, de_min = surface.beta[j], surface.gamma[j], surface.de_min[j]
    beta_over_gamma = beta / gamma
    s = (1.0 / beta) * sig(de, gamma) + e
    a_eq = -beta_over_gamma * sig(de, 2.0 - gamma)
    b_in = beta_over_gamma * fmax(abs(de), de_min) ** (1.0 - gamma)
    return s, a_eq, b_in


@jit
def command(a_ref: float, a_eq: float, b_in: float, u: float) -> float:
    """The acceleration ``a_ref + a_eq + b_in u`` that gives ``ds/dt = u`` [rad/s^2]."""
    return a_ref + a_eq + b_in * u


@jit
def _update(surface: SurfaceRecord, e: np.ndarray, de: np.ndarray, out: np.ndarray) -> None:
    for j in range(e.shape[0]):
        out[0, j], out[1, j], out[2, j] = surface_terms(surface, j, e[j], de[j])


@jit
def _command(terms: np.ndarray, a_ref: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    for j in range(terms.shape[1]):
        out[j] = command(a_ref[j], terms[1, j], terms[2, j], u[j])


class Surface:
    """A sliding surface evaluated in place, for one robot's joints.

    The evaluator of the compiled :func:`surface_terms` over arrays (the
    controllers call the same function from their own compiled step).

    Args:
        params: Surface parameters.
        nv: Number of joints.

    Attributes:
        record: The surface's parameters as the compiled step reads them
            (:func:`surface_record`).
        s: Sliding variable of the last :meth:`update`, shape (nv,):
            [rad/s] for the terminal surface, [rad] for the non-singular one
            (m instead of rad on prismatic joints).
        a_eq: Equivalent acceleration [rad/s^2], shape (nv,).
        b_in: Input gain from ``u`` to the acceleration (1 for the terminal
            surface, [1/s] for the non-singular one), shape (nv,).

    Raises:
        ParameterError: A per-joint parameter given as a list whose length is
            not ``nv``.
    """

    def __init__(self, params: SurfaceParams, nv: int) -> None:
        self.params = params
        self.nv = nv
        self.record = surface_record(params, nv)
        self._terms = np.zeros((3, nv))
        self.s, self.a_eq, self.b_in = self._terms

    def update(self, e: np.ndarray, de: np.ndarray) -> None:
        """Evaluate ``s``, ``a_eq`` and ``b_in`` at ``(e [rad], de [rad/s])``.

        Raises:
            ParameterError: ``e`` or ``de`` not of shape (nv,).
        """
        e, de = (joint_vector(x, self.nv, n) for x, n in ((e, "e"), (de, "de")))
        _update(self.record, e, de, self._terms)

    def command(self, a_ref: np.ndarray, u: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Write into ``out`` the acceleration that gives ``ds/dt = u`` [rad/s^2].

        Args:
            a_ref: Reference acceleration [rad/s^2], shape (nv,).
            u: Sliding rate [unit of s / s], shape (nv,).
            out: Output, shape (nv,).

        Raises:
            ParameterError: An argument not of shape (nv,).
        """
        a_ref, u = (joint_vector(x, self.nv, n) for x, n in ((a_ref, "a_ref"), (u, "u")))
        _command(self._terms, a_ref, u, joint_vector(out, self.nv, "out", writable=True))
        return out


class TerminalSurface(Surface):
    """The terminal surface of the paper, with the ``e_min`` guard.

    ``s = de + beta sig(e)^alpha``, hence
    ``ds/dt = dde + beta alpha |e|^(alpha - 1) de`` and

        a = a_ref - beta alpha max(|e|, e_min)^(alpha - 1) de + u.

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
        if not isinstance(params, TerminalSurfaceParams):
            raise ParameterError(f"params: expected TerminalSurfaceParams, got {params!r}")
        super().__init__(params, nv)
        self.beta, self.alpha, self.e_min = self.record


class NonsingularSurface(Surface):
    """The non-singular terminal surface of Feng, Yu & Man (Automatica 2002).

    ``s = e + (1 / beta) sig(de)^gamma`` with 1 < gamma < 2, hence

        ds/dt = de + (gamma / beta) |de|^(gamma - 1) dde.

    Solving ``ds/dt = u`` for ``dde`` gives
    ``dde = (beta / gamma) |de|^(1 - gamma) (u - de)``, and since
    ``|de|^(1 - gamma) de = sig(de)^(2 - gamma)`` the commanded acceleration is

        a = a_ref - (beta / gamma) sig(de)^(2 - gamma)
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
        if not isinstance(params, NonsingularSurfaceParams):
            raise ParameterError(f"params: expected NonsingularSurfaceParams, got {params!r}")
        super().__init__(params, nv)
        self.beta, self.gamma, self.de_min = self.record


def make_surface(params: SurfaceParams, nv: int) -> TerminalSurface | NonsingularSurface:
    """The surface evaluator for ``params`` on ``nv`` joints.

    Raises:
        ParameterError: A per-joint value whose length is not ``nv``.
    """
    if isinstance(params, TerminalSurfaceParams):
        return TerminalSurface(params, nv)
    return NonsingularSurface(params, nv)
