"""The paper's six figures of a run, one PNG each, drawn with matplotlib (Agg).

``positions.png`` (q vs q_ref), ``errors.png`` (e), ``velocities.png`` (v vs
v_ref), ``velocity_errors.png`` (de), ``torques.png`` (tau) and
``sliding_surfaces.png`` (s): one subplot per joint, titled, with units and
legends, so each file reads on its own. Figures are drawn on the Agg canvas
directly (no pyplot state, no display) and written atomically.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from stsmc_pin.errors import ParameterError
from stsmc_pin.result import Result, write_with

#: File stem -> (title, y label, quantity, reference quantity or None).
FIGURES: dict[str, tuple[str, str, str, str | None]] = {
    "positions": ("Joint positions and reference", "position [rad]", "q", "q_ref"),
    "errors": ("Position tracking error e = q - q_ref", "e [rad]", "e", None),
    "velocities": ("Joint velocities and reference", "velocity [rad/s]", "v", "v_ref"),
    "velocity_errors": ("Velocity error de = v - v_ref", "de [rad/s]", "de", None),
    "torques": ("Applied joint torques", "tau [N m]", "tau", None),
    "sliding_surfaces": ("Sliding variables s", "s [rad/s]", "s", None),
}


def _subtitle(result: Result) -> str:
    meta = result.meta
    # The configuration's kind ("bf-sta") reads better than a class name.
    kind = (meta.get("config") or {}).get("controller", {}).get("kind")
    parts = [str(kind or meta.get("controller", "controller"))]
    surface = (meta.get("controller_params") or {}).get("surface", {})
    if isinstance(surface, dict) and surface.get("surface"):
        parts.append(f"{surface['surface']} surface")
    if meta.get("discretization"):
        parts.append(str(meta["discretization"]))
    if meta.get("rate_hz"):
        parts.append(f"{float(meta['rate_hz']):g} Hz")
    if result.status != "completed":
        parts.append(result.status.upper())
    return ", ".join(parts)


def draw_figure(result: Result, name: str) -> Figure:
    """One of :data:`FIGURES` as a matplotlib figure (one subplot per joint)."""
    title, ylabel, quantity, ref = FIGURES[name]
    nv = result.nv
    fig = Figure(figsize=(8.0, 1.0 + 2.2 * nv), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nv, 1, sharex=True, squeeze=False)[:, 0]
    y = getattr(result, quantity)
    y_ref = getattr(result, ref) if ref else None
    for j, ax in enumerate(axes):
        ax.plot(result.t, y[:, j], label=f"{quantity} (simulated)", lw=1.2)
        if y_ref is not None:
            ax.plot(result.t, y_ref[:, j], "--", label=f"{ref} (reference)", lw=1.0)
        if ref is None and quantity in ("e", "de", "s"):
            ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylabel(ylabel)
        ax.set_title(f"joint {j + 1}: {result.joint_names[j]}", fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{title}\n({_subtitle(result)})")
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = 110) -> Path:
    """Render ``fig`` as PNG and write it to ``path`` atomically."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)

    def writer(handle: IO[Any]) -> None:
        handle.write(buffer.getvalue())

    return write_with(path, writer)


def write_figures(
    result: Result, out_dir: str | os.PathLike[str], names: Sequence[str] | None = None
) -> list[Path]:
    """Write the paper's six figures (or ``names`` among :data:`FIGURES`) into ``out_dir``.

    Returns:
        The PNG paths, in :data:`FIGURES` order.

    Raises:
        ParameterError: A name not in :data:`FIGURES`.
    """
    out = Path(out_dir)
    chosen = list(FIGURES) if names is None else list(names)
    unknown = [n for n in chosen if n not in FIGURES]
    if unknown:
        raise ParameterError(f"names: unknown {unknown}; known: {', '.join(FIGURES)}")
    paths = []
    for name in chosen:
        fig = draw_figure(result, name)
        paths.append(save_figure(fig, out / f"{name}.png"))
    return paths
