"""The ``stsmc-pin`` command.

One function per subcommand: ``_add_<name>(subparsers)`` declares its
arguments and ``cmd_<name>(args) -> int`` runs it. Bad arguments and any
:class:`~stsmc_pin.errors.StsmcError` print one line on stderr and exit with
status 2 (``--debug`` shows the traceback instead).

Subcommands:
    demo: the paper's 2-link case end to end (run, metrics, figures, the
        comparison of discretizations and baselines, replay page).
    run: one experiment configuration (TOML), with the same files as demo.
    compare: several controllers on one configuration, a metrics table.
    robots: the example robots that load as fixed-base arms.
    replay: a run.npz in meshcat, as a self-contained page or live.
    robustness: the paper's case under faults, where each variant stops converging.
    sweep: a parameter sweep or Monte Carlo study, on local processes or a Dask cluster.
    tune: robust gain tuning with Optuna, each trial a robust set on the sweep engine.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import traceback
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

from stsmc_pin import __version__, interrupts
from stsmc_pin.config import (
    Experiment,
    is_paper_case,
    json_schema,
    key_tables,
    output_bytes,
    paper_case_config,
    run_experiment,
    run_paper_case,
    write_experiment,
)
from stsmc_pin.control import CONTROLLERS
from stsmc_pin.control.sta import SCHEMES
from stsmc_pin.errors import (
    ModelProblemsError,
    ModelWarning,
    RenamedKeyWarning,
    RobotModelError,
    StsmcError,
    one_line,
)
from stsmc_pin.metrics import comparison_table, compute_metrics
from stsmc_pin.outputs import output_folder
from stsmc_pin.registry import load_plugins
from stsmc_pin.result import Result, write_text_atomic
from stsmc_pin.robot import RobotModel, example_urdf_path, list_example_robots

PROG = "stsmc-pin"
#: Default demo output folder.
DEMO_OUT = "stsmc-demo"
#: Exit status after Ctrl-C (128 + SIGINT, as a shell reports it); 143 after SIGTERM.
EXIT_INTERRUPTED = interrupts.EXIT_SIGINT
EXIT_TERMINATED = interrupts.EXIT_SIGTERM


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'")
    return value


def _out_dir(text: str) -> Path:
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}' is a file, expected a folder")
    return path


# ------------------------------------------------------------------- demo


def _add_demo(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "demo",
        parents=[common],
        help="run the paper's 2-link case: run.npz, metrics, figures, comparison, replay",
        description=(
            "Simulate the paper's 2-link case (q_ref = [sin(pi t), cos(pi t)], the paper's "
            "disturbance, q(0) = [0, 0]) with the BF-STA-TSMC, write run.npz, metrics.json, "
            "config.toml, the six figures, replay.html and comparison.md (the same case with "
            "other discretizations, rates and baselines), and print the comparison."
        ),
    )
    p.add_argument(
        "--out", type=_out_dir, default=Path(DEMO_OUT), help=f"output folder ({DEMO_OUT})"
    )
    p.add_argument("--rate", type=_positive_float, default=1000.0, help="control rate [Hz] (1000)")
    p.add_argument(
        "--discretization",
        choices=SCHEMES.names(),  # read when the parser is built: after the plugins load
        default=None,
        help="STA discretization (the controller package's default)",
    )
    p.add_argument("--duration", type=_positive_float, default=5.0, help="simulated time [s] (5)")
    p.set_defaults(func=cmd_demo)


#: The comparison of ``stsmc-pin demo``: (label, kind, discretization, rate [Hz]).
DEMO_VARIANTS: tuple[tuple[str, str, str | None, float], ...] = (
    ("BF-STA implicit 1 kHz", "bf-sta", "implicit", 1000.0),
    ("BF-STA explicit 1 kHz", "bf-sta", "explicit", 1000.0),
    ("BF-STA explicit 10 kHz", "bf-sta", "explicit", 10000.0),
    ("fixed-gain STA 1 kHz", "fixed-sta", None, 1000.0),
    ("computed-torque PD 1 kHz", "ct-pd", None, 1000.0),
    ("BF-STA implicit-dc 1 kHz", "bf-sta", "implicit-dc", 1000.0),
)


def cmd_demo(args: argparse.Namespace) -> int:
    """``stsmc-pin demo``: the paper's case, its files, and the comparison table.

    The files are swapped into ``--out`` together (:func:`~stsmc_pin.outputs.output_folder`).
    Ctrl-C or SIGTERM during the main run keeps its partial run; during the
    comparison, the main run's files without ``comparison.md``. Either way
    the command then exits with 130 or 143.
    """
    out: Path = args.out
    wall0 = time.perf_counter()
    main_exp = Experiment.from_dict(
        paper_case_config("bf-sta", args.rate, args.discretization, args.duration)
    )
    need = output_bytes(main_exp) + 100_000  # and comparison.md
    interrupted = False
    with output_folder(out, need_bytes=need, command="demo") as folder:
        outputs = write_experiment(main_exp, folder.path)
        interrupted = outputs.result.status == "interrupted"
        main_key = ("bf-sta", outputs.result.meta.get("discretization"), float(args.rate))
        rows = []
        for label, kind, discretization, rate in DEMO_VARIANTS:
            if interrupted:
                break
            if (kind, discretization, rate) == main_key:
                metrics = outputs.metrics  # the main run is one of the variants: reuse it
            else:
                result = run_paper_case(kind, rate, discretization, args.duration)
                interrupted = result.status == "interrupted"
                metrics = compute_metrics(result)
            rows.append((label, metrics))
        if not interrupted:
            table = comparison_table(rows, paper_case=True)
            header = (
                f"# The paper's 2-link case, {args.duration:g} s\n\n"
                "Same arm, reference, disturbance and plant (adaptive steps, the default "
                "tolerance) for every row; "
                "per-joint values are (q1, q2); a settle time is the time after which |e| stays "
                "below the bound. The paper claims q1 tracks within 0.12 s and q2 within 0.21 s.\n\n"
            )
            write_text_atomic(folder / "comparison.md", header + table)
    if interrupted:
        print(
            f"{PROG} demo: interrupted; wrote the main run ({outputs.result.status}) to {out}, "
            "no comparison",
            file=sys.stderr,
        )
        return interrupts.exit_status()
    print(table, end="")
    print(
        f"{PROG} demo: wrote {len(outputs.files) + 1} files to {out} in "
        f"{time.perf_counter() - wall0:.1f} s; main run {outputs.result.status}",
        file=sys.stderr,
    )
    return 0


# ------------------------------------------------------- run, compare, robots

#: Default output folder of ``run`` and ``compare``: ``<RUNS_OUT>/<config name>``.
RUNS_OUT = "stsmc-runs"


def _default_out(config: Path, out: Path | None) -> Path:
    return out if out is not None else Path(RUNS_OUT) / config.stem


def _worst_rms(metrics: dict[str, Any]) -> str:
    """``"worst RMS error after 1 s <value> rad (<joint>)"``, or why a run has none."""
    rms = metrics["rms_error"]
    values = [
        (v, name) for v, name in zip(rms, metrics["joint_names"], strict=True) if v is not None
    ]
    t_steady = metrics["t_steady"]
    if not values:
        return (
            f"no RMS error: the run ends at {metrics['t_end']:g} s, before the steady-state "
            f"window starts ({t_steady:g} s)"
        )
    value, name = max(values)
    return f"worst RMS error after {t_steady:g} s {value:.2e} rad ({name})"


def _effort_note(meta: dict[str, Any], metrics: dict[str, Any]) -> str:
    """Where a run without torque limit used more torque than the URDF allows, say so."""
    if meta.get("torque_limit") is not None or meta.get("tau_max") is not None:
        return ""
    ratios = metrics.get("peak_torque_ratio") or []
    over = [
        (r, name)
        for r, name in zip(ratios, metrics["joint_names"], strict=False)
        if r is not None and r > 1.0
    ]
    if not over:
        return ""
    r, name = max(over)
    return (
        f"torque above the URDF effort limits on {len(over)} joint(s) (up to {r:.2g}x on "
        f'{name}; [simulation] torque_limit = "urdf" enforces them); '
    )


def _add_run(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "run",
        parents=[common],
        help="run an experiment configuration (TOML): run.npz, metrics, figures, replay",
        description=(
            "Simulate the experiment a TOML configuration describes and write run.npz, "
            "metrics.json, the resolved config.toml (which repeats the run), the six "
            "figures and replay.html. Exit status 0 if the run completed, 1 if it "
            "diverged or left the URDF position or velocity limits (its outputs are "
            "written all the same), 2 on a bad configuration, "
            "130 if interrupted with Ctrl-C (the partial run is saved, status interrupted)."
        ),
    )
    p.add_argument("config", type=Path, help="experiment configuration (TOML)")
    p.add_argument(
        "--out", type=_out_dir, default=None, help=f"output folder ({RUNS_OUT}/<config name>)"
    )
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--no-replay", action="store_true", help="do not write replay.html")
    p.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    """``stsmc-pin run CONFIG``: one experiment and its files."""
    wall0 = time.perf_counter()
    experiment = Experiment.from_toml(args.config)
    out = _default_out(args.config, args.out)
    outputs = run_experiment(
        experiment, out, figures=not args.no_figures, replay=not args.no_replay
    )
    result = outputs.result
    print(
        f"{PROG} run: {result.status}; {_worst_rms(outputs.metrics)}; "
        f"{_effort_note(result.meta, outputs.metrics)}"
        f"wrote {len(outputs.files)} files to {out} in {time.perf_counter() - wall0:.1f} s",
        file=sys.stderr,
    )
    if not result.completed:
        print(f"{PROG} run: {one_line(result.message)}", file=sys.stderr)
        # Ctrl-C or SIGTERM: the partial run was saved; exit like an interrupted program.
        return interrupts.exit_status() if result.status == "interrupted" else 1
    return 0


def _controller_table(base: dict[str, Any], spec: str) -> tuple[str, dict[str, Any]]:
    """Label and ``[controller]`` table for ``kind[:discretization]``.

    The configured controller keeps its whole table (overrides included);
    another kind gets the configured preset and, if it has an STA, the
    configured discretization.
    """
    kind, _, discretization = spec.partition(":")
    if kind == base["kind"] and not discretization:
        table = dict(base)
    else:
        table = {"kind": kind, "preset": base["preset"]}
        has_sta = kind in CONTROLLERS and CONTROLLERS[kind].has_sta()
        if (has_sta or discretization) and (discretization or "discretization" in base):
            table["discretization"] = discretization or base["discretization"]
    label = kind if "discretization" not in table else f"{kind} {table['discretization']}"
    return label, table


def _controller_list(text: str) -> list[str]:
    specs = [s.strip() for s in text.split(",") if s.strip()]
    if not specs:
        raise argparse.ArgumentTypeError("expected a comma-separated list, e.g. bf-sta,ct-pd")
    return specs


def _add_compare(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "compare",
        parents=[common],
        help="run several controllers on one configuration and tabulate their metrics",
        description=(
            "Run the experiment of a TOML configuration once per controller (same robot, "
            "plant, reference, disturbance and simulation), print a Markdown table of "
            "their metrics and write comparison.md, comparison.json (every metric) and "
            "config-<controller>.toml (each resolved run)."
        ),
    )
    p.add_argument("config", type=Path, help="experiment configuration (TOML)")
    p.add_argument(
        "--controllers",
        type=_controller_list,
        default=list(CONTROLLERS),
        help=(
            "comma-separated kind[:discretization], e.g. bf-sta,bf-sta:explicit,fixed-sta,ct-pd "
            f"(every kind: {','.join(CONTROLLERS)})"
        ),
    )
    p.add_argument(
        "--out", type=_out_dir, default=None, help=f"output folder ({RUNS_OUT}/<config name>)"
    )
    p.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    """``stsmc-pin compare CONFIG --controllers ...``: one setup, several controllers."""
    wall0 = time.perf_counter()
    experiment = Experiment.from_toml(args.config)
    out = _default_out(args.config, args.out)
    base = experiment.config["controller"]
    # Build every variant before running any, so a bad name fails at once.
    variants = []
    for spec in args.controllers:
        label, controller = _controller_table(base, spec)
        variants.append((label, experiment.with_changes({"controller": controller})))
    rows = []
    files = []
    with output_folder(out, need_bytes=1_000_000, command="compare") as folder:
        for label, variant in variants:
            result = variant.run()
            if result.status == "interrupted":
                # A comparison with a row missing is no comparison: keep the previous one.
                raise KeyboardInterrupt
            rows.append((label, compute_metrics(result)))
            name = label.replace(" ", "-")
            files.append(write_text_atomic(folder / f"config-{name}.toml", variant.to_toml()))
        paper = is_paper_case(experiment)
        table = comparison_table(rows, paper_case=paper)
        sim = experiment.config["simulation"]
        robot = experiment.robot
        cells = (
            "Per-joint values in joint order; the last two columns are the paper's claims."
            if paper
            else "Each cell is the worst joint's value (comparison.json has every joint)."
        )
        header = (
            f"# {args.config.name}: {len(rows)} controllers\n\n"
            f"Robot {robot.source.name or 'the 2-link arm'} ({robot.nv} joints), reference "
            f"{experiment.config['reference']['kind']}, plant mass scale "
            f"{experiment.config['plant']['mass_scale']}, {sim['duration']:g} s at "
            f"{sim['rate']:g} Hz. {cells} A settle time is the time after which |e| stays "
            "below the bound; chattering is the RMS of the torque above a twentieth of the "
            "control rate.\n\n"
        )
        files.append(write_text_atomic(folder / "comparison.md", header + table))
        files.append(
            write_text_atomic(
                folder / "comparison.json",
                json.dumps(dict(rows), indent=2, allow_nan=False) + "\n",
            )
        )
    print(table, end="")
    print(
        f"{PROG} compare: wrote {len(files)} files to {out} in {time.perf_counter() - wall0:.1f} s",
        file=sys.stderr,
    )
    return 0


def _mimic_pairs(urdf: Path) -> dict[str, str]:
    """Mimic joint -> the joint it follows, read from a URDF."""
    from stsmc_pin.models.urdf import read_urdf

    return read_urdf(urdf.resolve(), None).mimic


def example_robot_status(name: str) -> tuple[RobotModel | None, tuple[str, ...], str]:
    """Whether an example-robot-data robot loads as a fixed-base arm.

    Returns:
        ``(model, locked_joints, note)``: the model (None if it does not
        load), the joints that had to be locked (its mimic joints and the
        joints they follow), and why it does not load (empty if it does).
    """
    try:
        return RobotModel.from_example(name), (), ""
    except RobotModelError as exc:
        reason = str(exc)
    pairs = _mimic_pairs(example_urdf_path(name)[0]) if "mimic" in reason else {}
    if pairs:
        locked = tuple(dict.fromkeys([*pairs.values(), *pairs]))
        try:
            return RobotModel.from_example(name, locked), locked, ""
        except RobotModelError as exc:
            reason = f"has mimic joints, and locking them with the joints they follow fails: {exc}"
    # Drop the long file path (the name says which robot) and cut long joint lists.
    reason = reason.split(": ", 1)[-1] if reason.startswith("URDF ") else reason
    return None, (), reason if len(reason) <= 200 else reason[:197] + "..."


def _add_robots(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "robots",
        parents=[common],
        help="list the example robots that load as fixed-base arms",
        description=(
            "Load every fixed-base robot of example-robot-data and list those that load, "
            "with their joint count. Robots with mimic joints (grippers) load once those "
            "are locked: the listing gives the locked_joints to put in [robot]."
        ),
    )
    p.add_argument("--all", action="store_true", help="also list the robots that do not load")
    p.set_defaults(func=cmd_robots)


def cmd_robots(args: argparse.Namespace) -> int:
    """``stsmc-pin robots``: the example arms usable as ``[robot] example = ...``."""
    refused = []
    print(f"{'example':26s} {'joints':>6s}  notes")
    for name in list_example_robots():
        model, locked, reason = example_robot_status(name)
        if model is None:
            refused.append((name, reason))
            continue
        note = ""
        if locked:
            note = f"mimic joints: needs locked_joints = {list(locked)}"
        print(f"{name:26s} {model.nv:6d}  {note}".rstrip())
    if args.all:
        for name, reason in refused:
            print(f"{name:26s} {'-':>6s}  does not load: {reason}")
    else:
        print(
            f"({len(refused)} more fixed-base robots do not load, e.g. planar joints: "
            f"`{PROG} robots --all` says why; floating-base robots are not listed)"
        )
    return 0


# ------------------------------------------------------------------- replay


def _add_replay(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "replay",
        parents=[common],
        help="replay a run.npz in meshcat: a self-contained page or a live viewer",
        description=(
            "Replay a saved run on the robot's own geometry, rebuilt from what run.npz "
            "records. --html writes one page that plays offline from a file; --live starts "
            "a meshcat server on 127.0.0.1 (or uses --zmq-url), prints the URL and serves "
            "until Ctrl-C."
        ),
    )
    p.add_argument("run", type=Path, help="result file (run.npz)")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--html", type=Path, metavar="OUT.html", help="write a self-contained page")
    mode.add_argument("--live", action="store_true", help="play in a live meshcat viewer")
    p.add_argument("--fps", type=_positive_float, default=30.0, help="frames per second (30)")
    p.add_argument(
        "--time-scale", type=_positive_float, default=1.0, help="playback speed, 2 = twice (1)"
    )
    p.add_argument("--zmq-url", default=None, help="existing meshcat server (with --live)")
    p.add_argument(
        "--timeout", type=_positive_float, default=5.0, help="server reply timeout [s] (5)"
    )
    p.add_argument("--no-reference", action="store_true", help="do not draw the reference")
    p.add_argument(
        "--allow-changed-model",
        action="store_true",
        help="replay even if a model file changed since the run (run.npz records their hashes)",
    )
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    """``stsmc-pin replay``: a page (``--html``) or a live viewer (``--live``).

    With ``--live`` and no ``--zmq-url`` the call serves the viewer until
    Ctrl-C or SIGTERM, which shut the server down and end the command with
    status 130 or 143.

    Args:
        args: The parsed command line.

    Returns:
        The exit status: 0, or 130/143 after Ctrl-C/SIGTERM ended ``--live``.

    Raises:
        ParameterError: ``--zmq-url`` without ``--live``, or a bad ``--fps``,
            ``--time-scale``, ``--timeout`` or ``--zmq-url``.
        ResultFileError: The run file is missing, not a complete ``.npz``
            archive, or has missing or inconsistent arrays.
        RobotModelError: The run's robot cannot be rebuilt (e.g. its URDF is
            gone or now refused).
        ReplayError: The run's joints do not match the rebuilt robot, no
            sample is finite, or the meshcat server does not answer in time.
        OSError: The page cannot be written (e.g. ``--html`` names a folder).
            :func:`main` turns all of these into one line and exit status 2.
    """
    from stsmc_pin.errors import ParameterError
    from stsmc_pin.replay import export_html, play_live

    if args.zmq_url is not None and not args.live:
        raise ParameterError("--zmq-url: only with --live")
    result = Result.load(args.run)
    # The run recorded each model file's hash: replaying another robot needs consent.
    RobotModel.from_source(result.robot, allow_changed_model=args.allow_changed_model)
    options = dict(fps=args.fps, time_scale=args.time_scale, show_reference=not args.no_reference)
    if args.live:
        play_live(result, zmq_url=args.zmq_url, timeout=args.timeout, **options)
        # Serving ends with Ctrl-C or SIGTERM: report it as the signal's status.
        return interrupts.exit_status() if interrupts.received() else 0
    else:
        print(f"wrote {export_html(result, args.html, **options)}", file=sys.stderr)
    return 0


# --------------------------------------------------------------- robustness

#: Default output folder of ``robustness``.
ROBUSTNESS_OUT = "stsmc-robustness"


def _add_robustness(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "robustness",
        parents=[common],
        help="the paper's case under inertia error, delay, noise and torque limits",
        description=(
            "Run the paper's 2-link case at 1 kHz with each STA discretization under one "
            "fault at a time (plant inertia 0.5x to 2x, one sample of computation delay with "
            "and without compensation, measurement noise, torque limits), then a Monte Carlo "
            "of combined uncertainties on the paper's case and the UR5 (masses per body, "
            "delay, sensor noise), print where each stops converging, a table per fault and "
            "the success rates with 95 %% confidence intervals, and write robustness.md, "
            "robustness.json and the Monte Carlo sweeps (monte-carlo-<case>/, resumable)."
        ),
    )
    p.add_argument(
        "--out",
        type=_out_dir,
        default=Path(ROBUSTNESS_OUT),
        help=f"output folder ({ROBUSTNESS_OUT})",
    )
    p.add_argument("--quick", action="store_true", help="fewer levels and 2 s runs")
    p.add_argument(
        "--samples",
        type=_workers,
        default=None,
        help="Monte Carlo draws per case and discretization (100; 3 with --quick)",
    )
    p.add_argument(
        "--no-monte-carlo",
        action="store_true",
        help="skip the Monte Carlo of combined uncertainties",
    )
    _add_executor_options(p)
    p.set_defaults(func=cmd_robustness)


def cmd_robustness(args: argparse.Namespace) -> int:
    """``stsmc-pin robustness``: the fault study, the Monte Carlo and their report."""
    from stsmc_pin.robustness import robustness_study, write_report

    def progress(case: Any) -> None:
        print(f"{case.fault} {case.level} {case.discretization}: {case.verdict}", file=sys.stderr)

    with _dask_executor(args) as client:
        report = robustness_study(
            quick=args.quick,
            on_case=progress if sys.stderr.isatty() else None,
            executor=client,
            workers=args.workers,
            monte_carlo=not args.no_monte_carlo,
            samples=args.samples,
            mc_dir=args.out,
            progress=None,
        )
    files = write_report(report, args.out)
    print(report.to_markdown(), end="")
    print(
        f"{PROG} robustness: {len(report.cases)} runs and "
        f"{sum(m['n'] for m in report.monte_carlo)} Monte Carlo runs in {report.wall_time:.1f} s; "
        f"wrote {', '.join(str(f) for f in files)}",
        file=sys.stderr,
    )
    return 0


# -------------------------------------------------------------------- sweep

#: Default output folder of ``sweep``: ``<SWEEPS_OUT>/<sweep file name>``.
SWEEPS_OUT = "stsmc-sweeps"
#: Seconds to wait for a Dask scheduler to answer.
SCHEDULER_TIMEOUT = 30.0


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got '{text}'")
    return value


def _add_executor_options(p: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--scheduler``: where the runs of a sweep run."""
    p.add_argument(
        "--workers", type=_workers, default=None, help="local worker processes (one per core)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a Dask scheduler, e.g. tcp://10.0.0.5:8786 (needs the extra 'distributed')",
    )


