"""Where the time of ``stsmc-pin run`` goes: simulation, metrics, figures, page, run.npz.

Usage: ``python benchmarks/run_outputs.py [--config TOML] [--duration S] [--repeat N] [--cold] [--pages]``

Runs the experiment of a configuration (by default the Panda example,
``examples/panda_waypoints.toml``, stretched to 15 s) and times each stage of
what ``stsmc-pin run`` does after parsing its configuration, in the order it
does it: the simulation, ``run.npz``, the metrics (computed and written),
the six figures and the replay page, each a median over ``--repeat`` runs
(wall and process CPU time). It then prints the size of the files written,
and, with ``--pages``, the replay page's size for the example arms.

Those stages run warm: the modules are imported and each stage has run once.
``--cold`` also times them as one ``stsmc-pin run`` meets them, in fresh
processes (``--repeat`` of them): each stage's first call, with the imports
of matplotlib and meshcat it brings, in the order the command makes them.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import load_average, print_table, timed

from stsmc_pin.config import Experiment
from stsmc_pin.metrics import compute_metrics, write_metrics

ROOT = Path(__file__).resolve().parents[1]
#: Runs whose replay page size is reported: an example configuration (or,
#: for a robot with repeated meshes, a configuration table) and a duration [s].
PAGE_CASES: tuple[tuple[str | dict, float | None], ...] = (
    ("examples/paper_2link.toml", None),
    ("examples/ur5_sine.toml", None),
    ("examples/ur5_cartesian.toml", None),
    ("examples/panda_waypoints.toml", None),
    ("examples/panda_waypoints.toml", 15.0),
    ("examples/panda_circle.toml", None),
    ("examples/so101_sine.toml", None),
    ({"robot": {"example": "allegro_right_hand"}, "controller": {"kind": "ct-pd"}}, 3.0),
)


def stages(experiment: Experiment, out: Path) -> dict[str, tuple[float, float]]:
    """One ``stsmc-pin run``'s stages: name -> (wall [s], cpu [s])."""
    times: dict[str, tuple[float, float]] = {}
    wall, cpu, result = timed(lambda: experiment.run(progress=False))
    times["simulation"] = (wall, cpu)
    wall, cpu, _ = timed(lambda: result.save(out / "run.npz"))  # type: ignore[attr-defined]
    times["run.npz"] = (wall, cpu)
    wall, cpu, _ = timed(
        lambda: write_metrics(compute_metrics(result), out / "metrics.json")  # type: ignore[arg-type]
    )
    times["metrics"] = (wall, cpu)

    def figures() -> None:
        from stsmc_pin.figures import write_figures

        write_figures(result, out)  # type: ignore[arg-type]

    def page() -> None:
        from stsmc_pin.replay import export_html

        export_html(result, out / "replay.html")  # type: ignore[arg-type]

    wall, cpu, _ = timed(figures)
    times["figures"] = (wall, cpu)
    wall, cpu, _ = timed(page)
    times["page"] = (wall, cpu)
    return times


def _cold_child(config: Path, duration: float) -> None:
    """In a fresh process: the stages once, as ``stsmc-pin run`` meets them; prints them as JSON."""
    import json

    experiment = Experiment.from_toml(config).with_changes({"simulation": {"duration": duration}})
    with tempfile.TemporaryDirectory() as tmp:
        print(json.dumps(stages(experiment, Path(tmp))))


def cold_runs(config: Path, duration: float, repeat: int) -> list[dict[str, tuple[float, float]]]:
    """:func:`stages` in ``repeat`` fresh processes (imports and first calls included)."""
    import json

    runs = []
    for _ in range(repeat):
        done = subprocess.run(
            [sys.executable, __file__, "--config", str(config), "--duration", str(duration),
             "--cold-child"],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        runs.append(json.loads(done.stdout.splitlines()[-1]))
    return runs


def _table(runs: list[dict[str, tuple[float, float]]]) -> list[list[str]]:
    """Rows of stage medians, then the writing stages' total (all but the simulation)."""
    names = list(runs[0])
    rows = []
    for name in names:
        wall = statistics.median(r[name][0] for r in runs)
        cpu = statistics.median(r[name][1] for r in runs)
        rows.append([name, f"{wall:.3f}", f"{cpu:.3f}"])
    writing = [n for n in names if n != "simulation"]
    total_w = statistics.median(sum(r[n][0] for n in writing) for r in runs)
    total_c = statistics.median(sum(r[n][1] for n in writing) for r in runs)
    rows.append(["writing (all but the simulation)", f"{total_w:.3f}", f"{total_c:.3f}"])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=ROOT / "examples/panda_waypoints.toml")
    parser.add_argument("--duration", type=float, default=15.0, help="simulated time [s] (15)")
    parser.add_argument("--repeat", type=int, default=5, help="runs per stage (5)")
    parser.add_argument("--pages", action="store_true", help="also the page size of each example")
    parser.add_argument("--cold", action="store_true", help="also the stages in fresh processes")
    parser.add_argument("--cold-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.cold_child:
        _cold_child(args.config, args.duration)
        return

    print(f"load average before: {load_average()}")
    experiment = Experiment.from_toml(args.config).with_changes(
        {"simulation": {"duration": args.duration}}
    )
    experiment.run(progress=False)  # load the compiled code once, outside the timings
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for _ in range(args.repeat):
            runs.append(stages(experiment, out))
        sizes = {p.name: p.stat().st_size for p in sorted(out.iterdir())}
    print(
        f"{args.config.name}, {args.duration:g} s simulated, "
        f"{experiment.robot.nv} joints; medians of {args.repeat} runs (warm)"
    )
    print_table(["stage", "wall [s]", "cpu [s]"], _table(runs))
    if args.cold:
        print()
        print(f"the same in {args.repeat} fresh processes (imports and first calls included)")
        print_table(
            ["stage", "wall [s]", "cpu [s]"],
            _table(cold_runs(args.config, args.duration, args.repeat)),
        )
    print()
    print_table(
        ["file", "size [kB]"], [[name, f"{size / 1e3:.1f}"] for name, size in sizes.items()]
    )
    if args.pages:
        from stsmc_pin.replay import export_html

        print()
        page_rows = []
        with tempfile.TemporaryDirectory() as tmp:
            for config, duration in PAGE_CASES:
                if isinstance(config, str):
                    exp = Experiment.from_toml(ROOT / config)
                    label = config
                else:
                    exp = Experiment.from_dict(config)
                    label = f"{config['robot']['example']} ({config['controller']['kind']})"
                if duration is not None:
                    exp = exp.with_changes({"simulation": {"duration": duration}})
                path = export_html(exp.run(progress=False), Path(tmp) / "replay.html")
                seconds = exp.config["simulation"]["duration"]
                page_rows.append([label, f"{seconds:g}", f"{path.stat().st_size / 1e6:.2f}"])
        print_table(["configuration", "duration [s]", "replay.html [MB]"], page_rows)
    print(f"load average after: {load_average()}")


if __name__ == "__main__":
    main()
