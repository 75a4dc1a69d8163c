"""One run of a sweep (what a worker executes) and the runs.csv file it ends in.

:func:`execute` is the function sent to the workers: it builds the run's
:class:`~stsmc_pin.config.Experiment` from plain tables, simulates it and
returns a :class:`RunRecord`; any exception becomes a record with status
``"error"`` and the message, so one bad draw never stops a sweep.

:class:`RunsFile` appends one row per finished run with a single ``write``
on a file opened in append mode, followed by ``fsync``: a crash leaves at
worst a partial last line, which :meth:`RunsFile.open` drops.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stsmc_pin.config import Experiment
from stsmc_pin.errors import ConfigError, StsmcError
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.result import Result

#: Metric columns of runs.csv: worst joint of each metric [rad, rad, N m, N m].
METRIC_COLUMNS = ("rms_error_max", "max_error_max", "peak_torque_max", "chattering_max")
#: Status of a run that raised.
ERROR = "error"


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run (plain data: it travels to other processes).

    Attributes:
        index: The run's index in the sweep.
        tables: The run's experiment tables.
        base_dir: Folder that relative paths of ``tables`` resolve from.
        keep_result: Return the :class:`~stsmc_pin.result.Result` too.
        keep_metrics: Return every metric (:func:`~stsmc_pin.metrics.compute_metrics`).
    """

    index: int
    tables: dict[str, Any]
    base_dir: str
    keep_result: bool = False
    keep_metrics: bool = False


@dataclass
class RunRecord:
    """What a worker returns for one run.

    Attributes:
        index: The run's index.
        status: The result's status (``"completed"``, ``"diverged"``, ...)
            or ``"error"``.
        values: :data:`METRIC_COLUMNS` to a number or None.
        message: The run's message (why it stopped, or the error).
        wall_s: Wall time of the run in the worker [s].
        metrics: Every metric, when asked for.
        result: The run, when asked for.
        cpu_s: CPU time of the run in the worker's thread [s] (benchmarks
            tell the executor's own cost from the runs' with it).
    """

    index: int
    status: str
    values: dict[str, float | None]
    message: str
    wall_s: float
    metrics: dict[str, Any] | None = None
    result: Result | None = None
    cpu_s: float = 0.0


def _worst(values: Sequence[float | None] | None) -> float | None:
    if not values:
        return None
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return max(finite) if finite else None


def row_values(metrics: Mapping[str, Any]) -> dict[str, float | None]:
    """The worst joint of each metric of :data:`METRIC_COLUMNS`."""
    return {
        "rms_error_max": _worst(metrics.get("rms_error")),
        "max_error_max": _worst(metrics.get("max_error")),
        "peak_torque_max": _worst(metrics.get("peak_torque")),
        "chattering_max": _worst(metrics.get("chattering")),
    }


def execute(task: RunTask) -> RunRecord:
    """Build and simulate one run; never raises for a bad run (status ``"error"``)."""
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    try:
        experiment = Experiment.from_dict(task.tables, task.base_dir)
        result = experiment.run(progress=False)
        metrics = compute_metrics(result)
        values = row_values(metrics)
    except Exception as exc:  # one bad run is a row, not the end of the sweep
        text = str(exc) if isinstance(exc, StsmcError) else f"{type(exc).__name__}: {exc}"
        return RunRecord(
            task.index,
            ERROR,
            dict.fromkeys(METRIC_COLUMNS),
            " ".join(text.split()),
            time.perf_counter() - wall0,
            cpu_s=time.thread_time() - cpu0,
        )
    return RunRecord(
        task.index,
        result.status,
        values,
        "" if result.completed else " ".join(result.message.split()),
        time.perf_counter() - wall0,
        metrics if task.keep_metrics else None,
        result if task.keep_result else None,
        time.thread_time() - cpu0,
    )


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        return repr(float(value))  # the shortest text that reads back to the same float
    if isinstance(value, list):
        return "[" + ", ".join(_cell(v) for v in value) + "]"
    return str(value)


def format_row(cells: Sequence[Any]) -> str:
    """One CSV line (with its newline) of cells."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([_cell(c) for c in cells])
    return buffer.getvalue()


class RunsFile:
    """runs.csv: a header, then one row per finished run, appended atomically.

    Args:
        path: The file.
        columns: Its header.
    """

    def __init__(self, path: str | os.PathLike[str], columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = list(columns)
        self.rows: dict[int, dict[str, str]] = {}
        self._fd: int | None = None

    def open(self) -> dict[int, dict[str, str]]:
        """Open for appending; read the rows already there (a resumed sweep).

        Returns:
            Run index to its row (column to text).

        Raises:
            ConfigError: The file's header is not :attr:`columns`.
        """
        if self.path.exists() and self.path.stat().st_size > 0:
            data = self.path.read_bytes()
            if not data.endswith(b"\n"):  # a row cut by a crash: drop it
                data = data[: data.rfind(b"\n") + 1]
                with self.path.open("r+b") as handle:
                    handle.truncate(len(data))
            reader = csv.reader(io.StringIO(data.decode("utf-8")))
            header = next(reader, [])
            if header != self.columns:
                raise ConfigError(
                    f"{self.path}: its columns are not this sweep's "
                    f"({','.join(header[:4])}... vs {','.join(self.columns[:4])}...); "
                    "give another --out"
                )
            for cells in reader:
                if len(cells) != len(self.columns):
                    continue
                row = dict(zip(self.columns, cells, strict=True))
                self.rows.setdefault(int(row["run"]), row)
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        if fresh:
            self._write(format_row(self.columns))
        return dict(self.rows)

    def _write(self, line: str) -> None:
        assert self._fd is not None
        os.write(self._fd, line.encode("utf-8"))
        os.fsync(self._fd)

    def append(self, cells: Sequence[Any]) -> dict[str, str]:
        """Append one row (cells in :attr:`columns` order); return it as text."""
        line = format_row(cells)
        self._write(line)
        row = dict(zip(self.columns, next(csv.reader([line])), strict=True))
        self.rows[int(row["run"])] = row
        return row

    def close(self) -> None:
        """Close the file."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
