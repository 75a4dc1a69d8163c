"""Running a sweep on an executor: a local process pool, a Dask cluster, or this process.

:func:`run_sweep` submits the runs not yet in ``runs.csv`` to an executor,
appends each row as its run finishes, and writes the summary and figures at
the end. Executors:

* ``executor=None, workers=1``: every run in this process, one after another;
* ``executor=None, workers=N``, or a :class:`LocalPool`: a local pool of N
  processes (:class:`concurrent.futures.ProcessPoolExecutor`) that the sweep manages:
  when a worker process dies (killed, out of memory) the runs it had in
  flight are run again, one at a time, in a new pool; a run whose worker
  dies twice is recorded with status ``"error"``;
* any :class:`concurrent.futures.Executor`, or a Dask
  ``distributed.Client`` (its :meth:`get_executor` is used): the runs are
  submitted to it; a Dask cluster itself reschedules the runs of a lost
  worker.

Ctrl-C cancels the runs not started and stops the local workers; the rows
written stay, and the same call continues where the sweep stopped.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, CancelledError, Executor, Future, wait
from concurrent.futures.process import BrokenProcessPool, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stsmc_pin.config.schema import tomllib
from stsmc_pin.errors import ConfigError, SweepError
from stsmc_pin.result import write_text_atomic
from stsmc_pin.sweep.runs import ERROR, METRIC_COLUMNS, RunRecord, RunsFile, RunTask, execute
from stsmc_pin.sweep.spec import Sweep, sweep_columns

#: Times the worker process running a run may die before the run is recorded as an error.
MAX_WORKER_DEATHS = 2
#: Runs kept in flight per worker: one running and one queued, so that a worker starts
#: its next run without waiting for this process to collect the last one.
RUNS_PER_WORKER = 2


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        sweep: The sweep.
        rows: Every row of runs.csv by run index (column to text), this
            call's and earlier calls' (resumed).
        records: This call's records by run index (metrics and results
            when asked for).
        summary: :func:`~stsmc_pin.sweep.report.summarize` of ``rows``.
        files: Output name to path (``runs``, ``summary``, ``sweep``, figures).
        ran: Runs run by this call.
        wall_time: Wall time of this call [s].
    """

    sweep: Sweep
    rows: dict[int, dict[str, str]]
    records: dict[int, RunRecord] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    ran: int = 0
    wall_time: float = 0.0


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _same_sweep(existing: Path, text: str) -> bool:
    try:
        with existing.open("rb") as handle:
            return bool(tomllib.load(handle) == tomllib.loads(text))
    except (OSError, tomllib.TOMLDecodeError):
        return False


def _prepare(out: Path, sweep: Sweep) -> None:
    """Create ``out`` with sweep.toml, or check that it holds this same sweep."""
    text = sweep.to_toml()
    marker = out / "sweep.toml"
    if marker.exists():
        if not _same_sweep(marker, text):
            raise ConfigError(
                f"{out}: holds a different sweep (its sweep.toml differs from this one); "
                "give another --out, or remove the folder to start again"
            )
        return
    if (out / "runs.csv").exists():
        raise ConfigError(f"{out}: has a runs.csv but no sweep.toml; give another --out")
    write_text_atomic(marker, text)


