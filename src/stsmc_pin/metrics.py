"""Performance metrics of a run (docs/tutorials/metrics.md), as a JSON-ready record.

All metrics are per joint (lists in joint order) unless said otherwise:

- ``settle_time``: for each threshold (0.01 and 0.001 rad), the time after
  which ``|e|`` stays at or below it until the end of the log [s]; None if
  it never does (or the run diverged: a log cut short proves nothing).
- ``rms_error``: RMS of ``e`` for ``t >= t_steady`` [rad].
- ``peak_torque`` and ``peak_torque_steady``: max ``|tau|`` overall and for
  ``t >= t_steady`` [N m].
- ``max_error``: max ``|e|`` for ``t >= t_steady`` [rad].
- ``chattering``: RMS, for ``t >= t_steady``, of the torque's content above
  ``chattering_cutoff_hz`` (:func:`high_pass`, a zero-phase Butterworth
  high-pass of the whole log at :data:`CHATTER_CUTOFF_FRACTION` of the
  control rate) [N m]: the chattering measure.
- ``torque_variation``: total variation of ``tau`` per second over the whole
  run [N m/s], the chattering index OpenSMC reports (it sums the joints).
- ``total_variation_rate``: the same for ``t >= t_steady`` only [N m/s].
  For a sampled super-twisting controller either barely depends on the
  rate; ``chattering`` is the honest chattering measure.
- ``energy``: integral of ``tau^2`` over the run (zero-order hold: each
  sample's torque counts for one period) [N^2 m^2 s].
- ``peak_k1``, ``peak_k2``: largest STA gains.
- ``barrier_clamp_hits``, ``torque_limit_hits``: from the run's meta.
- ``ee_frame``, ``ee_position_rms`` [m], ``ee_orientation_rms`` [rad]: for a
  task-space reference (:mod:`stsmc_pin.cartesian`), the frame it moves and
  the RMS of its position error (distance) and orientation error (angle)
  for ``t >= t_steady``, the desired pose being the forward kinematics of
  ``q_ref`` (:mod:`stsmc_pin.task_space`); None for a joint-space reference.
- ``saturation_fraction``: share of the samples whose torque sits at a torque
  limit (the controller's ``tau_max`` or the simulator's ``torque_limit``,
  the tighter), i.e. was clipped; 0 without limits.
- ``peak_torque_ratio``: peak ``|tau|`` over the URDF effort limit (None
  where the URDF gives none); above 1 the run used torque the arm lacks.
- ``peak_velocity_ratio``: peak ``|v|`` over the URDF velocity limit (None
  where the URDF gives none).

``t_steady`` is 1 s by default. Metrics over an empty window are None.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import butter, sosfiltfilt

from stsmc_pin.errors import ParameterError
from stsmc_pin.result import Result, write_text_atomic
from stsmc_pin.task_space import result_task_errors

#: Settling thresholds on |e| [rad].
SETTLE_THRESHOLDS = (0.01, 0.001)
#: Start of the steady-state window [s].
STEADY_AFTER = 1.0
#: Cutoff of the chattering high-pass, as a fraction of the control rate:
#: 50 Hz at 1 kHz. A sampled sliding-mode loop chatters in cycles of a few
#: samples (2 for the explicit STA's cycle, rate / 2), all above it; the
#: references and disturbances a task asks for lie below a few Hz, 15 or
#: more octaves under it at 1 kHz, where the filter passes less than 1e-12.
CHATTER_CUTOFF_FRACTION = 0.05
#: Order of the Butterworth high-pass (run forward and backward: twice that).
CHATTER_ORDER = 4
#: The paper's claims: joint i tracks (|e| <= 0.01 rad) within this time [s].
PAPER_CLAIMS = (0.12, 0.21)


def _opt(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def settle_times(t: np.ndarray, e: np.ndarray, threshold: float) -> list[float | None]:
    """Per joint, the time after which ``|e| <= threshold`` holds to the end.

    Args:
        t: Sample times [s], shape (N,).
        e: Errors in any unit, shape (N, nv): position errors ``q - q_ref``
            [rad or m] for the settling times of the metrics.
        threshold: Bound on ``|e|`` [unit of ``e``].

    Returns:
        Per joint, ``t`` of the first sample of the final run of samples
        within the bound [s] (``t[0]`` if all are), or None if the last
        sample is outside.
    """
    out: list[float | None] = []
    if t.shape[0] == 0:
        return [None] * e.shape[1]
    outside = np.abs(e) > threshold
    for j in range(e.shape[1]):
        idx = np.flatnonzero(outside[:, j])
        if idx.size == 0:
            out.append(float(t[0]))
        elif idx[-1] == t.shape[0] - 1:
            out.append(None)
        else:
            out.append(float(t[idx[-1] + 1]))
    return out


def high_pass(x: np.ndarray, dt: float, cutoff: float, order: int = CHATTER_ORDER) -> np.ndarray:
    """``x``'s content above ``cutoff``: a zero-phase Butterworth high-pass along axis 0.

    The filter runs forward and backward (:func:`scipy.signal.sosfiltfilt`),
    so it shifts nothing in time and its gain is the square of the
    Butterworth's, ``g(f) = (f / cutoff)^(2 order) / (1 + (f / cutoff)^(2 order))``.
    Each end of the log is extended, for four periods of the cutoff, by the
    least-squares cubic through its last period: the filter then sees no
    jump in value, slope or curvature at the ends, so a smooth signal keeps
    no edge transient (the default odd reflection flips the curvature there,
    which leaves about 1e-5 of a smooth torque's RMS over a few seconds).

    Args:
        x: Samples ``dt`` apart, shape (N, ...).
        dt: Sample period [s].
        cutoff: Cutoff frequency [Hz], below the Nyquist frequency ``1 / (2 dt)``.
        order: Butterworth order.

    Returns:
        The filtered samples, shape of ``x`` (zeros if N < 2).

    Raises:
        ParameterError: ``cutoff`` not in (0, 1 / (2 dt)).
    """
    nyquist = 0.5 / dt
    if not (0.0 < cutoff < nyquist):
        raise ParameterError(f"cutoff: expected a frequency in (0, {nyquist:g}) Hz, got {cutoff}")
    n = x.shape[0]
    if n < 2:
        return np.zeros(x.shape)
    sos = butter(order, cutoff / nyquist, btype="highpass", output="sos")
    period = max(2, math.ceil(1.0 / (cutoff * dt)))  # samples per period of the cutoff
    pad = 4 * period
    flat = x.reshape(n, -1).astype(float)
    left = _extrapolate(flat[: min(period, n)][::-1], pad)[::-1]
    right = _extrapolate(flat[-min(period, n) :], pad)
    y = sosfiltfilt(sos, np.concatenate([left, flat, right]), axis=0, padlen=0)
    return np.asarray(y[pad : pad + n]).reshape(x.shape)


def _extrapolate(segment: np.ndarray, count: int) -> np.ndarray:
    """The least-squares cubic (lower degree if short) through ``segment``'s rows, continued ``count`` samples."""
    m = segment.shape[0]
    u = np.arange(m, dtype=float) / m  # scaled, so the fit is well conditioned
    degree = min(3, m - 1)
    coef, *_ = np.linalg.lstsq(np.vander(u, degree + 1), segment, rcond=None)
    ahead = (m - 1 + np.arange(1, count + 1, dtype=float)) / m
    return np.asarray(np.vander(ahead, degree + 1) @ coef)


def _rms(x: np.ndarray) -> list[float | None]:
    if x.shape[0] == 0:
        return [None] * x.shape[1]
    return [_opt(r) for r in np.sqrt(np.mean(x * x, axis=0))]


def _peak(x: np.ndarray) -> list[float | None]:
    if x.shape[0] == 0:
        return [None] * x.shape[1]
    return [_opt(p) for p in np.max(np.abs(x), axis=0)]


def chattering(tau: np.ndarray, dt: float, steady: np.ndarray, cutoff: float) -> list[float | None]:
    """Per joint, the RMS of ``tau``'s content above ``cutoff`` over the ``steady`` samples.

    The whole log is filtered (:func:`high_pass`), so the window's start sees
    the filter settled on the samples before it; a log with a non-finite
    torque has no chattering value (None).

    Args:
        tau: Torques, shape (N, nv) [N m].
        dt: Sample period [s].
        steady: Which samples count, boolean, shape (N,).
        cutoff: Cutoff frequency [Hz].
    """
    nv = tau.shape[1]
    if not steady.any() or not np.all(np.isfinite(tau)):
        return [None] * nv
    return _rms(high_pass(tau, dt, cutoff)[steady])


def compute_metrics(
    result: Result, t_steady: float = STEADY_AFTER, chattering_cutoff: float | None = None
) -> dict[str, Any]:
    """The metrics of a run (see the module docstring), JSON-ready.

    Args:
        result: A logged run.
        t_steady: Start of the steady-state window [s].
        chattering_cutoff: Cutoff of the chattering high-pass [Hz]; None:
            :data:`CHATTER_CUTOFF_FRACTION` of the control rate.

    Returns:
        A dict of plain floats, ints, lists, strings and None.

    Raises:
        ParameterError: ``chattering_cutoff`` not below the Nyquist frequency.
    """
    t, e, tau = result.t, result.e, result.tau
    n, nv = e.shape
    dt = float(result.meta.get("dt", t[1] - t[0] if n > 1 else 0.0))
    steady = t >= t_steady - 1e-12
    diverged = result.status in ("diverged", "limit_exceeded")

    settle: dict[str, list[float | None]] = {}
    for thr in SETTLE_THRESHOLDS:
        settle[f"{thr:g}"] = [None] * nv if diverged else settle_times(t, e, thr)

    cutoff = CHATTER_CUTOFF_FRACTION / dt if chattering_cutoff is None else chattering_cutoff
    chatter = chattering(tau, dt, steady, cutoff) if dt > 0 else [None] * nv

    tau_s = tau[steady]
    t_s = t[steady]
    tv_steady = _variation_rate(t_s, tau_s)
    # Zero-order hold: tau_k acts over [t_k, t_k+1); the last sample is never applied.
    energy = [_opt(x) for x in np.sum(tau[:-1] ** 2, axis=0) * dt] if n > 1 else [0.0] * nv

    meta = result.meta
    ee = result_task_errors(result)
    ee_rms: list[float | None] = [None, None]
    if ee is not None:
        ee_rms = _rms(np.column_stack([ee.position_norm, ee.orientation])[steady])
    return {
        "status": result.status,
        "message": result.message,
        "joint_names": list(result.joint_names),
        "controller": meta.get("controller"),
        "discretization": meta.get("discretization"),
        "rate_hz": meta.get("rate_hz"),
        "t_end": float(t[-1]) if n else 0.0,
        "t_steady": float(t_steady),
        "settle_time": settle,
        "rms_error": _rms(e[steady]),
        "max_error": _peak(e[steady]),
        "peak_torque": _peak(tau),
        "peak_torque_steady": _peak(tau_s),
        "chattering": chatter,
        "chattering_cutoff_hz": float(cutoff) if dt > 0 else None,
        "torque_variation": _variation_rate(t, tau),
        "total_variation_rate": tv_steady,
        "energy": energy,
        "peak_k1": _peak(result.k1),
        "peak_k2": _peak(result.k2),
        "barrier_clamp_hits": meta.get("barrier_clamp_hits"),
        "torque_limit_hits": meta.get("torque_limit_hits"),
        "ee_frame": None if ee is None else ee.frame,
        "ee_position_rms": ee_rms[0],
        "ee_orientation_rms": ee_rms[1],
        **_limit_metrics(result),
    }


def _limits(meta: dict[str, Any], key: str, nv: int) -> np.ndarray:
    """A per-joint limit list of the meta as an array, ``inf`` where missing or None."""
    values = meta.get(key)
    if not isinstance(values, list) or len(values) != nv:
        return np.full(nv, np.inf)
    return np.array([np.inf if x is None else float(x) for x in values])


def _ratio(peak: np.ndarray, limit: np.ndarray) -> list[float | None]:
    ok = np.isfinite(limit) & (limit > 0.0)
    return [_opt(p / lim) if good else None for p, lim, good in zip(peak, limit, ok, strict=True)]


def _limit_metrics(result: Result) -> dict[str, list[float | None]]:
    """``saturation_fraction``, ``peak_torque_ratio``, ``peak_velocity_ratio`` per joint."""
    meta, tau, v = result.meta, result.tau, result.v
    n, nv = tau.shape
    bound = np.minimum(_limits(meta, "torque_limit", nv), _limits(meta, "tau_max", nv))
    # A clipped torque equals its bound exactly (a clip writes the bound).
    at_bound = np.abs(tau) >= bound
    saturation: list[float | None] = (
        [_opt(f) for f in np.mean(at_bound, axis=0)] if n else [None] * nv
    )
    peak_tau = np.max(np.abs(tau), axis=0) if n else np.full(nv, np.nan)
    peak_v = np.max(np.abs(v), axis=0) if n else np.full(nv, np.nan)
    return {
        "saturation_fraction": saturation,
        "peak_torque_ratio": _ratio(peak_tau, _limits(meta, "effort_limit", nv)),
        "peak_velocity_ratio": _ratio(peak_v, _limits(meta, "velocity_limit", nv)),
    }


def _variation_rate(t: np.ndarray, x: np.ndarray) -> list[float | None]:
    """Per column, ``sum |x_(k+1) - x_k|`` divided by the time spanned [unit of x / s]."""
    if x.shape[0] < 2 or t[-1] <= t[0]:
        return [None] * x.shape[1]
    span = float(t[-1] - t[0])
    return [_opt(v) for v in np.sum(np.abs(np.diff(x, axis=0)), axis=0) / span]


def paper_claims(metrics: dict[str, Any]) -> list[bool]:
    """Whether each of the paper's claims holds: joint i settles to 0.01 rad within
    ``PAPER_CLAIMS[i]`` (q1 within 0.12 s, q2 within 0.21 s).

    Only the first ``len(PAPER_CLAIMS)`` joints are checked.
    """
    settle = metrics["settle_time"]["0.01"]
    return [s is not None and s <= bound for s, bound in zip(settle, PAPER_CLAIMS, strict=False)]


def write_metrics(metrics: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``metrics`` as JSON to ``path`` atomically; return the path."""
    return write_text_atomic(path, json.dumps(metrics, indent=2, allow_nan=False) + "\n")


def _cell(values: list[float | None], fmt: str, missing: str = "n/a") -> str:
    return ", ".join(missing if x is None else format(x, fmt) for x in values)


def _worst(values: Sequence[float | None] | None, *, none_wins: bool = False) -> float | None:
    """The largest entry; with ``none_wins`` None if any is None (a joint that never settles)."""
    if not values:
        return None
    if none_wins and any(v is None for v in values):
        return None
    present = [float(v) for v in values if v is not None]
    return max(present) if present else None


#: Columns of :func:`comparison_table`: (title, metrics key, format, missing
#: text, whether a missing joint makes the worst-joint cell missing).
_COLUMNS: tuple[tuple[str, str, str, str, bool], ...] = (
    ("settle 0.01 rad [s]", "settle_time/0.01", ".3f", "never", True),
    ("settle 0.001 rad [s]", "settle_time/0.001", ".3f", "never", True),
    ("RMS e after {t} s [rad]", "rms_error", ".2e", "n/a", False),
    ("max abs(e) after {t} s [rad]", "max_error", ".2e", "n/a", False),
    ("chattering after {t} s [N m]", "chattering", ".2e", "n/a", False),
    ("peak abs(tau) [N m]", "peak_torque", ".4g", "n/a", False),
    ("peak tau / effort limit", "peak_torque_ratio", ".3g", "n/a", False),
    ("saturated samples", "saturation_fraction", ".1%", "n/a", False),
    ("ee position RMS after {t} s [m]", "ee_position_rms", ".2e", "n/a", False),
    ("ee orientation RMS after {t} s [rad]", "ee_orientation_rms", ".2e", "n/a", False),
)
#: Columns of one number per run (the frame of a task-space reference), not per joint.
_SCALAR_KEYS = ("ee_position_rms", "ee_orientation_rms")
#: Columns that a run which did not complete has no value for.
_STEADY_KEYS = ("rms_error", "max_error", "chattering", *_SCALAR_KEYS)


def _values(metrics: dict[str, Any], key: str) -> list[float | None] | None:
    head, _, tail = key.partition("/")
    value: Any = metrics.get(head)
    if key in _SCALAR_KEYS:
        return None if value is None else [float(value)]  # one number per run: a one-entry cell
    return value.get(tail) if tail and isinstance(value, dict) else value


def comparison_table(
    rows: Sequence[tuple[str, dict[str, Any]]], *, paper_case: bool = False
) -> str:
    """A Markdown table comparing runs by the metrics that rank controllers.

    Args:
        rows: ``(label, metrics)`` pairs, metrics from :func:`compute_metrics`.
        paper_case: The runs are the paper's 2-link case: cells list every
            joint (q1, q2) and the table ends with whether the paper's
            claims hold. Otherwise each cell is the worst joint's value, for
            any number of joints.

    Returns:
        The table: status, settle times to 0.01 and 0.001 rad, RMS and max
        error and chattering after ``t_steady``, peak torque, and, where the
        metrics have them, the peak torque over the URDF effort limit, the
        share of saturated samples and, for a task-space reference, the RMS
        of its frame's position and orientation errors. A run that did not complete shows its
        status and time instead of steady-state numbers it does not have.
    """
    present = [c for c in _COLUMNS if any(_values(m, c[1]) is not None for _, m in rows)]
    t_steady = rows[0][1].get("t_steady", STEADY_AFTER) if rows else STEADY_AFTER
    titles = [
        title if paper_case or key in _SCALAR_KEYS else f"{title} (worst joint)"
        for title, key in ((c[0].format(t=f"{t_steady:g}"), c[1]) for c in present)
    ]
    claims = [f"q{i + 1} within {bound:g} s" for i, bound in enumerate(PAPER_CLAIMS)]
    header = ["variant", "status", *titles, *(claims if paper_case else [])]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for label, m in rows:
        status = m["status"]
        stopped = status != "completed"
        if stopped:
            status = f"{status} at t = {m['t_end']:.4g} s"
        cells = [label, status]
        for _, key, fmt, missing, none_wins in present:
            values = _values(m, key)
            if values is None or (stopped and key in _STEADY_KEYS):
                # A log cut short has no steady state worth an RMS or a chattering.
                cells.append("n/a")
            elif paper_case:
                cells.append(_cell(values, fmt, missing))
            else:
                worst = _worst(values, none_wins=none_wins)
                cells.append(missing if worst is None else format(worst, fmt))
        if paper_case:
            held = paper_claims(m)
            cells += ["yes" if c else "no" for c in held]
            cells += ["n/a"] * (len(PAPER_CLAIMS) - len(held))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
