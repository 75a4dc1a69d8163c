"""The paper's six figures of a run, one PNG each, drawn with matplotlib (Agg).

``positions.png`` (q vs q_ref), ``errors.png`` (e), ``velocities.png`` (v vs
v_ref), ``velocity_errors.png`` (de), ``torques.png`` (tau) and
``sliding_surfaces.png`` (s): one subplot per joint, titled, with units and
legends, so each file reads on its own. Figures are drawn on the Agg canvas
directly (no pyplot state, no display) and written atomically. A line is
drawn from at most a few samples per pixel column, the minimum and maximum
of each (:func:`decimate_for_drawing`), so peaks and chattering bands stay.

A run with a task-space reference (:mod:`stsmc_pin.cartesian`) also gets
``task_errors.png``: its frame's position error (x, y, z and distance) [m]
and orientation error [rad].
"""

from __future__ import annotations

import gc
import io
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator
from matplotlib.transforms import blended_transform_factory

from stsmc_pin.errors import ParameterError
from stsmc_pin.png import encode_rgb
from stsmc_pin.result import Result, write_with
from stsmc_pin.task_space import TaskErrors, result_task_errors

#: Resolution of the PNGs [dots per inch] and width of every figure [in].
DPI = 110
FIG_WIDTH = 8.0
#: zlib level of the joint figures' PNGs (opaque RGB): level 6, PIL's and
#: matplotlib's default, takes 1.3x the time of 3 for a file 12 % smaller.
PNG_COMPRESSION = 3
#: Where the joint figures' y labels sit: their right edge, as a fraction of
#: the figure's width (0.3 in; tick labels of up to 8 characters fit beside it).
YLABEL_X = 0.0375
#: File stem -> (title, y label, quantity, reference quantity or None).
FIGURES: dict[str, tuple[str, str, str, str | None]] = {
    "positions": ("Joint positions and reference", "position [rad]", "q", "q_ref"),
    "errors": ("Position tracking error e = q - q_ref", "e [rad]", "e", None),
    "velocities": ("Joint velocities and reference", "velocity [rad/s]", "v", "v_ref"),
    "velocity_errors": ("Velocity error de = v - v_ref", "de [rad/s]", "de", None),
    "torques": ("Applied joint torques", "tau [N m]", "tau", None),
    "sliding_surfaces": ("Sliding variables s", "s [rad/s]", "s", None),
}
#: The task-space figure, for a run whose reference moves a frame.
TASK_FIGURE = "task_errors"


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