def _add_sweep(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "sweep",
        parents=[common],
        help="a parameter sweep or Monte Carlo study, on local processes or a Dask cluster",
        description=(
            "Run every run of a sweep file (an experiment configuration plus a [sweep] table) "
            "and write runs.csv (one row per run, appended as each finishes), summary.json "
            "(counts, metric quantiles, success rate with a 95 %% confidence interval), the "
            "resolved sweep.toml and figures. Rerunning with the same --out continues where "
            "it stopped. Exit status 0 when every run is recorded, 1 if runs were lost (rerun "
            "to continue), 2 on a bad sweep file, 130 after Ctrl-C and 143 after SIGTERM."
        ),
    )
    p.add_argument("sweep", type=Path, help="sweep file (TOML)")
    p.add_argument(
        "--out", type=_out_dir, default=None, help=f"output folder ({SWEEPS_OUT}/<sweep name>)"
    )
    _add_executor_options(p)
    p.add_argument("--keep-runs", action="store_true", help="also write runs/<index>/run.npz")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.set_defaults(func=cmd_sweep)


def dask_client(address: str, timeout: float = SCHEDULER_TIMEOUT) -> Any:
    """A Dask ``distributed.Client`` connected to the scheduler at ``address``.

    Raises:
        ConfigError: Dask's distributed is not installed (the message says how
            to install it), or no scheduler answers at ``address``.
    """
    from stsmc_pin.errors import ConfigError

    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            "--scheduler: needs Dask's distributed; install it with "
            "pip install 'stsmc_pin[distributed]'"
        ) from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise ConfigError(f"--scheduler: no Dask scheduler answers at {address} ({text})") from None


