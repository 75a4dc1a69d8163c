"""The ``stsmc-pin`` command.

One function per subcommand: ``_add_<name>(subparsers)`` declares its
arguments and ``cmd_<name>(args) -> int`` runs it. Bad arguments and any
:class:`~stsmc_pin.errors.StsmcError` print one line on stderr and exit with
status 2 (``--debug`` shows the traceback instead).

Subcommands:
    demo: the paper's 2-link case end to end (run, metrics, figures, the
        comparison of discretizations and baselines, replay page).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from stsmc_pin import __version__
from stsmc_pin.disturbance import PaperDisturbance
from stsmc_pin.errors import StsmcError
from stsmc_pin.figures import write_figures
from stsmc_pin.metrics import comparison_table, compute_metrics, write_metrics
from stsmc_pin.reference import PaperReference
from stsmc_pin.result import Result, write_text_atomic
from stsmc_pin.robot import RobotModel
from stsmc_pin.simulate import simulate

PROG = "stsmc-pin"
#: Plant integration step the demo uses at every control rate [s].
DEMO_PLANT_STEP = 1e-4
#: Default demo output folder.
DEMO_OUT = "stsmc-demo"
DISCRETIZATION_CHOICES = ("implicit", "implicit-dc", "explicit")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'")
    return value


# ------------------------------------------------------------------- demo


def _add_demo(subparsers: Any, common: argparse.ArgumentParser) -> None:
    p = subparsers.add_parser(
        "demo",
        parents=[common],
        help="run the paper's 2-link case: run.npz, metrics, figures, comparison, replay",
        description=(
            "Simulate the paper's 2-link case (q_d = [sin(pi t), cos(pi t)], the paper's "
            "disturbance, q(0) = [0, 0]) with the BF-STA-TSMC, write run.npz, metrics.json, "
            "config.toml, the six figures, replay.html and comparison.md (the same case with "
            "other discretizations, rates and baselines), and print the comparison."
        ),
    )
    p.add_argument("--out", type=Path, default=Path(DEMO_OUT), help=f"output folder ({DEMO_OUT})")
    p.add_argument("--rate", type=_positive_float, default=1000.0, help="control rate [Hz] (1000)")
    p.add_argument(
        "--discretization",
        choices=DISCRETIZATION_CHOICES,
        default=None,
        help="STA discretization (the controller package's default)",
    )
    p.add_argument("--duration", type=_positive_float, default=5.0, help="simulated time [s] (5)")
    p.set_defaults(func=cmd_demo)


def _demo_substeps(dt: float) -> int:
    """RK4 sub-steps so that the plant step is at most :data:`DEMO_PLANT_STEP`."""
    return max(1, math.ceil(dt / DEMO_PLANT_STEP - 1e-9))


def run_paper_case(
    kind: str = "bf-sta",
    rate: float = 1000.0,
    discretization: str | None = None,
    duration: float = 5.0,
    mass_scale: float = 1.0,
    progress: bool | None = None,
) -> Result:
    """The paper's 2-link case (spec section 6) with one controller.

    The default arm, ``q_d = [sin(pi t), cos(pi t)]``, the paper's disturbance,
    ``q(0) = [0, 0]``, ``v(0) = 0``, the ``"paper"`` preset, and a plant
    integrated by RK4 with a step of at most 0.1 ms whatever the control rate
    (so rates are compared on the same plant). The divergence bound is the
    arm's URDF velocity limit (50 rad/s, about 16 times the reference's peak
    speed): beyond it the run means nothing for the arm and is reported as
    diverged.

    Args:
        kind: Controller kind for :func:`stsmc_pin.control.make_controller`.
        rate: Control rate [Hz].
        discretization: STA discretization (None: the controller's default;
            ignored by controllers without an STA).
        duration: Simulated time [s].
        mass_scale: Plant masses relative to the controller's model.
        progress: As :func:`~stsmc_pin.simulate.simulate`.
    """
    from stsmc_pin.control import make_controller

    robot = RobotModel.default()
    dt = 1.0 / rate
    options: dict[str, Any] = {"preset": "paper"}
    if discretization is not None:
        options["discretization"] = discretization
    controller = make_controller(kind, robot, dt, **options)
    plant = robot.copy() if mass_scale == 1.0 else robot.perturbed(mass_scale)
    return simulate(
        controller,
        PaperReference(),
        duration=duration,
        plant=plant,
        disturbance=PaperDisturbance(robot.nv),
        substeps=_demo_substeps(dt),
        q0=[0.0, 0.0],
        v0=[0.0, 0.0],
        v_max=float(robot.velocity_limit.max()),
        progress=progress,
    )


#: The comparison of ``stsmc-pin demo``: (label, kind, discretization, rate [Hz]).
DEMO_VARIANTS: tuple[tuple[str, str, str | None, float], ...] = (
    ("BF-STA implicit 1 kHz", "bf-sta", "implicit", 1000.0),
    ("BF-STA explicit 1 kHz", "bf-sta", "explicit", 1000.0),
    ("BF-STA explicit 10 kHz", "bf-sta", "explicit", 10000.0),
    ("fixed-gain STA 1 kHz", "fixed-sta", None, 1000.0),
    ("computed-torque PD 1 kHz", "ct-pd", None, 1000.0),
    ("BF-STA implicit-dc 1 kHz", "bf-sta", "implicit-dc", 1000.0),
)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _toml(tables: dict[str, dict[str, object]]) -> str:
    """Minimal TOML for flat tables of numbers, strings, booleans and lists."""
    lines = ["# Resolved configuration of `stsmc-pin demo`."]
    for name, entries in tables.items():
        lines += ["", f"[{name}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in entries.items() if v is not None]
    return "\n".join(lines) + "\n"


def _demo_config(result: Result, duration: float) -> dict[str, dict[str, object]]:
    meta = result.meta
    return {
        "robot": {},
        "plant": {"mass_scale": 1.0},
        "trajectory": {"kind": "paper"},
        "controller": {
            "kind": "bf-sta",
            "discretization": meta.get("discretization"),
            "preset": meta.get("preset") or "paper",
        },
        "disturbance": {"kind": "paper"},
        "simulation": {
            "duration": float(duration),
            "rate": float(meta["rate_hz"]),
            "substeps": int(meta["substeps"]),
            "initial_q": list(meta["q0"]),
            "initial_v": list(meta["v0"]),
        },
    }


def cmd_demo(args: argparse.Namespace) -> int:
    """``stsmc-pin demo``: the paper's case, its files, and the comparison table."""
    out: Path = args.out
    wall0 = time.perf_counter()
    result = run_paper_case("bf-sta", args.rate, args.discretization, args.duration)
    out.mkdir(parents=True, exist_ok=True)
    result.save(out / "run.npz")
    metrics = compute_metrics(result)
    write_metrics(metrics, out / "metrics.json")
    write_text_atomic(out / "config.toml", _toml(_demo_config(result, args.duration)))
    write_figures(result, out)

    rows = []
    for label, kind, discretization, rate in DEMO_VARIANTS:
        rows.append(
            (label, compute_metrics(run_paper_case(kind, rate, discretization, args.duration)))
        )
    table = comparison_table(rows)
    header = (
        f"# The paper's 2-link case, {args.duration:g} s\n\n"
        "Same arm, reference, disturbance and plant (RK4, 0.1 ms step) for every row; "
        "settle times are per joint (q1, q2), after which |e| stays below the bound.\n\n"
    )
    write_text_atomic(out / "comparison.md", header + table)

    replay_note = _write_replay(result, out / "replay.html")
    print(table, end="")
    print(
        f"{PROG} demo: wrote {out} (run.npz, metrics.json, config.toml, 6 figures, "
        f"comparison.md{replay_note}) in {time.perf_counter() - wall0:.1f} s; "
        f"main run {result.status}",
        file=sys.stderr,
    )
    return 0


def _write_replay(result: Result, path: Path) -> str:
    """Write the replay page if :mod:`stsmc_pin.replay` is available; a note for the summary."""
    try:
        from stsmc_pin.replay import export_html  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return "; replay.html skipped: stsmc_pin.replay not installed"
    export_html(result, path)
    return ", replay.html"


# ------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    """The ``stsmc-pin`` argument parser with every subcommand."""
    common = argparse.ArgumentParser(add_help=False)
    # SUPPRESS: a subcommand's default must not override a --debug given before it.
    common.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks"
    )
    parser = _Parser(prog=PROG, description="BF-STA-TSMC trajectory tracking on any URDF arm.")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    parser.add_argument("--debug", action="store_true", default=False, help="show tracebacks")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_demo(subparsers, common)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``stsmc-pin``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except StsmcError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
