"""What a sweep's rows say: counts, metric quantiles, the success rate and its figures.

A run succeeds when it completed and, if the sweep sets ``success_bound``,
its largest ``|e|`` after ``t_steady`` is at most that bound. The 95 %
confidence interval of the success rate is Wilson's score interval, which
stays inside [0, 1] and is honest for rates near 0 or 1 and few runs.
"""

from __future__ import annotations

import io
import math
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stsmc_pin.result import write_text_atomic
from stsmc_pin.sweep.runs import METRIC_COLUMNS
from stsmc_pin.sweep.spec import Sweep

if TYPE_CHECKING:
    from stsmc_pin.sweep.engine import SweepResult

#: Standard normal quantile of a two-sided 95 % interval.
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson's score interval of a binomial proportion.

    Args:
        successes: Successes, ``0 <= successes <= n``.
        n: Trials; 0 gives ``(0, 1)``.
        z: Normal quantile of the confidence level (1.96: 95 %).

    Returns:
        ``(low, high)``, both in [0, 1].
    """
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _number(text: str) -> float | None:
    try:
        x = float(text)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def succeeded(row: Mapping[str, str], success_bound: float | None) -> bool:
    """Whether a run succeeded (see the module docstring)."""
    if row["status"] != "completed":
        return False
    if success_bound is None:
        return True
    err = _number(row.get("max_error_max", ""))
    return err is not None and err <= success_bound


def summarize(sweep: Sweep, rows: Mapping[int, Mapping[str, str]]) -> dict[str, Any]:
    """The summary of a sweep's rows (JSON-ready).

    Returns:
        ``runs`` (planned), ``recorded``, ``counts`` by status, per metric
        of the completed runs ``n``, ``min``, ``median``, ``p95``, ``max``,
        and ``success``: ``count``, ``n``, ``rate``, ``ci95`` (Wilson),
        ``definition``.
    """
    counts = Counter(r["status"] for r in rows.values())
    completed = [r for r in rows.values() if r["status"] == "completed"]
    stats: dict[str, Any] = {}
    for column in METRIC_COLUMNS:
        xs = [x for x in (_number(r[column]) for r in completed) if x is not None]
        if xs:
            arr = np.array(xs)
            stats[column] = {
                "n": len(xs),
                "min": float(arr.min()),
                "median": float(np.median(arr)),
                "p95": float(np.percentile(arr, 95)),
                "max": float(arr.max()),
            }
        else:
            stats[column] = {"n": 0, "min": None, "median": None, "p95": None, "max": None}
    n = len(rows)
    k = sum(succeeded(r, sweep.success_bound) for r in rows.values())
    low, high = wilson_interval(k, n)
    definition = "status completed"
    if sweep.success_bound is not None:
        definition += f" and max |e| after t_steady <= {sweep.success_bound:g} rad"
    return {
        "runs": sweep.n_runs,
        "recorded": n,
        "counts": dict(sorted(counts.items())),
        "metrics": stats,
        "success": {
            "count": k,
            "n": n,
            "rate": k / n if n else None,
            "ci95": [low, high],
            "interval": "Wilson score",
            "definition": definition,
        },
    }


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


def _draw(sweep: Sweep, rows: Sequence[Mapping[str, str]], out: Path) -> dict[str, Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from stsmc_pin.figures import save_figure

    files: dict[str, Path] = {}
    ok = [r for r in rows if _number(r["rms_error_max"]) is not None]
    if not ok:
        return files
    y = np.array([_number(r["rms_error_max"]) for r in ok], dtype=float)
    success = np.array([succeeded(r, sweep.success_bound) for r in ok])
    positive = y[y > 0]
    log = positive.size == y.size and positive.size > 0 and positive.max() > 10 * positive.min()

    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    bins: Any = np.geomspace(positive.min(), positive.max(), 30) if log else 30
    ax.hist(y, bins=bins, color="C0", alpha=0.8)
    if log:
        ax.set_xscale("log")
    ax.set_xlabel("rms_error_max: worst joint's RMS error after t_steady [rad]")
    ax.set_ylabel("runs")
    ax.set_title(f"{len(ok)} runs with a value of {sweep.n_runs}")
    files["hist_rms_error_max"] = save_figure(fig, out / "hist_rms_error_max.png")

    for column in sweep.columns:
        texts = [r[column] for r in ok]
        values = [_number(t) for t in texts]
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        if all(v is not None for v in values):
            x = np.array(values, dtype=float)
            if np.all(x > 0) and x.max() > 100 * x.min():  # e.g. a log-uniform draw
                ax.set_xscale("log")
        else:  # strings or vectors: one position per distinct value
            labels = sorted(set(texts))
            x = np.array([labels.index(t) for t in texts], dtype=float)
            ax.set_xticks(range(len(labels)), labels, rotation=20, fontsize="small")
        ax.scatter(x[success], y[success], s=10, color="C0", label="success")
        ax.scatter(x[~success], y[~success], s=10, color="C3", label="no success")
        if log:
            ax.set_yscale("log")
        ax.set_xlabel(column)
        ax.set_ylabel("rms_error_max [rad]")
        ax.legend(fontsize="small")
        name = f"scatter_{_safe(column)}"
        files[name] = save_figure(fig, out / f"{name}.png")
    return files


def write_outputs(
    sweep: Sweep, result: SweepResult, out: Path, *, figures: bool = True
) -> dict[str, Path]:
    """Write summary.json and the figures into ``out``; return every output file."""
    from stsmc_pin.sweep.engine import summary_json

    files = {"sweep": out / "sweep.toml", "runs": out / "runs.csv"}
    files["summary"] = write_text_atomic(out / "summary.json", summary_json(result.summary))
    if figures:
        files.update(_draw(sweep, list(result.rows.values()), out))
    return files


def summary_text(summary: Mapping[str, Any]) -> str:
    """One line: counts, success rate with its interval, median of the RMS error."""
    buffer = io.StringIO()
    counts = ", ".join(f"{k} {v}" for k, v in summary["counts"].items()) or "no runs"
    s = summary["success"]
    buffer.write(f"{summary['recorded']} of {summary['runs']} runs ({counts})")
    if s["rate"] is not None:
        lo, hi = s["ci95"]
        buffer.write(f"; success {s['rate']:.1%} (95 % CI {lo:.1%} to {hi:.1%})")
    rms = summary["metrics"]["rms_error_max"]
    if rms["median"] is not None:
        buffer.write(f"; rms_error_max median {rms['median']:.3g} rad, p95 {rms['p95']:.3g} rad")
    return buffer.getvalue()
