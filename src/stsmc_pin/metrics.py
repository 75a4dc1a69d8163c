"""Performance metrics of a run (docs/tutorials/metrics.md), as a JSON-ready record.

All metrics are per joint (lists in joint order) unless said otherwise:

- ``settle_time``: for each threshold (0.01 and 0.001 rad), the time after
  which ``|e|`` stays at or below it until the end of the log [s]; None if
  it never does (or the run diverged: a log cut short proves nothing).
- ``rms_error``: RMS of ``e`` for ``t >= t_steady`` [rad].
- ``peak_torque`` and ``peak_torque_steady``: max ``|tau|`` overall and for
  ``t >= t_steady`` [N m].
- ``ripple``: RMS of ``tau`` minus its centred moving average over 5 ms, for
  ``t >= t_steady`` [N m]: the chattering measure.
- ``total_variation_rate``: total variation of ``tau`` per second, for
  ``t >= t_steady`` [N m/s]. For a sampled super-twisting controller it
  barely depends on the rate; ripple is the honest chattering measure.
- ``energy``: integral of ``tau^2`` over the run (zero-order hold: each
  sample's torque counts for one period) [N^2 m^2 s].
- ``peak_k1``, ``peak_k2``: largest STA gains.
- ``barrier_clamp_hits``, ``torque_limit_hits``: from the run's meta.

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

from stsmc_pin.errors import ParameterError
from stsmc_pin.result import Result, write_text_atomic

#: Settling thresholds on |e| [rad].
SETTLE_THRESHOLDS = (0.01, 0.001)
#: Start of the steady-state window [s].
STEADY_AFTER = 1.0
#: Width of the centred moving average used for the ripple [s].
RIPPLE_WINDOW = 0.005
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


def moving_average_residual(x: np.ndarray, width: int) -> np.ndarray:
    """``x`` minus its centred moving average over ``width`` samples (odd).

    Only samples with a full window are returned: shape (N - width + 1, nv),
    row ``i`` belonging to sample ``i + width // 2``.

    Raises:
        ParameterError: ``width`` is not an odd number >= 1.
    """
    if width < 1 or width % 2 == 0:
        raise ParameterError(f"width: expected an odd number >= 1, got {width}")
    n = x.shape[0]
    if n < width:
        return np.zeros((0, *x.shape[1:]))
    csum = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    mean = (csum[width:] - csum[: n - width + 1]) / width
    half = width // 2
    return x[half : n - half] - mean


def _rms(x: np.ndarray) -> list[float | None]:
    if x.shape[0] == 0:
        return [None] * x.shape[1]
    return [_opt(r) for r in np.sqrt(np.mean(x * x, axis=0))]


def _peak(x: np.ndarray) -> list[float | None]:
    if x.shape[0] == 0:
        return [None] * x.shape[1]
    return [_opt(p) for p in np.max(np.abs(x), axis=0)]


def compute_metrics(result: Result, t_steady: float = STEADY_AFTER) -> dict[str, Any]:
    """The metrics of a run (see the module docstring), JSON-ready.

    Args:
        result: A logged run.
        t_steady: Start of the steady-state window [s].

    Returns:
        A dict of plain floats, ints, lists, strings and None.
    """
    t, e, tau = result.t, result.e, result.tau
    n, nv = e.shape
    dt = float(result.meta.get("dt", t[1] - t[0] if n > 1 else 0.0))
    steady = t >= t_steady - 1e-12
    diverged = result.status == "diverged"

    settle: dict[str, list[float | None]] = {}
    for thr in SETTLE_THRESHOLDS:
        settle[f"{thr:g}"] = [None] * nv if diverged else settle_times(t, e, thr)

    width = max(1, int(round(RIPPLE_WINDOW / dt))) if dt > 0 else 1
    width += 1 - width % 2  # odd, so the average is centred on a sample
    resid = moving_average_residual(tau, width)
    half = width // 2
    resid_steady = resid[steady[half : n - half]] if resid.shape[0] else resid

    tau_s = tau[steady]
    t_s = t[steady]
    if tau_s.shape[0] > 1:
        span = float(t_s[-1] - t_s[0])
        tv = [_opt(x) for x in np.sum(np.abs(np.diff(tau_s, axis=0)), axis=0) / span]
    else:
        tv = [None] * nv
    # Zero-order hold: tau_k acts over [t_k, t_k+1); the last sample is never applied.
    energy = [_opt(x) for x in np.sum(tau[:-1] ** 2, axis=0) * dt] if n > 1 else [0.0] * nv

    meta = result.meta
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
        "peak_torque": _peak(tau),
        "peak_torque_steady": _peak(tau_s),
        "ripple": _rms(resid_steady),
        "ripple_window_samples": width,
        "total_variation_rate": tv,
        "energy": energy,
        "peak_k1": _peak(result.k1),
        "peak_k2": _peak(result.k2),
        "barrier_clamp_hits": meta.get("barrier_clamp_hits"),
        "torque_limit_hits": meta.get("torque_limit_hits"),
    }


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


def comparison_table(rows: Sequence[tuple[str, dict[str, Any]]]) -> str:
    """A Markdown table comparing runs by their metrics.

    Args:
        rows: ``(label, metrics)`` pairs, metrics from :func:`compute_metrics`.

    Returns:
        The table: status, settle times to 0.01 and 0.001 rad, RMS error and
        ripple after ``t_steady``, peak torque, and whether the paper's claims
        hold (per joint, comma separated). A run that diverged shows its
        status and time instead of numbers it does not have.
    """
    header = (
        "| variant | status | settle 0.01 rad [s] | settle 0.001 rad [s] | RMS e after 1 s [rad] "
        "| peak abs(tau) [N m] | ripple after 1 s [N m] | q1 within 0.12 s | q2 within 0.21 s |"
    )
    lines = [header, "|" + "|".join(["---"] * 9) + "|"]
    for label, m in rows:
        status = m["status"]
        rms, ripple = _cell(m["rms_error"], ".2e"), _cell(m["ripple"], ".2e")
        if status == "diverged":
            # A log cut short has no steady state worth an RMS or a ripple.
            status = f"diverged at t = {m['t_end']:.4g} s"
            rms = ripple = "n/a"
        claims = paper_claims(m)
        claim_cells = ["yes" if c else "no" for c in claims]
        claim_cells += ["n/a"] * (len(PAPER_CLAIMS) - len(claim_cells))
        lines.append(
            f"| {label} | {status} | {_cell(m['settle_time']['0.01'], '.3f', 'never')} "
            f"| {_cell(m['settle_time']['0.001'], '.3f', 'never')} | {rms} "
            f"| {_cell(m['peak_torque'], '.4g')} | {ripple} "
            f"| {claim_cells[0]} | {claim_cells[1]} |"
        )
    return "\n".join(lines) + "\n"