def decimate_for_drawing(
    t: np.ndarray, y: np.ndarray, columns: int
) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``y(t)`` a line drawing ``columns`` pixels wide can show.

    The samples are cut into ``columns`` runs of consecutive samples (one per
    pixel column when ``t`` is evenly spaced); of each run the minimum and
    the maximum are kept, in time order, and so are the first and last
    sample. Peaks, the global minimum and maximum and a chattering band
    are drawn as with every sample. A line of at most ``4 columns`` samples,
    or one with a non-finite value, is returned as it is.

    Args:
        t: Sample times [s], shape (N,).
        y: Values, shape (N,).
        columns: Width of the drawing [pixels], >= 1.

    Returns:
        ``(t_kept, y_kept)``: views or copies of ``t`` and ``y`` at the kept samples.
    """
    n = y.shape[0]
    per = -(-n // max(1, columns))  # samples per column, rounded up
    if n <= 4 * columns or per < 3 or not np.all(np.isfinite(y)):
        return t, y
    rows = -(-n // per)
    padded = np.empty(rows * per)
    padded[:n] = y
    padded[n:] = y[-1]  # the last run repeats its last sample: its extremes stay in range
    runs = padded.reshape(rows, per)
    start = np.arange(rows) * per
    kept = np.concatenate([start + runs.argmin(axis=1), start + runs.argmax(axis=1), [0, n - 1]])
    kept = np.unique(np.minimum(kept, n - 1))
    return t[kept], y[kept]


class _Figures:
    """One figure with a subplot per joint, redrawn for each of :data:`FIGURES`.

    Building the subplots, their ticks and texts costs more than drawing the
    lines, so the six figures of a run share one figure whose lines, labels
    and titles change between saves. What they all show (the frames, the
    time axes, the subplot titles) is drawn once and kept as pixels
    (:meth:`png`); each figure then draws only its y axes, lines, legend and
    title over a copy of them.
    """

    def __init__(self, result: Result) -> None:
        self.result = result
        nv = result.nv
        height = 1.0 + 2.2 * nv
        # Fixed margins [in]: constrained layout would draw every figure twice.
        # Drawn at the PNGs' resolution, so saving reuses the renderer and its text layouts.
        self.fig = Figure(figsize=(FIG_WIDTH, height), dpi=DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        bottom, top, gap = 0.5, 1.0, 0.5  # [in]: x label, suptitle, between subplots
        self.title_y = 1.0 - 0.1 / height  # the suptitle's top, 0.1 in below the edge
        axes_height = (height - bottom - top - gap * (nv - 1)) / nv
        self.fig.subplots_adjust(
            left=0.11,
            right=0.98,
            bottom=bottom / height,
            top=1.0 - top / height,
            hspace=gap / axes_height,
        )
        self.axes = self.fig.subplots(nv, 1, sharex=True, squeeze=False)[:, 0]
        self.lines: list[Line2D] = []
        self.refs: list[Line2D | None] = [None] * nv
        self.zeros: list[Line2D | None] = [None] * nv
        for j, ax in enumerate(self.axes):
            self.lines.append(ax.plot([], [], lw=1.2)[0])
            # An explicit y keeps matplotlib from placing each title by the ticks' extent.
            ax.set_title(f"joint {j + 1}: {result.joint_names[j]}", fontsize="medium", y=1.0)
            ax.grid(True, alpha=0.3)
            # A fixed place for the y label, near the figure's left edge, spares
            # measuring every tick label to place it.
            ax.yaxis.set_label_coords(
                YLABEL_X,
                0.5,
                transform=blended_transform_factory(self.fig.transFigure, ax.transAxes),
            )
            # At most 6 y ticks: tick labels are most of what each figure draws anew.
            ax.yaxis.set_major_locator(MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10]))
        self.axes[-1].set_xlabel("time [s]")
        self.axes[-1].set_xlim(float(result.t[0]), float(result.t[-1]) if result.t.size else 1.0)
        self.columns = int(FIG_WIDTH * DPI)
        self._background: Any = None
        self._legend: Any = None
        self._title: Any = None

    def draw(self, name: str) -> Figure:
        title, ylabel, quantity, ref = FIGURES[name]
        result = self.result
        y = getattr(result, quantity)
        y_ref = getattr(result, ref) if ref else None
        for j, ax in enumerate(self.axes):
            main = self.lines[j]
            main.set_data(*decimate_for_drawing(result.t, y[:, j], self.columns))
            main.set_label(f"{quantity} (simulated)")
            ref_line, zero = self.refs[j], self.zeros[j]
            if y_ref is not None:
                if ref_line is None:
                    ref_line = self.refs[j] = ax.plot([], [], "--", lw=1.0, color="C1")[0]
                ref_line.set_data(*decimate_for_drawing(result.t, y_ref[:, j], self.columns))
                ref_line.set_label(f"{ref} (reference)")
            elif ref_line is not None:
                ref_line.remove()
                self.refs[j] = None
            wants_zero = ref is None and quantity in ("e", "de", "s")
            if wants_zero and zero is None:
                self.zeros[j] = ax.axhline(0.0, color="0.6", lw=0.6)
            elif not wants_zero and zero is not None:
                zero.remove()
                self.zeros[j] = None
            ax.set_ylabel(ylabel)
            ax.relim(visible_only=True)
            ax.autoscale_view(scalex=False)
        # Every subplot has the same lines: one legend, on the first, says what they are.
        self._legend = self.axes[0].legend(loc="upper right", fontsize="small")
        self._title = self.fig.suptitle(f"{title}\n({_subtitle(result)})", y=self.title_y, va="top")
        return self.fig

    def _draw_shared(self) -> None:
        """Draw what every figure shows (frames, time axes, subplot titles); keep its pixels."""
        canvas = self.canvas
        hidden = [
            *(ax.yaxis for ax in self.axes),
            *(line for ax in self.axes for line in ax.lines),
            *(spine for ax in self.axes for spine in ax.spines.values()),
        ]
        for artist in hidden:
            artist.set_visible(False)
        if self._legend is not None:
            self._legend.set_visible(False)
        if self._title is not None:
            self._title.set_visible(False)
        canvas.draw()
        self._background = canvas.copy_from_bbox(self.fig.bbox)
        for artist in hidden:
            artist.set_visible(True)
        for text in (self._legend, self._title):
            if text is not None:
                text.set_visible(True)

    def png(self, name: str) -> bytes:
        """:meth:`draw` of ``name`` rendered as PNG bytes (the shared pixels drawn once)."""
        fig = self.draw(name)
        if self._background is None:
            self._draw_shared()
        canvas = self.canvas
        canvas.restore_region(self._background)
        # Axes order as in a full draw: axis (grid, ticks, labels), lines, spines, legend.
        for ax in self.axes:
            ax.get_ylim()  # applies a pending autoscale
            ax.draw_artist(ax.yaxis)
            for line in sorted(ax.lines, key=lambda a: a.get_zorder()):
                ax.draw_artist(line)
            for spine in ax.spines.values():
                ax.draw_artist(spine)
        self.axes[0].draw_artist(self._legend)
        fig.draw_artist(self._title)
        return encode_rgb(np.asarray(canvas.buffer_rgba()), dpi=DPI, level=PNG_COMPRESSION)


def draw_figure(result: Result, name: str) -> Figure:
    """One of :data:`FIGURES` as a matplotlib figure (one subplot per joint).

    Each line is drawn from :func:`decimate_for_drawing` of its samples.
    """
    return _Figures(result).draw(name)


def draw_task_errors(result: Result, errors: TaskErrors | None = None) -> Figure:
    """The task-space error figure: the frame's position error and orientation error.

    Args:
        result: A run whose reference is task-space.
        errors: Its errors, if already computed (default: from ``result``).

    Raises:
        ParameterError: The run's reference is joint-space (no frame).
    """
    if errors is None:
        errors = result_task_errors(result)
    if errors is None:
        raise ParameterError(
            f"{TASK_FIGURE}: the run's reference is joint-space; only a task-space one "
            "(kind 'cartesian' or 'circle') has a frame to plot"
        )
    fig = Figure(figsize=(FIG_WIDTH, 5.4), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)
    columns = int(FIG_WIDTH * DPI)
    t = result.t
    for i, axis in enumerate("xyz"):
        top.plot(*decimate_for_drawing(t, errors.position[:, i], columns), lw=1.0, label=axis)
    top.plot(*decimate_for_drawing(t, errors.position_norm, columns), "k", lw=1.2, label="distance")
    top.set_ylabel("position error [m]")
    top.set_title(f"frame {errors.frame}: p - p_ref (world frame)", fontsize="medium")
    bottom.plot(
        *decimate_for_drawing(t, errors.orientation, columns), lw=1.2, label="angle of R_ref^T R"
    )
    bottom.set_ylabel("orientation error [rad]")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    fig.suptitle(f"Task-space tracking error\n({_subtitle(result)})")
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = DPI) -> Path:
    """Render ``fig`` as PNG and write it to ``path`` atomically."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return _write_png(buffer.getvalue(), Path(path))