def _one_executor(args: argparse.Namespace, runs: str) -> None:
    """Refuse ``--workers`` with ``--scheduler`` (the cluster's workers run the ``runs``)."""
    from stsmc_pin.errors import ConfigError

    if args.scheduler is not None and args.workers is not None:
        raise ConfigError(f"--workers: the Dask cluster's workers run the {runs}; omit --workers")


@contextmanager
def _dask_executor(args: argparse.Namespace) -> Iterator[Any]:
    """The Dask client of ``--scheduler`` (None without one), closed on the way out."""
    client = dask_client(args.scheduler) if args.scheduler is not None else None
    try:
        yield client
    finally:
        if client is not None:
            client.close()


def cmd_sweep(args: argparse.Namespace) -> int:
    """``stsmc-pin sweep SWEEP.toml``: every run of a sweep, resumable."""
    from stsmc_pin.errors import SweepError
    from stsmc_pin.sweep import Sweep, run_sweep
    from stsmc_pin.sweep.report import summary_text

    _one_executor(args, "sweep")
    sweep = Sweep.from_toml(args.sweep)
    out = args.out if args.out is not None else Path(SWEEPS_OUT) / args.sweep.stem
    try:
        with _dask_executor(args) as client:
            result = run_sweep(
                sweep,
                out,
                executor=client,
                workers=args.workers,
                keep_runs=args.keep_runs,
                figures=not args.no_figures,
            )
    except SweepError as exc:
        print(f"{PROG} sweep: {one_line(str(exc))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM
        done = _count_rows(out / "runs.csv")
        print(
            f"{PROG} sweep: interrupted with {done} of {sweep.n_runs} runs recorded in "
            f"{out / 'runs.csv'}; rerun the same command to continue",
            file=sys.stderr,
        )
        return interrupts.exit_status(exc)
    print(summary_text(result.summary))
    print(
        f"{PROG} sweep: {result.ran} runs in {result.wall_time:.1f} s "
        f"({sweep.n_runs - result.ran} already recorded); wrote {len(result.files)} files to {out}",
        file=sys.stderr,
    )
    return 0


def _count_rows(path: Path) -> int:
    try:
        return max(0, path.read_text(encoding="utf-8").count("\n") - 1)
    except OSError:
        return 0


# --------------------------------------------------------------------- tune

#: Default output folder of ``tune``: ``<TUNES_OUT>/<tune file name>``.
TUNES_OUT = "stsmc-tunes"


def _add_tune(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "tune",
        parents=[common],
        help="robust gain tuning with Optuna (TPE), each trial a robust set of runs",
        description=(
            "Search the [tune.vary] parameters of a tune file (an experiment configuration "
            "plus a [tune] table) with Optuna's TPE sampler; each trial runs its gains on the "
            "[tune.robust] set on the sweep engine. Writes tune.toml, study.journal (Optuna's "
            "storage: rerunning the same file continues), trials.csv, best.toml (run it with "
            "stsmc-pin run), history.png, importance.png and report.md (the preset against "
            "the tuned gains on a held-out robust set). Needs the extra 'tune'. Exit status 0, "
            "1 if no trial met the constraints or runs were lost, 2 on a bad tune file, 130 "
            "after Ctrl-C and 143 after SIGTERM."
        ),
    )
    p.add_argument("tune", type=Path, help="tune file (TOML)")
    p.add_argument(
        "--out", type=_out_dir, default=None, help=f"output folder ({TUNES_OUT}/<tune name>)"
    )
    _add_executor_options(p)
    p.set_defaults(func=cmd_tune)


def cmd_tune(args: argparse.Namespace) -> int:
    """``stsmc-pin tune TUNE.toml``: a resumable Optuna study over robust sets."""
    from stsmc_pin.errors import SweepError
    from stsmc_pin.tune import TuneSpec, run_tune
    from stsmc_pin.tune.study import completed, import_optuna

    _one_executor(args, "trials")
    import_optuna()
    spec = TuneSpec.from_toml(args.tune)
    out = args.out if args.out is not None else Path(TUNES_OUT) / args.tune.stem
    try:
        with _dask_executor(args) as client:
            result = run_tune(spec, out, executor=client, workers=args.workers)
    except SweepError as exc:
        print(f"{PROG} tune: {one_line(str(exc))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM
        print(
            f"{PROG} tune: interrupted; the finished trials are kept in {out / 'study.journal'}; "
            "rerun the same command to continue",
            file=sys.stderr,
        )
        return interrupts.exit_status(exc)
    done = len(completed(result.study))
    if result.best is None:
        print(
            f"{PROG} tune: no trial of {done} met the constraints; see {out / 'trials.csv'}",
            file=sys.stderr,
        )
        return 1
    print(
        f"best trial {result.best.number}: {spec.objective} q{spec.quantile:g} = "
        f"{result.best.value:.4g}; "
        + ", ".join(f"{k} = {v:.4g}" for k, v in result.best.params.items())
    )
    print(
        f"{PROG} tune: {result.ran} trials in {result.wall_time:.1f} s ({done - result.ran} "
        f"already done); wrote {len(result.files)} files to {out}",
        file=sys.stderr,
    )
    return 0


# -------------------------------------------------------------------- check


def _add_check(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "check",
        parents=[common],
        help="what a model file (URDF, xacro, MJCF) holds, and a config to run it",
        description=(
            "Load a model file as a run would and print its moving joints (type, limits, "
            "masses), frames, meshes found and missing, mimic joints and a suggested [robot] "
            "table. Every problem of the file is reported at once (exit status 2)."
        ),
    )
    p.add_argument("model", type=Path, help="URDF, .xacro / .urdf.xacro, or MJCF (.xml) file")
    p.add_argument(
        "--package-dir",
        action="append",
        default=None,
        metavar="DIR",
        help="folder searched for package:// meshes and $(find PKG) (repeatable)",
    )
    p.add_argument(
        "--xacro-arg",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a xacro argument (repeatable)",
    )
    p.add_argument(
        "--locked-joint", action="append", default=[], metavar="JOINT", help="lock a joint"
    )
    p.set_defaults(func=cmd_check)


def cmd_check(args: argparse.Namespace) -> int:
    """``stsmc-pin check MODEL``: print what the model file holds."""
    from stsmc_pin.errors import ParameterError
    from stsmc_pin.models.check import describe, load_for_check

    xacro_args = {}
    for item in args.xacro_arg:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ParameterError(f"--xacro-arg: expected NAME=VALUE, got {item!r}")
        xacro_args[name] = value
    dirs = [str(Path(d).resolve()) for d in args.package_dir] if args.package_dir else None
    robot = load_for_check(args.model, dirs, args.locked_joint, xacro_args)
    print(describe(robot, args.model, args.locked_joint), end="")
    return 0


# ------------------------------------------------------------------- main


def __getattr__(name: str) -> object:
    """``DISCRETIZATION_CHOICES``: what ``--discretization`` accepts, the registry's when asked."""
    if name == "DISCRETIZATION_CHOICES":
        return SCHEMES.names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def build_parser() -> argparse.ArgumentParser:
    """The ``stsmc-pin`` argument parser with every subcommand."""
    common = argparse.ArgumentParser(add_help=False)
    # SUPPRESS: a subcommand's default must not override a --debug given before it.
    common.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks"
    )
    common.add_argument("--plugin", action="append", default=argparse.SUPPRESS, help=PLUGIN_HELP)
    parser = _Parser(prog=PROG, description="BF-STA-TSMC trajectory tracking on any URDF arm.")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    parser.add_argument("--debug", action="store_true", default=False, help="show tracebacks")
    parser.add_argument(
        "--plugin", action="append", default=[], metavar="MODULE_OR_FILE", help=PLUGIN_HELP
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_demo(subparsers, common)
    _add_run(subparsers, common)
    _add_compare(subparsers, common)
    _add_robots(subparsers, common)
    _add_replay(subparsers, common)
    _add_robustness(subparsers, common)
    _add_sweep(subparsers, common)
    _add_tune(subparsers, common)
    _add_check(subparsers, common)
    _add_schema(subparsers, common)
    return parser


# ----------------------------------------------------------------- schema


def _add_schema(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "schema",
        parents=[common],
        help="print the JSON Schema of configuration files (for editors such as Taplo)",
        description=(
            "Print the JSON Schema (draft 2020-12) of an experiment configuration, with the "
            "kinds declared now (plugins included): save it and point your editor's TOML "
            "support at it (docs/configuration.md, 'Checking a file in your editor')."
        ),
    )
    p.add_argument(
        "--markdown",
        action="store_true",
        help="print the key tables of docs/configuration.md instead",
    )
    p.set_defaults(func=cmd_schema)


def cmd_schema(args: argparse.Namespace) -> int:
    """``stsmc-pin schema``: the configuration's JSON Schema, or its key tables."""
    if args.markdown:
        for name, table in key_tables().items():
            print(f"<!-- keys {name} -->\n{table}\n<!-- /keys -->\n")
    else:
        print(json.dumps(json_schema(), indent=2))
    return 0


PLUGIN_HELP = (
    "import a module or .py file that declares kinds (controllers, references, ...) "
    "before anything else; repeatable (docs/extending.md)"
)


def _load_plugins(argv: Sequence[str] | None) -> str | None:
    """Import the ``--plugin`` modules of ``argv``, before the parser lists the kinds.

    Returns:
        None, or the one-line error of a plugin that does not load.
    """
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--plugin", action="append", default=[])
    known, _ = pre.parse_known_args(argv)
    try:
        load_plugins(known.plugin)
    except StsmcError as exc:
        return one_line(str(exc))
    return None


def _error_lines(exc: StsmcError) -> list[str]:
    """An error as terminal lines: one, or a header and one per problem of a model file."""
    if isinstance(exc, ModelProblemsError) and (len(exc.problems) > 1 or exc.more):
        count = len(exc.problems) + exc.more
        lines = [f"{one_line(exc.where)}: {count} problems:"]
        lines += [f"  {one_line(p)}" for p in exc.problems]
        if exc.more:
            lines.append(f"  ... and {exc.more} more")
        return lines
    # A configuration's problems (the schema's, all at once): the count, then one each.
    problems = getattr(exc, "problems", None) or []
    if len(problems) > 1:
        return [f"{len(problems)} problems:", *(f"  {one_line(p)}" for p in problems)]
    return [one_line(str(exc))]


def _show_warning(command: str) -> Any:
    """``warnings.showwarning`` that prints a model's or a configuration's warnings as one line."""
    default = warnings.showwarning

    def show(message: Any, category: Any, filename: str, lineno: int, *rest: Any) -> None:
        if isinstance(category, type) and issubclass(category, ModelWarning | RenamedKeyWarning):
            print(f"{PROG} {command}: warning: {one_line(str(message))}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, *rest)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``stsmc-pin``; returns the exit status."""
    failed = _load_plugins(argv)
    if failed is not None:
        print(f"{PROG}: error: {failed}", file=sys.stderr)
        return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    warnings.showwarning = _show_warning(args.command)
    try:
        # SIGTERM (timeout, systemd, schedulers) is handled like Ctrl-C everywhere.
        with interrupts.interrupt_on_signals():
            return int(args.func(args))
    except StsmcError as exc:
        if args.debug:
            traceback.print_exc()
        for line in _error_lines(exc):
            print(f"{PROG} {args.command}: error: {line}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output or input path the system refuses
        if args.debug:
            traceback.print_exc()
        where = f"{exc.filename}: " if exc.filename else ""
        text = one_line(f"{where}{exc.strerror or exc}")
        print(f"{PROG} {args.command}: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return interrupts.exit_status(exc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