def _ignore_sigint() -> None:
    # Local workers leave Ctrl-C to the parent, which cancels and stops them;
    # SIGTERM (how the parent stops them) ends them, whatever handler they forked with.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class LocalPool:
    """A pool of local worker processes that :func:`run_sweep` replaces when a worker dies.

    :func:`run_sweep` makes one for its call when given no executor; pass
    one as ``executor`` to share it between sweeps (close it after, or use
    it as a context manager). Workers ignore Ctrl-C: the sweep cancels the
    runs not started and stops the workers.

    Args:
        workers: Worker processes; default one per core.
    """

    def __init__(self, workers: int | None = None) -> None:
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1:
            raise ConfigError(f"workers: expected an integer >= 1, got {workers!r}")
        self.pool = self._new()
        self._warm = False

    def _new(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, initializer=_ignore_sigint)

    def warm_up(self, sweep: Sweep) -> None:
        """Compile the law and the plant in this process once, before the workers start.

        Forked workers then inherit the compiled code instead of each loading it.
        """
        if self._warm:
            return
        self._warm = True
        tables = sweep.run_tables(sweep.values(0))
        sim = dict(tables.get("simulation", {}))
        sim["duration"] = 0.01
        execute(RunTask(0, {**tables, "simulation": sim}, str(sweep.base_dir)))  # never raises

    def renew(self) -> None:
        """Stop the workers and start new ones (after a worker died)."""
        self.stop()
        self.pool = self._new()

    def stop(self) -> None:
        """Cancel what has not started and terminate the workers."""
        # Terminate: a run in flight is lost anyway, and waiting for it would
        # make Ctrl-C take a whole run.
        processes = dict(getattr(self.pool, "_processes", None) or {})
        self.pool.shutdown(wait=False, cancel_futures=True)
        for process in processes.values():
            if process.is_alive():
                process.terminate()
        for process in processes.values():
            process.join(timeout=5.0)

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class _Inline(Executor):
    """Runs each submitted call at once, in this process."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        future: Future[Any] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: B036 - KeyboardInterrupt must reach the caller
            if isinstance(exc, KeyboardInterrupt):
                raise
            future.set_exception(exc)
        return future


def _as_executor(executor: Any) -> tuple[Executor, int]:
    """A concurrent.futures executor and how many runs to keep in flight on it."""
    if hasattr(executor, "get_executor") and hasattr(executor, "nthreads"):  # a Dask Client
        threads = sum(dict(executor.nthreads()).values()) or 1
        return executor.get_executor(pure=False), RUNS_PER_WORKER * threads
    if not callable(getattr(executor, "submit", None)):
        raise ConfigError(
            f"executor: expected a concurrent.futures.Executor or a dask Client, "
            f"got {type(executor).__name__}"
        )
    workers = getattr(executor, "_max_workers", None) or default_workers()
    return executor, RUNS_PER_WORKER * int(workers)


def _progress_bar(total: int, initial: int, enabled: bool | None) -> Any:
    from tqdm import tqdm

    show = sys.stderr.isatty() if enabled is None else enabled
    return tqdm(
        total=total, initial=initial, disable=not show, unit="run", file=sys.stderr, delay=0.5
    )


def run_sweep(
    sweep: Sweep,
    out_dir: str | os.PathLike[str] | None = None,
    *,
    executor: Any = None,
    workers: int | None = None,
    keep_runs: bool = False,
    keep_metrics: bool = False,
    progress: bool | None = None,
    figures: bool = True,
    on_record: Callable[[RunRecord], None] | None = None,
) -> SweepResult:
    """Run a sweep, appending each run's row to ``out_dir/runs.csv`` as it finishes.

    Rerunning with the same ``out_dir`` runs only the runs not in runs.csv;
    a folder holding a different sweep is refused.

    Args:
        sweep: The sweep.
        out_dir: Output folder (runs.csv, summary.json, sweep.toml, figures,
            ``runs/<index>/run.npz`` with ``keep_runs``); None: nothing is
            written and every run is run.
        executor: A :class:`LocalPool`, a :class:`concurrent.futures.Executor`
            or a Dask ``Client``; None: ``workers`` local processes.
        workers: Local worker processes when ``executor`` is None; default
            one per core; 1 runs in this process.
        keep_runs: Write each run's run.npz (needs ``out_dir``).
        keep_metrics: Keep every metric of each run in the records.
        progress: A progress bar with ETA on stderr; None: when stderr is a
            terminal.
        figures: Write the figures (with ``out_dir``).
        on_record: Called with each record as its row is written.

    Returns:
        The rows, this call's records, the summary and the files written.

    Raises:
        ConfigError: ``out_dir`` holds a different sweep, or a bad executor
            or worker count.
        SweepError: The executor broke or lost runs; the rows written stay
            and rerunning continues.
        KeyboardInterrupt: Ctrl-C; the rows written stay.
    """
    from stsmc_pin.sweep.report import summarize, write_outputs

    wall0 = time.perf_counter()
    out = None if out_dir is None else Path(out_dir)
    if keep_runs and out is None:
        raise ConfigError("keep_runs: needs an output folder")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError(f"workers: expected an integer >= 1, got {workers!r}")
    columns = sweep_columns(sweep, METRIC_COLUMNS)
    runs_file, done = _open_runs(sweep, out, columns)
    todo = deque(i for i in range(sweep.n_runs) if i not in done)
    local, owned, pool, window = _executor_for(executor, workers, sweep, len(todo))
    bar = _progress_bar(sweep.n_runs, len(done), progress)
    rows = _Rows(sweep, columns, out, runs_file, dict(done), bar, on_record)
    tasks = _Tasks(sweep, keep_runs, keep_metrics)
    try:
        lost = _Driver(pool, window, local, tasks, rows).run(todo)
    except BaseException:
        if local is not None:
            local.renew() if not owned else local.stop()
        raise
    finally:
        bar.close()
        if owned and local is not None:
            local.stop()
        if runs_file is not None:
            runs_file.close()
    result = SweepResult(sweep, dict(sorted(rows.rows.items())), rows.records)
    result.ran = len(rows.records)
    result.summary = summarize(sweep, result.rows)
    if out is not None:
        result.files = write_outputs(sweep, result, out, figures=figures)
    result.wall_time = time.perf_counter() - wall0
    if lost:
        raise SweepError(
            f"{len(lost)} runs were lost (cancelled or their worker connection closed); "
            "the rows written are kept: rerun the same sweep to continue"
        )
    return result


def _open_runs(
    sweep: Sweep, out: Path | None, columns: list[str]
) -> tuple[RunsFile | None, dict[int, dict[str, str]]]:
    """The runs file of ``out`` (created, or checked to hold this sweep) and its rows."""
    if out is None:
        return None, {}
    if sweep.cases is not None:
        raise ConfigError("out_dir: a sweep of listed cases runs in memory only")
    out.mkdir(parents=True, exist_ok=True)
    _prepare(out, sweep)
    runs_file = RunsFile(out / "runs.csv", columns)
    return runs_file, runs_file.open()


def _executor_for(
    executor: Any, workers: int | None, sweep: Sweep, n_todo: int
) -> tuple[LocalPool | None, bool, Executor, int]:
    """``(local pool or None, whether this call owns it, executor, runs kept in flight)``."""
    local: LocalPool | None = None
    owned = False
    if isinstance(executor, LocalPool):
        local = executor
    elif executor is None:
        n = default_workers() if workers is None else workers
        if n > 1 and n_todo > 1:
            local, owned = LocalPool(min(n, n_todo)), True
    if local is not None:
        if n_todo:
            local.warm_up(sweep)
        return local, owned, local.pool, RUNS_PER_WORKER * local.workers
    if executor is None:
        return None, False, _Inline(), 1
    return (None, False, *_as_executor(executor))


@dataclass
class _Tasks:
    """The task of each run of a sweep."""

    sweep: Sweep
    keep_runs: bool
    keep_metrics: bool

    def __call__(self, i: int) -> RunTask:
        tables = self.sweep.run_tables(self.sweep.values(i))
        return RunTask(i, tables, str(self.sweep.base_dir), self.keep_runs, self.keep_metrics)


@dataclass
class _Rows:
    """Where each finished run goes: its row (runs.csv or memory), its run.npz, the bar."""

    sweep: Sweep
    columns: list[str]
    out: Path | None
    runs_file: RunsFile | None
    rows: dict[int, dict[str, str]]
    bar: Any
    on_record: Callable[[RunRecord], None] | None
    records: dict[int, RunRecord] = field(default_factory=dict)

    def record(self, rec: RunRecord) -> None:
        """Write ``rec``'s row (and run.npz when kept), then tell the caller."""
        cells = [
            rec.index,
            *self.sweep.cells(self.sweep.values(rec.index)),
            rec.status,
            *(rec.values[c] for c in METRIC_COLUMNS),
            rec.message,
            f"{rec.wall_s:.3f}",
        ]
        if rec.result is not None and self.out is not None:
            rec.result.save(self.out / "runs" / f"{rec.index:06d}" / "run.npz")
            rec.result = None  # saved: do not hold every run in memory
        if self.runs_file is not None:
            self.rows[rec.index] = self.runs_file.append(cells)
        else:
            from stsmc_pin.sweep.runs import format_row

            row = _parse_line(format_row(cells))
            self.rows[rec.index] = dict(zip(self.columns, row, strict=True))
        self.records[rec.index] = rec
        self.bar.update(1)
        if self.on_record is not None:
            self.on_record(rec)