def write_figures(
    result: Result, out_dir: str | os.PathLike[str], names: Sequence[str] | None = None
) -> list[Path]:
    """Write the paper's six figures (or ``names`` among :data:`FIGURES`) into ``out_dir``.

    With ``names`` None, a run with a task-space reference also gets
    :data:`TASK_FIGURE`; ``names`` may list it too.

    Returns:
        The PNG paths, in :data:`FIGURES` order, then the task figure.

    Raises:
        ParameterError: A name not in :data:`FIGURES` (nor the task figure),
            or the task figure asked of a joint-space run.
    """
    out = Path(out_dir)
    known = [*FIGURES, TASK_FIGURE]
    chosen = list(FIGURES) if names is None else list(names)
    unknown = [n for n in chosen if n not in known]
    if unknown:
        raise ParameterError(f"names: unknown {unknown}; known: {', '.join(known)}")
    errors = result_task_errors(result) if names is None or TASK_FIGURE in chosen else None
    if names is None and errors is not None:
        chosen.append(TASK_FIGURE)
    joint = [n for n in chosen if n != TASK_FIGURE]
    paths = []
    with _collection_paused():
        figures = _Figures(result) if joint else None
        for name in chosen:
            if name == TASK_FIGURE:
                paths.append(save_figure(draw_task_errors(result, errors), out / f"{name}.png"))
            else:
                assert figures is not None
                paths.append(_write_png(figures.png(name), out / f"{name}.png"))
    return paths


@contextmanager
def _collection_paused() -> Iterator[None]:
    """No garbage collection inside the block (it resumes as it was after).

    Building the figures allocates tens of thousands of objects, enough to
    start a full collection of the whole process (numba, Pinocchio and
    matplotlib hold some 300,000 objects): it costs more than a figure and
    frees nothing of them.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _write_png(data: bytes, path: Path) -> Path:
    def writer(handle: IO[Any]) -> None:
        handle.write(data)

    return write_with(path, writer)
