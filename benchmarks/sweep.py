"""Sweep throughput: runs per second of 5 s Panda runs at 1 kHz on each executor.

Usage: ``python benchmarks/sweep.py [--runs N] [--repeat R] [--duration S] [--no-dask]``

Every mode runs the same ``--runs`` draws of one sweep (the Panda, fingers
locked, default sine, plant mass scale drawn per joint in [0.9, 1.2]):

- ``plain loop``: ``Experiment.from_dict(...).run()`` and the metrics, one
  run after another, no engine;
- ``engine, this process``: :func:`stsmc_pin.sweep.run_sweep` with
  ``workers=1`` (the runs in this process, rows formatted, summary made);
- ``local pool, 1 / 2 workers``: a :class:`stsmc_pin.sweep.LocalPool`;
- ``dask, 2 workers``: a Dask ``LocalCluster`` of 2 worker processes (one
  thread each) on 127.0.0.1, through its ``Client``.

- ``machine, 1 / 2 processes``: the machine's own ceiling, measured in the
  same run: ``--runs`` times the same pure-Python arithmetic (about as long
  as one run, no I/O, no memory traffic), one after another in this process,
  then split over a pool of 2 processes. Its ratio is what 2 processes can
  give here, whatever the executor: the 2-worker rows are judged against it.

Pools and the cluster are started, and warmed by one untimed sweep, before
the timed repeats (their start-up is printed apart); the modes' repeats are
interleaved so the machine's load hits them alike, and each figure is the
median over repeats. The per-run overhead of an executor is the worker
time not spent inside the runs: ``(wall x workers - sum of the runs' own
wall_s) / runs`` (submitting, pickling, the result's trip back, idle
workers at the end of a sweep). The load average (``os.getloadavg``) is
printed before and after: on a shared machine the ratios mean something
only when it stays well below the number of cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from _common import PANDA_FINGERS, print_table

from stsmc_pin.config import Experiment
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.sweep import LocalPool, Sweep, run_sweep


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


#: Loop length of :func:`spin`: about 0.3 s of one core, as long as one 5 s Panda run.
SPIN_LOOPS = 3_000_000


def spin(loops: int = SPIN_LOOPS) -> int:
    """Pure-Python integer arithmetic: CPU only, no I/O, no memory traffic."""
    total = 0
    for i in range(loops):
        total += i * i % 7
    return total


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f}, {five:.2f}, {fifteen:.2f} (1, 5, 15 min)"


def plain_loop(sweep: Sweep) -> None:
    for i in range(sweep.n_runs):
        result = Experiment.from_dict(sweep.run_tables(sweep.values(i)), sweep.base_dir).run(
            progress=False
        )
        compute_metrics(result)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8, help="runs per sweep (8)")
    parser.add_argument("--repeat", type=int, default=3, help="timed repeats per mode (3)")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated s per run (5)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask cluster")
    args = parser.parse_args()

    load_before = _load()
    sweep = panda_sweep(args.runs, args.duration)
    tiny = panda_sweep(4, 0.01)  # starts and warms pools and workers
    closers: list[Callable[[], Any]] = []
    modes: dict[str, tuple[int, Callable[[Sweep], Any]]] = {
        "plain loop": (1, plain_loop),
        "engine, this process": (1, lambda s: run_sweep(s, workers=1, progress=False)),
    }
    startup: dict[str, float] = {}
    for n in (1, 2):
        t0 = time.perf_counter()
        pool = LocalPool(n)
        run_sweep(tiny, executor=pool, progress=False)  # starts and warms the workers
        startup[f"local pool, {n} workers"] = time.perf_counter() - t0
        closers.append(pool.stop)
        modes[f"local pool, {n} workers"] = (
            n,
            lambda s, pool=pool: run_sweep(s, executor=pool, progress=False),
        )
    if not args.no_dask:
        from distributed import Client, LocalCluster

        t0 = time.perf_counter()
        cluster = LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        client = Client(cluster)
        run_sweep(tiny, executor=client, progress=False)
        startup["dask, 2 workers"] = time.perf_counter() - t0
        closers += [client.close, cluster.close]
        modes["dask, 2 workers"] = (2, lambda s: run_sweep(s, executor=client, progress=False))
    spinners = ProcessPoolExecutor(2)
    list(spinners.map(spin, [1000, 1000]))  # started before the timed repeats
    closers.append(spinners.shutdown)
    ceiling = {
        "machine, 1 process": (1, lambda s: [spin() for _ in range(s.n_runs)]),
        "machine, 2 processes": (2, lambda s: list(spinners.map(spin, [SPIN_LOOPS] * s.n_runs))),
    }
    modes.update(ceiling)
    plain_loop(tiny)  # warms this process too

    walls: dict[str, list[float]] = {name: [] for name in modes}
    overheads: dict[str, list[float]] = {name: [] for name in modes}
    try:
        for _ in range(args.repeat):
            for name, (workers, fn) in modes.items():
                t0 = time.perf_counter()
                out = fn(sweep)
                wall = time.perf_counter() - t0
                walls[name].append(wall)
                # Worker time beyond the runs themselves (their own wall_s), per run.
                records = getattr(out, "records", None)
                inside = sum(r.wall_s for r in records.values()) if records else wall
                overheads[name].append((wall * workers - inside) / sweep.n_runs)
    finally:
        for close in reversed(closers):
            close()

    load_after = _load()
    median = {name: statistics.median(w) for name, w in walls.items()}
    machine = median["machine, 1 process"] / median["machine, 2 processes"]
    one = median["local pool, 1 workers"]
    plain = median["plain loop"]
    rows = []
    for name, (workers, _) in modes.items():
        if name in ceiling:
            ratio = median["machine, 1 process"] / median[name]
            rows.append([name, workers, "-", "-", f"{ratio:.3g} (x 1 process)", "-", "-", "-"])
            continue
        rows.append(
            [
                name,
                workers,
                sweep.n_runs / median[name],
                plain / median[name],
                one / median[name],
                f"{one / median[name] / machine:.2f}" if workers == 2 else "-",
                statistics.median(overheads[name]) * 1e3
                if name not in ("plain loop", *ceiling)
                else "-",
                f"{startup[name]:.2f}" if name in startup else "-",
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
            "overhead per run [ms]",
            "start-up [s]",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
