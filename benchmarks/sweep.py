"""Sweep throughput: runs per second of 5 s Panda runs at 1 kHz on each executor.

Usage: ``python benchmarks/sweep.py [--runs N] [--repeat R] [--duration S] [--no-dask]``

Every mode runs the same ``--runs`` draws of one sweep (the Panda, fingers
locked, default sine, plant mass scale drawn per joint in [0.9, 1.2]):

- ``plain loop``: ``Experiment.from_dict(...).run()`` and the metrics, one
  run after another, no engine;
- ``engine, this process``: :func:`stsmc_pin.sweep.run_sweep` with
  ``workers=1`` (the runs in this process);
- ``local pool, 1 / 2 workers``: a :class:`stsmc_pin.sweep.LocalPool`;
- ``dask, 2 workers``: a Dask ``LocalCluster`` of 2 worker processes (one
  thread each) on 127.0.0.1, through its ``Client``; ``quiet``: the same
  with the Dask configuration :data:`QUIET_DASK` (the workers' profiler off,
  the cluster's periodic monitors slower);
- ``2 plain loops, no engine``: two processes, each a plain loop over every
  other run (no per-run round trip): the ceiling of these runs on this
  machine, which the 2-worker rows are read against;
- ``machine, 1 / 2 processes``: the machine's own ceiling: ``--runs`` times
  the same pure-Python arithmetic (about as long as one run, no I/O), one
  after another in this process, then over a pool of 2 processes. Its ratio
  is what 2 processes can give here for code that uses no memory.

The engine modes write ``runs.csv`` (one appended, fsynced row per run) and
``summary.json`` into a fresh temporary folder, as ``stsmc-pin sweep`` does;
the figures, drawn once at the end of a sweep, are left out.

What a sweep of thousands of runs sees is its steady state, so that is what
the throughput measures: pools and the cluster are started, and each worker
warmed (the law and the plant compiled or loaded, the robot's meshes
checked), before the timed repeats, with their start-up printed apart; and
``runs/s`` counts the runs that finish between the first ``workers`` and the
last ``workers`` completions of a sweep (which leaves out the first runs and
the idle tail of the last ones). ``runs/s, whole`` is the plain count over
the whole sweep's wall time. Modes run interleaved, their order rotated from
one repeat to the next, and every figure is the median over the repeats.

The per-run overhead of an executor, per run:

- ``overhead``: ``workers / runs/s`` minus the mean of the runs' own wall
  time (``run`` is their median): what a run slot costs beyond the run (the
  result's trip back, the next run's submission, a worker waiting for it);
- ``parent CPU``: this process's CPU time outside the runs (submitting,
  pickling, writing rows; for Dask its client, connected only for the Dask
  rows' sweeps);
- ``worker CPU``: the worker processes' CPU time outside the runs (for Dask
  also their nannies' and the scheduler's), from ``psutil``.

The Dask cluster runs in a process of its own (a ``LocalCluster`` runs its
scheduler in the process that makes it, where its thread would slow down the
runs of the in-process modes); this process holds only the ``Client``.

The load average (``os.getloadavg``) is printed before and after: on a
shared machine the ratios mean something only when this benchmark gets the
cores (see docs/performance.md for how it was run).
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from _common import PANDA_FINGERS, load_average, print_table

from stsmc_pin.config import Experiment
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.sweep import LocalPool, RunRecord, RunTask, Sweep, execute, run_sweep


@functools.lru_cache(maxsize=8)
def panda_sweep(runs: int, duration: float) -> Sweep:
    """``runs`` draws on the Panda at 1 kHz for ``duration`` seconds each."""
    return Sweep.from_dict(
        {
            "robot": {"example": "panda", "locked_joints": list(PANDA_FINGERS)},
            "simulation": {"duration": duration, "rate": 1000.0},
            "sweep": {
                "samples": runs,
                "seed": 1,
                "vary": {"plant.mass_scale": {"uniform": [0.9, 1.2]}},
            },
        }
    )


#: Loop length of :func:`spin`: about as long as one 5 s Panda run on the development machine.
SPIN_LOOPS = 3_000_000


def spin(loops: int = SPIN_LOOPS) -> None:
    """Pure-Python integer arithmetic: CPU only, no I/O."""
    total = 0
    for i in range(loops):
        total += i * i % 7


@dataclass
class Run:
    """One finished run: its own wall and CPU time [s] (the same fields as a RunRecord)."""

    wall_s: float
    cpu_s: float


@dataclass
class Mode:
    """A way to run a sweep.

    Attributes:
        name: Its row's name.
        workers: Runs in flight at once.
        run: ``run(sweep, done)`` runs the sweep, calls ``done()`` as each run
            finishes and returns the runs (None for the machine's rows).
        pids: The worker processes (their CPU is read before and after).
        in_process: Whether the runs' CPU time is this process's.
        startup: Seconds to start and warm it.
        before: Called before each timed sweep, untimed (connects a client).
        after: Called after each timed sweep, untimed.
    """

    name: str
    workers: int
    run: Callable[[Sweep, Callable[..., None]], Sequence[Run | RunRecord] | None]
    pids: Callable[[], list[int]] = list
    in_process: bool = False
    startup: float | None = None
    before: Callable[[], None] = lambda: None
    after: Callable[[], None] = lambda: None
    samples: list[dict[str, float]] = field(default_factory=list)


def _timed_run(sweep: Sweep, i: int) -> tuple[float, Run]:
    """Run ``i`` of ``sweep`` as a plain loop would: its finish time and its own times."""
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    result = Experiment.from_dict(sweep.run_tables(sweep.values(i)), sweep.base_dir).run(
        progress=False
    )
    compute_metrics(result)
    now = time.perf_counter()  # CLOCK_MONOTONIC: the same clock in every process
    return now, Run(now - wall0, time.thread_time() - cpu0)


def plain_loop(sweep: Sweep, done: Callable[[], None] = lambda: None) -> list[Run]:
    """``Experiment.from_dict(...).run()`` and the metrics of every run, one after another."""
    runs = []
    for i in range(sweep.n_runs):
        runs.append(_timed_run(sweep, i)[1])
        done()
    return runs


def engine(executor: Any = None, workers: int | None = None) -> Callable[..., list[RunRecord]]:
    """:func:`run_sweep` on ``executor`` into a fresh folder (runs.csv and summary.json)."""

    def run(sweep: Sweep, done: Callable[[], None]) -> list[RunRecord]:
        with tempfile.TemporaryDirectory(prefix="sweep-bench-") as out:
            result = run_sweep(
                sweep,
                Path(out) / "sweep",
                executor=executor,
                workers=workers,
                progress=False,
                figures=False,
                on_record=lambda _: done(),
            )
        return list(result.records.values())

    return run


def _cpu(pids: Sequence[int]) -> float:
    """User + system CPU time of these processes [s] (0 without psutil)."""
    try:
        import psutil
    except ImportError:  # pragma: no cover - psutil comes with distributed
        return 0.0
    total = 0.0
    for pid in pids:
        times = psutil.Process(pid).cpu_times()
        total += times.user + times.system
    return total


def steady_rate(stamps: Sequence[float], workers: int) -> float:
    """Runs per second finishing after the first ``workers`` and up to the last ``workers``."""
    s = sorted(stamps)
    n = len(s)
    if n - 2 * workers < 2:
        return n / s[-1]
    return (n - 2 * workers) / (s[n - workers - 1] - s[workers - 1])


def measure(mode: Mode, sweep: Sweep) -> None:
    """Run ``mode`` once on ``sweep``; append its figures to ``mode.samples``."""
    mode.before()
    pids = mode.pids()
    stamps: list[float] = []
    workers0, parent0 = _cpu(pids), time.process_time()
    t0 = time.perf_counter()
    runs = mode.run(
        sweep, lambda t=None: stamps.append((time.perf_counter() if t is None else t) - t0)
    )
    wall = time.perf_counter() - t0
    parent, workers = time.process_time() - parent0, _cpu(pids) - workers0
    mode.after()
    n = len(stamps)
    sample = {"wall": wall, "rate": steady_rate(stamps, mode.workers), "whole": n / wall}
    if runs:
        inside = sum(r.cpu_s for r in runs)
        sample["run"] = statistics.median(r.wall_s for r in runs)
        sample["run_cpu"] = statistics.median(r.cpu_s for r in runs)
        sample["overhead"] = mode.workers / sample["rate"] - statistics.fmean(
            r.wall_s for r in runs
        )
        sample["parent_cpu"] = (parent - (inside if mode.in_process else 0.0)) / n
        if pids:
            sample["worker_cpu"] = (workers - inside) / n
    mode.samples.append(sample)


def local_pool(n: int, tiny: Sweep) -> tuple[Mode, Callable[[], None]]:
    """A started and warmed :class:`LocalPool` of ``n`` workers."""
    t0 = time.perf_counter()
    pool = LocalPool(n)
    run_sweep(tiny, executor=pool, progress=False)  # warms, forks and starts the workers
    mode = Mode(
        f"local pool, {n} workers",
        n,
        engine(pool),
        pids=lambda: list(pool.pool._processes or {}),
        startup=time.perf_counter() - t0,
    )
    return mode, pool.stop


def _serve_cluster(addresses: Any, stop: Any, config: dict[str, Any]) -> None:
    """Run a ``LocalCluster`` of 2 single-threaded worker processes until ``stop`` is set."""
    import dask
    from distributed import LocalCluster

    with (
        dask.config.set(config),
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
    ):
        addresses.put(cluster.scheduler_address)
        stop.wait()


#: Dask configuration of the ``quiet`` row. By default a worker's statistical profiler
#: samples the running thread every 10 ms (taking the GIL from the run), and every
#: process of the cluster wakes every 20 ms (event-loop tick), 100 ms (memory monitor)
#: and 500 ms (system monitor): some 13 % of a core for an idle 2-worker cluster here.
QUIET_DASK = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def dask_cluster(
    tiny: Sweep, name: str = "dask, 2 workers", config: dict[str, Any] | None = None
) -> tuple[Mode, Callable[[], None]]:
    """A started ``LocalCluster`` of 2 worker processes and a client of it, each worker warmed.

    The cluster (its scheduler, nannies and workers) runs in a process of its
    own: a ``LocalCluster`` made here would run its scheduler's thread in this
    process, where it would take the GIL from the in-process modes' runs. For
    the same reason the client is connected only for the Dask mode's sweeps.
    """
    import multiprocessing

    from distributed import Client

    t0 = time.perf_counter()
    context = multiprocessing.get_context("spawn")
    addresses, stop = context.Queue(), context.Event()
    server = context.Process(target=_serve_cluster, args=(addresses, stop, config or {}))
    server.start()
    address = addresses.get(timeout=120)
    with Client(address) as client:
        # Every worker compiles or loads the law and checks the meshes once, as its first
        # run would.
        client.run(execute, RunTask(0, tiny.run_tables(tiny.values(0)), str(tiny.base_dir)))
        workers = list(client.run(os.getpid).values())
    # The scheduler and the nannies run in the server process, which starts the workers.
    assert server.pid is not None
    pids = [*workers, server.pid]
    clients: list[Any] = []

    def run(sweep: Sweep, done: Callable[..., None]) -> list[RunRecord]:
        return engine(clients[0])(sweep, done)

    def disconnect() -> None:
        while clients:
            clients.pop().close()

    mode = Mode(
        name,
        2,
        run,
        pids=lambda: pids,
        before=lambda: clients.append(Client(address)),
        after=disconnect,
    )
    mode.startup = time.perf_counter() - t0

    def close() -> None:
        disconnect()
        stop.set()
        server.join(timeout=60)

    return mode, close


def machine_modes() -> tuple[list[Mode], Callable[[], None]]:
    """The ceiling rows: :func:`spin` in this process, and over a pool of 2 processes."""
    spinners = ProcessPoolExecutor(2)
    list(spinners.map(spin, [1000, 1000]))  # started before the timed repeats

    def serial(sweep: Sweep, done: Callable[..., None]) -> None:
        for _ in range(sweep.n_runs):
            spin()
            done()

    def pool(sweep: Sweep, done: Callable[..., None]) -> None:
        futures: list[Future[None]] = [spinners.submit(spin) for _ in range(sweep.n_runs)]
        for future in futures:
            future.add_done_callback(lambda _: done())
        for future in futures:
            future.result()

    modes = [Mode("machine, 1 process", 1, serial), Mode("machine, 2 processes", 2, pool)]
    return modes, spinners.shutdown


def _loop_share(runs: int, duration: float, first: int) -> list[tuple[float, Run]]:
    """Every other run of :func:`panda_sweep` from ``first``: (finish time, run), no engine."""
    sweep = panda_sweep(runs, duration)
    return [_timed_run(sweep, i) for i in range(first, runs, 2)]


def two_plain_loops(duration: float) -> tuple[Mode, Callable[[], None]]:
    """The workload's own ceiling: 2 processes, each a plain loop over half the runs.

    No engine and no round trip per run: its ratio to the plain loop is what
    two processes give for these runs on this machine.
    """
    loopers = ProcessPoolExecutor(2)
    list(loopers.map(_loop_share, [2, 2], [0.01, 0.01], [0, 1]))  # forks warm, checks meshes

    def run(sweep: Sweep, done: Callable[..., None]) -> list[Run]:
        shares = loopers.map(_loop_share, [sweep.n_runs] * 2, [duration] * 2, [0, 1])
        runs = []
        for stamp, r in (x for share in list(shares) for x in share):
            done(stamp)
            runs.append(r)
        return runs

    mode = Mode("2 plain loops, no engine", 2, run, pids=lambda: list(loopers._processes or {}))
    return mode, loopers.shutdown


def median(mode: Mode, key: str) -> float | None:
    """The median of ``key`` over ``mode``'s repeats, None when it has none."""
    values = [s[key] for s in mode.samples if key in s]
    return statistics.median(values) if values else None


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x * 1e3:.3g}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=24, help="runs per sweep (24)")
    parser.add_argument("--repeat", type=int, default=3, help="timed repeats per mode (3)")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated s per run (5)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask cluster")
    args = parser.parse_args()

    load_before = load_average()
    sweep = panda_sweep(args.runs, args.duration)
    tiny = panda_sweep(4, 0.01)
    closers: list[Callable[[], Any]] = []
    modes = [
        Mode("plain loop", 1, plain_loop, in_process=True),
        Mode("engine, this process", 1, engine(workers=1), in_process=True),
    ]
    try:
        for n in (1, 2):
            mode, close = local_pool(n, tiny)
            modes.append(mode)
            closers.append(close)
        if not args.no_dask:
            for name, config in (
                ("dask, 2 workers", None),
                ("dask, 2 workers, quiet", QUIET_DASK),
            ):
                mode, close = dask_cluster(tiny, name, config)
                modes.append(mode)
                closers.append(close)
        ceiling, close = machine_modes()
        modes += ceiling
        closers.append(close)
        plain_loop(tiny)  # warms this process too
        mode, close = two_plain_loops(args.duration)
        modes.insert(2, mode)
        closers.append(close)
        for r in range(args.repeat):
            k = r % len(modes)
            for mode in modes[k:] + modes[:k]:
                measure(mode, sweep)
    finally:
        for close in reversed(closers):
            close()
    load_after = load_average()

    by_name = {m.name: m for m in modes}

    def rate(name: str, key: str = "rate") -> float:
        value = median(by_name[name], key)
        assert value is not None
        return value

    machine = rate("machine, 2 processes") / rate("machine, 1 process")
    loops = "2 plain loops, no engine"
    rows = []
    for m in modes:
        if m in ceiling:
            x_machine = rate(m.name) / rate("machine, 1 process")
            rows.append(
                [m.name, m.workers, "-", "-", f"{x_machine:.3g} (x 1 process)"] + ["-"] * 10
            )
            continue
        x_plain = rate(m.name) / rate("plain loop")
        x_one = rate(m.name) / rate("local pool, 1 workers")
        rows.append(
            [
                m.name,
                m.workers,
                rate(m.name),
                x_plain,
                x_one,
                f"{x_one / machine:.2f}" if m.workers == 2 else "-",
                f"{rate(m.name) / rate(loops):.2f}" if m.workers == 2 else "-",
                rate(m.name, "whole"),
                rate(m.name, "whole") / rate("local pool, 1 workers", "whole"),
                _ms(median(m, "run")),
                _ms(median(m, "run_cpu")),
                _ms(median(m, "overhead")),
                _ms(median(m, "parent_cpu")),
                _ms(median(m, "worker_cpu")),
                "-" if m.startup is None else f"{m.startup:.2f}",
            ]
        )
    print(
        f"{sweep.n_runs} runs of {args.duration:g} s on the Panda at 1 kHz, median of "
        f"{args.repeat} repeats; {os.cpu_count()} CPUs; load average before {load_before}, "
        f"after {load_after}"
    )
    print_table(
        [
            "mode",
            "workers",
            "runs/s",
            "x plain loop",
            "x 1-worker pool",
            "of the machine's 2-process ratio",
            "of 2 plain loops",
            "runs/s, whole",
            "x 1-worker pool, whole",
            "run [ms]",
            "run CPU [ms]",
            "overhead per run [ms]",
            "parent CPU per run [ms]",
            "worker CPU per run [ms]",
            "start-up [s]",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
