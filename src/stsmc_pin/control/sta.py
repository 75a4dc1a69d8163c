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

:class:`StaStep` holds the scratch buffers so a controller's step allocates
nothing; :func:`explicit_sta_step` and :func:`implicit_sta_step` are the same
computation as functions over arrays, for use and tests in isolation.
"""

from __future__ import annotations

import numpy as np

DISCRETIZATIONS = ("explicit", "implicit", "implicit-dc")
"""Names of the STA discretizations."""

_TINY = np.finfo(float).tiny


class StaStep:
    """Scratch buffers and the STA update rules for arrays of one shape.

    Args:
        shape: Shape of every array passed to the methods (``(nv,)`` in a
            controller, anything in tests).
    """

    def __init__(self, shape: int | tuple[int, ...]) -> None:
        self._z = np.zeros(shape)
        self._thr = np.zeros(shape)
        self._abs = np.zeros(shape)
        self._dd = np.zeros(shape)
        self._hk1 = np.zeros(shape)
        self._hk2 = np.zeros(shape)
        self._den = np.zeros(shape)
        self._x = np.zeros(shape)
        self._sx = np.zeros(shape)
        self._sigma = np.zeros(shape)

    def explicit(
        self,
        s: np.ndarray,
        w: np.ndarray,
        h: float | np.ndarray,
        k1: np.ndarray,
        k2: np.ndarray,
        u: np.ndarray,
        w_next: np.ndarray,
    ) -> None:
        """Forward-Euler STA step: writes ``u`` and ``w_next`` (may be ``w``).

        Units follow those of ``s``; below, those of the terminal surface
        (``s`` in [rad/s]). With the non-singular surface (``s`` in [rad]),
        ``w`` and ``u`` are in [rad/s], ``k1`` in [rad^(1/2)/s] and ``k2`` in
        [rad/s^2]. On prismatic joints, m instead of rad.

        Args:
            s: Sliding variable at the sample [rad/s].
            w: Integral state at the sample [rad/s^2].
            h: Sample period [s].
            k1: First gain [(rad/s)^(1/2)/s].
            k2: Second gain [rad/s^3].
            u: Output, the sliding rate to apply over the sample [rad/s^2].
            w_next: Output, the integral state at the next sample [rad/s^2].
        """
        sq, sigma = self._sx, self._sigma
        np.abs(s, out=sq)
        np.sqrt(sq, out=sq)
        np.copysign(sq, s, out=sq)  # sig(s)^(1/2)
        np.multiply(k1, sq, out=u)
        np.subtract(w, u, out=u)  # u uses w_k, before w is advanced
        np.sign(s, out=sigma)
        sigma *= k2
        sigma *= h
        np.subtract(w, sigma, out=w_next)

    def implicit(
        self,
        s: np.ndarray,
        w: np.ndarray,
        h: float | np.ndarray,
        k1: np.ndarray,
        k2: np.ndarray,
        u: np.ndarray,
        w_next: np.ndarray,
        d: np.ndarray | None = None,
        s_next: np.ndarray | None = None,
        sigma: np.ndarray | None = None,
    ) -> None:
        """Backward-Euler STA step (``d`` given: the ``"implicit-dc"`` variant).

        Units as in :meth:`explicit` ([rad/s] for ``s``).

        Args:
            s: Sliding variable at the sample (or its delay-compensated
                prediction) [rad/s].
            w: Integral state at the sample [rad/s^2].
            h: Sample period [s].
            k1: First gain, >= 0 [(rad/s)^(1/2)/s].
            k2: Second gain, >= 0 [rad/s^3].
            u: Output, the sliding rate to apply over the sample [rad/s^2].
            w_next: Output, the integral state at the next sample (may be
                ``w``) [rad/s^2].
            d: Disturbance rate measured over the last sample [rad/s^2], or
                None.
            s_next: Optional output, the predicted ``s+`` [rad/s].
            sigma: Optional output, the selection of ``Sign(s+)`` used, in
                [-1, 1] (dimensionless).
        """
        z, thr, az, dd, c, den, x, sx = (
            self._z,
            self._thr,
            self._abs,
            self._dd,
            self._hk1,
            self._den,
            self._x,
            self._sx,
        )
        sig = self._sigma if sigma is None else sigma
        if d is None:
            np.multiply(w, h, out=z)
        else:
            np.add(w, d, out=z)
            z *= h
        z += s
        hk2 = self._hk2
        np.multiply(k2, h, out=hk2)
        np.multiply(hk2, h, out=thr)  # h^2 k2
        np.maximum(thr, _TINY, out=thr)  # so that z / max(thr, |z|) below is never 0 / 0
        np.abs(z, out=az)
        np.subtract(az, thr, out=dd)
        np.maximum(dd, 0.0, out=dd)  # zero in the inner region, so x = 0 there
        # x = 2 dd / (h k1 + sqrt(h^2 k1^2 + 4 dd)) = dd / (c + sqrt(c^2 + dd)), c = h k1 / 2.
        np.multiply(k1, 0.5 * h, out=c)
        np.multiply(c, c, out=den)
        den += dd
        np.sqrt(den, out=den)
        den += c
        np.maximum(den, _TINY, out=den)  # c = 0 and dd = 0 together
        np.divide(dd, den, out=x)
        np.copysign(x, z, out=sx)  # sig(s+)^(1/2)
        if s_next is not None:
            np.multiply(sx, x, out=s_next)
        # sigma = z / max(h^2 k2, |z|): z / (h^2 k2) inside, sign(z) outside.
        np.maximum(thr, az, out=sig)
        np.divide(z, sig, out=sig)
        np.multiply(hk2, sig, out=den)
        np.subtract(w, den, out=w_next)
        np.multiply(k1, sx, out=u)
        np.subtract(w_next, u, out=u)


def explicit_sta_step(
    s: np.ndarray, w: np.ndarray, h: float | np.ndarray, k1: np.ndarray, k2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Forward-Euler STA step over arrays (see the module docstring).

    Returns:
        ``(u, w_next)``.
    """
    s, w, k1, k2 = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (s, w, k1, k2)))
    u, w_next = np.zeros(s.shape), np.zeros(s.shape)
    StaStep(s.shape).explicit(s, w, h, k1, k2, u, w_next)
    return u, w_next


def implicit_sta_step(
    s: np.ndarray,
    w: np.ndarray,
    h: float | np.ndarray,
    k1: np.ndarray,
    k2: np.ndarray,
    d: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Backward-Euler STA step over arrays (see the module docstring).

    Returns:
        ``(s_next, u, w_next, sigma)``: the predicted ``s+``, the sliding rate
        to apply, the next integral state and the selection of ``Sign(s+)``.
    """
    s, w, k1, k2 = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (s, w, k1, k2)))
    s_next, u, w_next, sigma = (np.zeros(s.shape) for _ in range(4))
    StaStep(s.shape).implicit(s, w, h, k1, k2, u, w_next, d=d, s_next=s_next, sigma=sigma)
    return s_next, u, w_next, sigma
