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
from stsmc_pin.config import Experiment, run_experiment
from stsmc_pin.errors import StsmcError
from stsmc_pin.metrics import comparison_table, compute_metrics
from stsmc_pin.result import Result, write_text_atomic

PROG = "stsmc-pin"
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


#: Divergence bound of the demo: the 2-link arm's URDF velocity limit [rad/s],
#: about 16 times the reference's peak speed; beyond it a run means nothing
#: for the arm and is reported as diverged.
DEMO_V_MAX = 50.0


def paper_case_config(
    kind: str = "bf-sta",
    rate: float = 1000.0,
    discretization: str | None = None,
    duration: float = 5.0,
    mass_scale: float = 1.0,
) -> dict[str, dict[str, Any]]:
    """The configuration tables of the paper's 2-link case (spec section 6).

    The default arm, ``q_d = [sin(pi t), cos(pi t)]``, the paper's disturbance,
    ``q(0) = [0, 0]``, ``v(0) = 0``, the ``"paper"`` preset, the plant
    integrated by RK4 with steps of at most 0.1 ms whatever the control rate
    (the configuration's default, so rates are compared on the same plant)
    and :data:`DEMO_V_MAX` as divergence bound.

    Args:
        kind: Controller kind (``"bf-sta"``, ``"fixed-sta"``, ``"ct-pd"``).
        rate: Control rate [Hz].
        discretization: STA discretization; None: the controller's default
            (leave None for ``"ct-pd"``).
        duration: Simulated time [s].
        mass_scale: Plant masses relative to the controller's model.
    """
    controller: dict[str, Any] = {"kind": kind, "preset": "paper"}
    if discretization is not None:
        controller["discretization"] = discretization
    return {
        "plant": {"mass_scale": mass_scale},
        "trajectory": {"kind": "paper"},
        "controller": controller,
        "disturbance": {"kind": "paper"},
        "simulation": {
            "duration": duration,
            "rate": rate,
            "initial_q": [0.0, 0.0],
            "initial_v": [0.0, 0.0],
            "v_max": DEMO_V_MAX,
        },
    }


def run_paper_case(
    kind: str = "bf-sta",
    rate: float = 1000.0,
    discretization: str | None = None,
    duration: float = 5.0,
    mass_scale: float = 1.0,
    progress: bool | None = None,
) -> Result:
    """Simulate the paper's case with one controller; arguments as :func:`paper_case_config`.

    Raises:
        ConfigError: An invalid argument (named by its configuration key).
    """
    config = paper_case_config(kind, rate, discretization, duration, mass_scale)
    return Experiment.from_dict(config).run(progress=progress)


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
    """``stsmc-pin demo``: the paper's case, its files, and the comparison table."""
    out: Path = args.out
    wall0 = time.perf_counter()
    main_exp = Experiment.from_dict(
        paper_case_config("bf-sta", args.rate, args.discretization, args.duration)
    )
    outputs = run_experiment(main_exp, out)
    main_key = ("bf-sta", outputs.result.meta.get("discretization"), float(args.rate))

    rows = []
    for label, kind, discretization, rate in DEMO_VARIANTS:
        if (kind, discretization, rate) == main_key:
            metrics = outputs.metrics  # the main run is one of the variants: reuse it
        else:
            result = run_paper_case(kind, rate, discretization, args.duration)
            metrics = compute_metrics(result)
        rows.append((label, metrics))
    table = comparison_table(rows)
    header = (
        f"# The paper's 2-link case, {args.duration:g} s\n\n"
        "Same arm, reference, disturbance and plant (RK4, 0.1 ms step) for every row; "
        "per-joint values are (q1, q2); a settle time is the time after which |e| stays "
        "below the bound. The paper claims q1 tracks within 0.12 s and q2 within 0.21 s.\n\n"
    )
    write_text_atomic(out / "comparison.md", header + table)
    print(table, end="")
    print(
        f"{PROG} demo: wrote {len(outputs.files) + 1} files to {out} in "
        f"{time.perf_counter() - wall0:.1f} s; main run {outputs.result.status}",
        file=sys.stderr,
    )
    return 0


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
