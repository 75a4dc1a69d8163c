"""Peak memory of a logged run and how it grows with the simulated duration.

Usage: ``python benchmarks/memory.py [--robot NAME] [--rate HZ] [--durations S ...]``

Each duration runs in a fresh Python process: the paper's 2-link case by
default (BF-STA with the default discretization, paper reference and
disturbance) at 10 kHz, logged by :func:`stsmc_pin.simulate.simulate`. The
table gives the peak of the memory traced by ``tracemalloc`` during the run
(numpy arrays included), the growth of the process's peak resident set
(``ru_maxrss``), both after a warm-up run of 10 samples that loads the
compiled code (its own RSS growth, a fixed cost of the process, is printed
above the table), the size of the returned result's arrays, and the traced
peak per logged sample, next to the logged bytes per sample
``8 (8 nv + 1)`` (t plus eight (N, nv) arrays of float64). A run whose peak
per sample stays flat as the duration grows is linear in the duration.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tracemalloc

from _common import ROBOT_NAMES, load_robot, print_table


def child(robot_name: str, rate: float, duration: float) -> dict[str, float]:
    """Run one logged simulation in this process and measure it."""
    from stsmc_pin.control import make_controller
    from stsmc_pin.disturbance import make_disturbance
    from stsmc_pin.reference import SineReference, make_reference

    robot = load_robot(robot_name)
    controller = make_controller("bf-sta", robot, 1.0 / rate)
    if robot_name == "2-link":
        reference = make_reference("paper", robot.nv)
        disturbance = make_disturbance("paper", robot.nv)
    else:
        reference = SineReference(0.3, 0.5, offset=robot.home(), nv=robot.nv)
        disturbance = None
    # Warm-up: load the compiled code (a fixed cost of the process, not of the log).
    rss_start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    simulate_run(make_controller("bf-sta", robot, 1.0 / rate), reference, disturbance, 10 / rate)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    result = simulate_run(controller, reference, disturbance, duration)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    arrays = sum(
        getattr(result, name).nbytes
        for name in ("t", "q", "v", "q_ref", "v_ref", "tau", "s", "k1", "k2")
    )
    return {
        "samples": float(result.t.shape[0]),
        "status": result.status,  # type: ignore[dict-item]
        "traced_peak": float(peak),
        "rss_growth": float(rss1 - rss0) * 1024.0,  # ru_maxrss is in kB on Linux
        "result_bytes": float(arrays),
        "nv": float(robot.nv),
        "warmup_rss": float(rss0 - rss_start) * 1024.0,
    }


def simulate_run(controller: object, reference: object, disturbance: object, duration: float):  # type: ignore[no-untyped-def]
    from stsmc_pin.simulate import simulate

    return simulate(
        controller,  # type: ignore[arg-type]
        reference,  # type: ignore[arg-type]
        duration=duration,
        disturbance=disturbance,  # type: ignore[arg-type]
        progress=False,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="2-link", choices=ROBOT_NAMES)
    parser.add_argument("--rate", type=float, default=10_000.0, help="control rate [Hz]")
    parser.add_argument(
        "--durations", type=float, nargs="+", default=[7.5, 15.0, 30.0, 60.0], help="[s]"
    )
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.robot, args.rate, args.durations[0])))
        return

    rows, warmups = [], []
    for duration in args.durations:
        out = subprocess.run(
            [sys.executable, __file__, "--child", "--robot", args.robot, "--rate", str(args.rate)]
            + ["--durations", str(duration)],
            check=True,
            capture_output=True,
            text=True,
        )
        m = json.loads(out.stdout.strip().splitlines()[-1])
        n, nv = m["samples"], int(m["nv"])
        warmups.append(m["warmup_rss"] / 1e6)
        rows.append(
            [
                duration,
                int(n),
                m["status"],
                m["traced_peak"] / 1e6,
                m["rss_growth"] / 1e6,
                m["result_bytes"] / 1e6,
                m["traced_peak"] / n,
                8 * (8 * nv + 1),
            ]
        )
    print(f"{args.robot} (BF-STA, default discretization) at {args.rate:g} Hz, logged")
    print(f"warm-up (compiled code loaded): {min(warmups):.0f}-{max(warmups):.0f} MB of RSS")
    print_table(
        [
            "duration [s]",
            "samples",
            "status",
            "traced peak [MB]",
            "peak RSS growth [MB]",
            "result arrays [MB]",
            "traced peak / sample [B]",
            "logged B / sample",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