class _Driver:
    """Keeps runs in flight on an executor and records them as they finish.

    A local pool whose worker died is replaced: its runs in flight are run
    again one at a time, and a run whose worker dies
    :data:`MAX_WORKER_DEATHS` times is recorded as an error. On another
    executor a broken pool stops the sweep, and a cancelled run or a closed
    connection loses the run (a rerun runs it).
    """

    def __init__(
        self,
        pool: Executor,
        window: int,
        local: LocalPool | None,
        task: Callable[[int], RunTask],
        rows: _Rows,
    ) -> None:
        self.pool, self.window, self.local = pool, window, local
        self.task, self.record = task, rows.record
        self.deaths: Counter[int] = Counter()
        self.isolate: deque[int] = deque()  # runs whose worker died: retried one at a time
        self.pending: dict[Future[RunRecord], int] = {}
        self.lost: list[int] = []

    def run(self, todo: deque[int]) -> list[int]:
        """Run ``todo``; return the runs lost."""
        pending, isolate = self.pending, self.isolate
        try:
            while todo or pending or isolate:
                limit = 1 if isolate else self.window
                while len(pending) < limit and (isolate or todo):
                    queue = isolate if isolate else todo
                    i = queue.popleft()
                    try:
                        pending[self.pool.submit(execute, self.task(i))] = i
                    except BrokenProcessPool:  # a worker died since the last wait
                        queue.appendleft(i)
                        self._after_break()
                        limit = 1 if isolate else self.window
                if not pending:
                    continue
                finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                broken = False
                for future in finished:
                    broken |= self._collect(future, pending.pop(future))
                if broken:
                    self._after_break()
        except BaseException:
            for future in pending:
                future.cancel()
            raise
        return self.lost

    def _collect(self, future: Future[RunRecord], i: int) -> bool:
        """Record run ``i`` from its finished future; True if the pool broke."""
        try:
            rec = future.result()
        except BrokenProcessPool:
            if self.local is None:
                self.lost.append(i)
            else:
                self._worker_died(i)
            return True
        except CancelledError:
            self.lost.append(i)
            return False
        except Exception as exc:
            # execute() never raises: this is the executor. Dask's KilledWorker
            # means the run killed its workers; anything else (a closed
            # connection) loses the run, which a rerun runs again.
            if type(exc).__name__ == "KilledWorker":
                message = f"its worker processes died ({_one_line(exc)})"
                self.record(RunRecord(i, ERROR, dict.fromkeys(METRIC_COLUMNS), message, 0.0))
            else:
                self.lost.append(i)
            return False
        if rec.status == "interrupted":  # a worker saw Ctrl-C: stop here
            raise KeyboardInterrupt
        self.record(rec)
        return False

    def _worker_died(self, i: int) -> None:
        self.deaths[i] += 1
        if self.deaths[i] >= MAX_WORKER_DEATHS:
            self.record(_died(i, self.deaths[i]))
        else:
            self.isolate.append(i)

    def _after_break(self) -> None:
        """A broken local pool: collect its failed futures, then start a new pool."""
        if self.local is None:
            raise SweepError(
                "the executor broke (a worker process died); the rows written are kept: "
                "rerun the same sweep to continue"
            )
        # Every future of a broken pool fails: collect them, then start a new pool.
        for future in list(self.pending):
            i = self.pending.pop(future)
            try:
                self.record(future.result())
            except Exception:
                self.deaths[i] += 1
                self.isolate.append(i)
        self.local.renew()
        self.pool = self.local.pool


def _one_line(exc: BaseException) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def _died(index: int, times: int) -> RunRecord:
    return RunRecord(
        index,
        ERROR,
        dict.fromkeys(METRIC_COLUMNS),
        f"the worker process running it died {times} times (killed, or out of memory)",
        0.0,
    )


def _parse_line(line: str) -> list[str]:
    import csv

    return next(csv.reader([line]))


def summary_json(summary: Mapping[str, Any]) -> str:
    """The summary as JSON text."""
    return json.dumps(summary, indent=2, allow_nan=False) + "\n"
