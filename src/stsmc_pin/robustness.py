"""How far the BF-STA-TSMC can be pushed: the paper's case under faults.

:func:`robustness_study` runs the paper's 2-link case (:func:`~stsmc_pin.config.paper_case_config`: the
default arm, ``q_ref = [sin(pi t), cos(pi t)]``, the paper's disturbance, the
plant integrated to the default tolerance) at 1 kHz with each STA discretization, under one
fault at a time:

* ``inertia``: the plant's masses and inertias ``f`` times the model's
  (``robot.perturbed(f)``), ``f`` from 0.5 to 2;
* ``delay``: one sample of computation delay
  (:class:`~stsmc_pin.faults.ComputationDelay`), with and without the
  controller's ``delay_compensation``, and the compensation alone (no delay);
* ``noise``: seeded Gaussian noise on the measured ``q`` and ``v``
  (:class:`~stsmc_pin.faults.MeasurementNoise`), ``sigma_q`` from
  encoder-like to poor and ``sigma_v = sigma_q / dt`` (what a finite
  difference of such positions gives);
* ``torque limit``: the torque clipped at a fraction of the peak the
  unconstrained implicit run needs (per joint);
* ``friction``: Coulomb friction in the plant's joints that the controller's
  model leaves out (:mod:`stsmc_pin.plant`: ``f tanh(v / v_s)``, ``v_s`` =
  0.01 rad/s), the same ``f`` on both joints;
* ``damping``: viscous damping in the plant's joints that the model leaves
  out, the same ``d`` on both joints.

Each run gets a verdict (:func:`verdict`, the same rules for the quick and
the full study): ``converged`` (completed, every joint stays within
:data:`CONVERGED_BOUND` of the reference from ``t_steady`` = 1 s to the end,
and its ``chattering`` is at most :data:`CHATTER_BOUND` of its peak steady
torque), ``chattering`` (tracks that closely, but with a torque that
chatters more), ``bounded`` (completed, but not that close), ``diverged``
(the simulator stopped it: a non-finite state or ``|v| > 50 rad/s``) or
``limit_exceeded`` (stopped when the arm left its URDF limits). The torque
limit is given to the controller (``tau_max``) as well as to the simulator. The
report is a Markdown table per fault and a JSON record with every metric,
and says, per fault and discretization, from which level on it stops
converging.

Every run goes through the sweep engine (:func:`~stsmc_pin.sweep.run_sweep`),
so the study runs on local processes or a Dask cluster. It ends with a Monte
Carlo of combined uncertainties (:func:`monte_carlo_sweep`): the paper's
case and the UR5 with one sample of computation delay (compensated), random
masses per body and random sensor noise, each drawn per run, reported as
success rates (converged runs) with 95 % confidence intervals.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stsmc_pin.config import Experiment, paper_case_config
from stsmc_pin.control.sta import SCHEMES
from stsmc_pin.errors import ParameterError
from stsmc_pin.metrics import STEADY_AFTER, compute_metrics
from stsmc_pin.result import Result, write_text_atomic
from stsmc_pin.sweep import LocalPool, RunRecord, Sweep, run_sweep, wilson_interval
from stsmc_pin.sweep.spec import set_key

#: Control rate of the study [Hz].
RATE = 1000.0
#: A run converges when every joint keeps ``|e|`` at or below this after 1 s [rad].
CONVERGED_BOUND = 0.01
#: ...and its chattering (RMS of the torque above 1/20 of the rate, after 1 s) is
#: at most this fraction of its peak torque after 1 s, per joint (docs/robustness.md
#: shows where the study's runs fall on either side of it).
CHATTER_BOUND = 0.01
#: Plant inertia factors (plant = model x factor).
INERTIA_FACTORS = (0.5, 0.6, 0.7, 0.75, 0.8, 0.9, 1.25, 1.5, 2.0)
#: Position noise levels [rad] (velocity noise ``sigma_q * RATE`` [rad/s]).
NOISE_LEVELS = (1e-6, 1e-5, 1e-4, 1e-3)
#: Torque limits as fractions of the unconstrained implicit run's peak, per joint.
TORQUE_FRACTIONS = (0.5, 0.25, 0.1, 0.05)
#: Unmodeled Coulomb friction on each joint [N m].
FRICTION_LEVELS = (1.0, 5.0, 20.0, 100.0, 200.0, 500.0)
#: Unmodeled viscous damping on each joint [N m s/rad].
DAMPING_LEVELS = (1.0, 5.0, 20.0, 50.0, 100.0, 500.0)
#: Delay cases: (label, delay in samples, delay compensation).
DELAY_CASES = (
    ("1 sample, no compensation", 1, False),
    ("1 sample, compensated", 1, True),
    ("none, compensated", 0, True),
)
#: Levels of ``quick=True`` (for tests and a first look).
QUICK_INERTIA = (0.5, 2.0)
QUICK_NOISE = (1e-6, 1e-3)
QUICK_TORQUE = (0.1,)
QUICK_FRICTION = (20.0, 500.0)
QUICK_DAMPING = (20.0, 500.0)
#: Simulated time of a full study and of a quick one [s].
FULL_DURATION = 5.0
QUICK_DURATION = 2.0
#: Seed of the measurement noise.
NOISE_SEED = 1
#: Monte Carlo cases: name -> the configuration tables (before the sweep's draws).
MONTE_CARLO_CASES = ("paper", "ur5")
#: Monte Carlo draws per case and discretization (full study, quick study).
MONTE_CARLO_SAMPLES = 100
QUICK_MONTE_CARLO_SAMPLES = 3
#: Seed of the Monte Carlo draws.
MONTE_CARLO_SEED = 2026
#: The combined uncertainties of the Monte Carlo (``[sweep.vary]`` entries): masses and
#: inertias per body 0.8x to 1.25x, position noise 1e-7 to 1e-4 rad and velocity noise
#: 1e-4 to 1e-1 rad/s (log-uniform), on top of one sample of compensated delay.
MONTE_CARLO_VARY: dict[str, dict[str, Any]] = {
    "plant.mass_scale": {"uniform": [0.8, 1.25]},
    "faults.sigma_q": {"loguniform": [1e-7, 1e-4], "per_joint": False},
    "faults.sigma_v": {"loguniform": [1e-4, 1e-1], "per_joint": False},
    # unmodeled Coulomb friction [N m] per joint, up to where the one-fault rows still converge
    "plant.friction": {"uniform": [0.0, 5.0]},
}
#: Discretizations of the Monte Carlo (a grid).
MONTE_CARLO_DISCRETIZATIONS = ("implicit", "implicit-dc")


@dataclass
class Case:
    """One run of the study.

    Attributes:
        fault: ``"nominal"``, ``"inertia"``, ``"delay"``, ``"noise"``,
            ``"torque limit"``, ``"friction"`` or ``"damping"``.
        level: The fault's level, as shown in the table.
        discretization: STA discretization.
        value: The level as a number, for ordering (factor, sigma_q [rad],
            fraction of the peak torque, friction [N m], damping
            [N m s/rad]; delay cases use their index).
        verdict: ``"converged"``, ``"chattering"``, ``"bounded"`` or ``"diverged"``.
        metrics: :func:`~stsmc_pin.metrics.compute_metrics` of the run.
        settings: What was changed from the paper's case (JSON-ready).
    """

    fault: str
    level: str
    discretization: str
    value: float
    verdict: str
    metrics: dict[str, Any]
    settings: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record."""
        return {
            "fault": self.fault,
            "level": self.level,
            "discretization": self.discretization,
            "value": self.value,
            "verdict": self.verdict,
            "settings": self.settings,
            "metrics": self.metrics,
        }


@dataclass
class RobustnessReport:
    """The outcome of :func:`robustness_study`.

    Attributes:
        cases: Every run, in table order.
        duration: Simulated time of each run [s].
        rate: Control rate [Hz].
        quick: Whether the quick level set was used.
        wall_time: Wall-clock time of the study [s].
        monte_carlo: One record per Monte Carlo case and discretization
            (:func:`monte_carlo_summary`).
    """

    cases: list[Case]
    duration: float
    rate: float
    quick: bool
    wall_time: float
    monte_carlo: list[dict[str, Any]] = field(default_factory=list)

    def limits(self) -> dict[str, dict[str, str]]:
        """Per fault and discretization, one sentence: where it stops converging."""
        out: dict[str, dict[str, str]] = {}
        for fault in ("inertia", "noise", "torque limit", "friction", "damping", "delay"):
            for disc in dict.fromkeys(c.discretization for c in self.cases):
                cases = [c for c in self.cases if c.fault == fault and c.discretization == disc]
                if cases:
                    out.setdefault(fault, {})[disc] = _limit_sentence(fault, cases, self)
        return out

    def nominal(self, discretization: str) -> Case | None:
        """The fault-free run of ``discretization``."""
        for c in self.cases:
            if c.fault == "nominal" and c.discretization == discretization:
                return c
        return None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record: settings, every case and the limits."""
        return {
            "case": "paper 2-link case",
            "rate_hz": self.rate,
            "duration": self.duration,
            "quick": self.quick,
            "converged_bound_rad": CONVERGED_BOUND,
            "chatter_bound": CHATTER_BOUND,
            "t_steady": STEADY_AFTER,
            "noise_seed": NOISE_SEED,
            "wall_time_s": self.wall_time,
            "limits": self.limits(),
            "cases": [c.to_dict() for c in self.cases],
            "monte_carlo": self.monte_carlo,
        }

    def to_markdown(self) -> str:
        """The report: where each variant stops converging, then a table per fault."""
        lines = [
            f"# Robustness of the BF-STA-TSMC: the paper's case at {self.rate:g} Hz",
            "",
            f"{self.duration:g} s per run{' (quick level set)' if self.quick else ''}; "
            f"one fault at a time. converged: every joint within {CONVERGED_BOUND:g} rad of "
            f"the reference from {STEADY_AFTER:g} s on, with a chattering of at most "
            f"{CHATTER_BOUND:g} of its peak torque after {STEADY_AFTER:g} s; chattering: that "
            "close, but with more chattering; bounded: completed but not that close; "
            "diverged: stopped at |v| > 50 rad/s or a non-finite state; limit_exceeded: "
            "stopped when the arm left its URDF position limits. Worst joint shown; "
            "settle: the time after which |e| stays below the bound; chattering: RMS of the "
            "torque above 1/20 of the control rate.",
            "",
            "## Where each variant stops converging",
            "",
        ]
        for fault, by_disc in self.limits().items():
            for disc, sentence in by_disc.items():
                lines.append(f"- {fault}, {disc}: {sentence}")
        titles = {
            "nominal": "No fault",
            "inertia": "Plant inertia (plant = model x factor)",
            "delay": "One sample of computation delay",
            "noise": "Measurement noise (sigma_v = sigma_q x rate)",
            "torque limit": "Torque limit (fraction of the unconstrained peak, per joint)",
            "friction": "Unmodeled Coulomb friction (per joint, smoothed over 0.01 rad/s)",
            "damping": "Unmodeled viscous damping (per joint)",
        }
        for fault, title in titles.items():
            cases = [c for c in self.cases if c.fault == fault]
            if not cases:
                continue
            lines += ["", f"## {title}", "", *_table(cases)]
        if self.monte_carlo:
            lines += ["", "## Monte Carlo of combined uncertainties", "", *_mc_table(self)]
        return "\n".join(lines) + "\n"


def _worst(values: Sequence[float | None] | None) -> float | None:
    """The largest entry, None if any is None (a joint that never settles)."""
    if not values or any(v is None for v in values):
        return None
    return max(float(v) for v in values if v is not None)


def _fmt(x: float | None, spec: str, missing: str = "n/a") -> str:
    return missing if x is None else format(x, spec)


def _table(cases: Sequence[Case]) -> list[str]:
    header = (
        "| level | discretization | verdict | settle 0.01 rad [s] | settle 0.001 rad [s] "
        "| RMS e after 1 s [rad] | chattering after 1 s [N m] | peak abs(tau) [N m] | peak k1 "
        "| clamp hits | torque limit hits |"
    )
    rows = [header, "|" + "|".join(["---"] * 11) + "|"]
    for c in cases:
        m = c.metrics
        verdict = c.verdict
        rms, chatter = _fmt(_worst(m["rms_error"]), ".2e"), _fmt(_worst(m["chattering"]), ".2e")
        if verdict == "diverged":
            verdict = f"diverged at {m['t_end']:.3g} s"
            rms = chatter = "n/a"
        never = "n/a" if c.verdict == "diverged" else "never"
        clamp = sum(m["barrier_clamp_hits"] or [])
        limit_hits = sum(m["torque_limit_hits"] or [])
        rows.append(
            f"| {c.level} | {c.discretization} | {verdict} "
            f"| {_fmt(_worst(m['settle_time']['0.01']), '.3f', never)} "
            f"| {_fmt(_worst(m['settle_time']['0.001']), '.3f', never)} | {rms} | {chatter} "
            f"| {_fmt(_worst(m['peak_torque']), '.4g')} | {_fmt(_worst(m['peak_k1']), '.4g')} "
            f"| {clamp} | {limit_hits} |"
        )
    return rows


def _mc_table(report: RobustnessReport) -> list[str]:
    first = report.monte_carlo[0]
    lines = [
        f"{first['duration']:g} s per run at {report.rate:g} Hz, one sample of computation "
        "delay with the controller's delay compensation, and per run: "
        + "; ".join(f"{k} {_dist_text(v)}" for k, v in first["vary"].items())
        + f" (seed {first['seed']}). Success: completed with every joint within "
        f"{CONVERGED_BOUND:g} rad of the reference from {STEADY_AFTER:g} s on; 95 % "
        "confidence interval: Wilson score.",
        "",
        "| case | discretization | runs | success | 95 % CI | RMS e after 1 s, median [rad] "
        "| p95 [rad] | statuses |",
        "|" + "|".join(["---"] * 8) + "|",
    ]
    for m in report.monte_carlo:
        lo, hi = m["ci95"]
        lines.append(
            f"| {m['case']} | {m['discretization']} | {m['n']} | {m['rate']:.1%} "
            f"| {lo:.1%} to {hi:.1%} | {_fmt(m['rms_median'], '.2e')} "
            f"| {_fmt(m['rms_p95'], '.2e')} "
            f"| {', '.join(f'{k} {v}' for k, v in m['counts'].items())} |"
        )
    return lines


def _dist_text(spec: dict[str, Any]) -> str:
    kind = next(k for k in spec if k != "per_joint")
    lo, hi = spec[kind]
    per = "" if spec.get("per_joint", True) else " (all joints alike)"
    return f"{kind} [{lo:g}, {hi:g}]{per}"


def _limit_sentence(fault: str, cases: Sequence[Case], report: RobustnessReport) -> str:
    """Where the converged range of one fault and discretization ends."""
    nominal = report.nominal(cases[0].discretization)
    if fault == "delay":
        return "; ".join(f"{c.level}: {c.verdict}" for c in cases)
    if nominal is not None and nominal.verdict != "converged":
        return f"does not converge even without a fault ({nominal.verdict})"
    if fault == "inertia":
        lower = sorted((c for c in cases if c.value < 1.0), key=lambda c: -c.value)
        upper = sorted((c for c in cases if c.value > 1.0), key=lambda c: c.value)
        return "; ".join([_side(lower, "lighter plant"), _side(upper, "heavier plant")])
    if fault in ("noise", "friction", "damping"):
        return _side(sorted(cases, key=lambda c: c.value))
    return _side(sorted(cases, key=lambda c: -c.value))


def _side(ordered: Sequence[Case], what: str = "") -> str:
    """``converges up to A, <verdict> at B`` along increasingly hard levels."""
    head = f"{what}: " if what else ""
    if not ordered:
        return f"{head}not run"
    good = None
    for c in ordered:
        if c.verdict != "converged":
            last = f"converges up to {good.level}" if good else "does not converge at any level"
            return f"{head}{last}, {c.verdict} at {c.level}"
        good = c
    return f"{head}converges at every level run (up to {ordered[-1].level})"


def verdict(result: Result, metrics: dict[str, Any] | None = None) -> str:
    """``"converged"``, ``"chattering"``, ``"bounded"`` or ``"diverged"`` (see the module docstring).

    Args:
        result: A run of at least :data:`~stsmc_pin.metrics.STEADY_AFTER` seconds.
        metrics: Its metrics, if already computed.

    Returns:
        The verdict; a run stopped for another reason than divergence gets
        its status (``"limit_exceeded"``, ``"interrupted"``).
    """
    if result.status != "completed":
        return "diverged" if result.status == "diverged" else result.status
    return _verdict(result.status, compute_metrics(result) if metrics is None else metrics)


def _verdict(status: str, m: dict[str, Any]) -> str:
    if status != "completed":
        return "diverged" if status == "diverged" else status
    settle = _worst(m["settle_time"][f"{CONVERGED_BOUND:g}"])
    if settle is None or settle > STEADY_AFTER + 1e-9:
        return "bounded"
    chatter, scale = m["chattering"], m["peak_torque_steady"]
    smooth = all(
        c is not None and p is not None and c <= CHATTER_BOUND * p
        for c, p in zip(chatter, scale, strict=True)
    )
    return "converged" if smooth else "chattering"


def case_changes(
    discretization: str,
    *,
    mass_scale: float = 1.0,
    delay: int = 0,
    delay_compensation: bool = False,
    sigma_q: float = 0.0,
    torque_limit: Sequence[float] | None = None,
    friction: float = 0.0,
    damping: float = 0.0,
    seed: int = NOISE_SEED,
) -> dict[str, Any]:
    """The configuration keys (dotted) that one run of the study sets on the paper's case.

    Args:
        discretization: ``"implicit"``, ``"implicit-dc"`` or ``"explicit"``.
        mass_scale: Plant masses and inertias relative to the model.
        delay: Computation delay [samples].
        delay_compensation: The controller's delay compensation.
        sigma_q: Position noise [rad]; velocity noise ``sigma_q * RATE`` [rad/s].
        torque_limit: Per-joint bound on the applied torque [N m]; None: none.
        friction: Coulomb friction on each of the plant's joints, unknown
            to the controller [N m].
        damping: Viscous damping on each of the plant's joints, unknown to
            the controller [N m s/rad].
        seed: Seed of the noise.
    """
    changes: dict[str, Any] = {
        "controller.discretization": discretization,
        "plant.mass_scale": float(mass_scale),
        "faults.delay": delay,
        "controller.delay_compensation": delay_compensation,
        "faults.sigma_q": float(sigma_q),
        "faults.sigma_v": float(sigma_q) * RATE,
        "faults.noise_seed": seed,
    }
    if torque_limit is not None:
        changes["simulation.torque_limit"] = [float(x) for x in torque_limit]
    # Only where set: the other cases' keys stay as they were.
    if friction:
        changes["plant.friction"] = float(friction)
    if damping:
        changes["plant.damping"] = float(damping)
    return changes


def _case_tables(duration: float) -> dict[str, Any]:
    return paper_case_config("bf-sta", RATE, None, duration)


def run_case(discretization: str, *, duration: float = FULL_DURATION, **faults: Any) -> Result:
    """One run of the paper's case at :data:`RATE` with the BF-STA under one set of faults.

    Args:
        discretization: ``"implicit"``, ``"implicit-dc"`` or ``"explicit"``.
        duration: Simulated time [s].
        **faults: The faults, as the keywords of :func:`case_changes`
            (``mass_scale``, ``delay``, ``delay_compensation``, ``sigma_q``,
            ``torque_limit``, ``friction``, ``damping``, ``seed``).

    Raises:
        ConfigError: An invalid argument (named by its configuration key).
        TypeError: An unknown fault keyword.
    """
    tables = _case_tables(duration)
    for key, value in case_changes(discretization, **faults).items():
        tables = set_key(tables, key, value)
    return Experiment.from_dict(tables).run(progress=False)


def monte_carlo_sweep(
    case: str,
    *,
    samples: int = MONTE_CARLO_SAMPLES,
    duration: float = FULL_DURATION,
    seed: int = MONTE_CARLO_SEED,
) -> Sweep:
    """The Monte Carlo of combined uncertainties on one case, as a sweep.

    Args:
        case: ``"paper"`` (the paper's 2-link case) or ``"ur5"`` (the UR5
            example on the default sine about home).
        samples: Draws per discretization.
        duration: Simulated time per run [s].
        seed: Seed of the draws.

    Raises:
        ParameterError: An unknown case.
    """
    if case not in MONTE_CARLO_CASES:
        raise ParameterError(f"case: '{case}' unknown; accepted: {', '.join(MONTE_CARLO_CASES)}")
    if case == "paper":
        tables: dict[str, Any] = _case_tables(duration)
    else:
        tables = {"robot": {"example": "ur5"}, "simulation": {"duration": duration, "rate": RATE}}
    tables["controller"] = {**tables.get("controller", {}), "delay_compensation": True}
    tables["faults"] = {"delay": 1}
    vary = {
        "controller.discretization": {"grid": list(MONTE_CARLO_DISCRETIZATIONS)},
        **MONTE_CARLO_VARY,
    }
    sweep_table = {"samples": samples, "seed": seed, "success_bound": CONVERGED_BOUND, "vary": vary}
    return Sweep.from_dict({**tables, "sweep": sweep_table})


def monte_carlo_summary(
    case: str, sweep: Sweep, rows: dict[int, dict[str, str]]
) -> list[dict[str, Any]]:
    """Per discretization: runs, success count and rate, its Wilson 95 % interval, RMS quantiles."""
    from stsmc_pin.sweep.report import succeeded

    out = []
    for disc in MONTE_CARLO_DISCRETIZATIONS:
        group = [r for r in rows.values() if r["controller.discretization"] == disc]
        n = len(group)
        k = sum(succeeded(r, sweep.success_bound) for r in group)
        rms = [
            float(r["rms_error_max"])
            for r in group
            if r["status"] == "completed" and r["rms_error_max"]
        ]
        counts: dict[str, int] = {}
        for r in group:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        out.append(
            {
                "case": case,
                "discretization": disc,
                "n": n,
                "successes": k,
                "rate": k / n if n else 0.0,
                "ci95": list(wilson_interval(k, n)),
                "rms_median": float(np.median(rms)) if rms else None,
                "rms_p95": float(np.percentile(rms, 95)) if rms else None,
                "counts": dict(sorted(counts.items())),
                "duration": float(sweep.tables["simulation"]["duration"]),
                "seed": sweep.seed,
                "vary": MONTE_CARLO_VARY,
            }
        )
    return out


def _sci(x: float) -> str:
    mantissa, exponent = f"{x:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


@dataclass(frozen=True)
class _Planned:
    fault: str
    level: str
    discretization: str
    value: float
    changes: dict[str, Any]
    settings: dict[str, Any]


def robustness_study(
    *,
    quick: bool = False,
    discretizations: Sequence[str] = ("implicit", "implicit-dc", "explicit"),
    duration: float | None = None,
    on_case: Callable[[Case], None] | None = None,
    executor: Any = None,
    workers: int | None = 1,
    monte_carlo: bool = False,
    samples: int | None = None,
    mc_dir: str | os.PathLike[str] | None = None,
    progress: bool | None = False,
) -> RobustnessReport:
    """Run the study (see the module docstring).

    Args:
        quick: Fewer levels (inertia 0.5 and 2, noise 1e-6 and 1e-3 rad,
            torque at 10 % of the peak, friction and damping 20 and 500)
            and 2 s runs instead of 5 s.
        discretizations: The STA discretizations to run.
        duration: Simulated time per run [s]; None: 5 s, or 2 s when quick.
            At least 1.5 s, so that the error after 1 s is measured.
        on_case: Called with each case as soon as it is run (progress).
        executor: As :func:`~stsmc_pin.sweep.run_sweep`.
        workers: As :func:`~stsmc_pin.sweep.run_sweep` (1: this process).
        monte_carlo: Also run the Monte Carlo of combined uncertainties.
        samples: Monte Carlo draws per case and discretization; None: 100,
            or 3 when quick.
        mc_dir: Folder of the Monte Carlo sweeps (``monte-carlo-<case>/``,
            resumable); None: in memory.
        progress: Progress bars of the sweeps (None: on a terminal).

    Raises:
        ParameterError: An unknown discretization or a duration below 1.5 s.
    """
    for d in discretizations:
        if d not in SCHEMES:
            raise ParameterError(f"discretizations: '{d}' unknown; accepted: {', '.join(SCHEMES)}")
    if not discretizations:
        raise ParameterError("discretizations: expected at least one")
    dur = (QUICK_DURATION if quick else FULL_DURATION) if duration is None else float(duration)
    if not (math.isfinite(dur) and dur >= STEADY_AFTER + 0.5):
        raise ParameterError(f"duration: expected a time >= {STEADY_AFTER + 0.5:g} s, got {dur}")
    pool = None
    if executor is None and workers != 1:
        pool = LocalPool(workers)  # one pool for every phase: its workers start once
        executor = pool
    engine = {"executor": executor, "workers": workers, "progress": progress}
    try:
        return _study(quick, discretizations, dur, on_case, engine, monte_carlo, samples, mc_dir)
    finally:
        if pool is not None:
            pool.stop()


def _study(
    quick: bool,
    discretizations: Sequence[str],
    dur: float,
    on_case: Callable[[Case], None] | None,
    engine: dict[str, Any],
    monte_carlo: bool,
    samples: int | None,
    mc_dir: str | os.PathLike[str] | None,
) -> RobustnessReport:
    wall0 = time.perf_counter()
    # The nominal runs come first: the torque limits are fractions of the peak
    # torque of the implicit one (else of the first that completed).
    nominal = _run_planned(
        [_plan("nominal", "none", d, 0.0) for d in discretizations], dur, on_case, engine
    )
    peaks = {
        c.discretization: list(c.metrics["peak_torque"]) for c in nominal if c.verdict != "diverged"
    }
    peak = peaks.get("implicit", next(iter(peaks.values()), None))
    planned = _fault_plans(quick, discretizations, peak)
    report = RobustnessReport(
        nominal + _run_planned(planned, dur, on_case, engine), dur, RATE, quick, 0.0
    )
    if monte_carlo:
        report.monte_carlo = _monte_carlo(quick, samples, dur, mc_dir, engine)
    report.wall_time = time.perf_counter() - wall0
    return report


def _plan(
    fault: str,
    level: str,
    disc: str,
    value: float,
    shown: dict[str, Any] | None = None,
    **faults: Any,
) -> _Planned:
    """One run to make: its faults (:func:`case_changes` keywords) and what the report shows."""
    settings = faults if shown is None else shown
    return _Planned(fault, level, disc, value, case_changes(disc, **faults), settings)


def _fault_plans(
    quick: bool, discretizations: Sequence[str], peak: list[float] | None
) -> list[_Planned]:
    """The one-fault runs, fault by fault, each level with every discretization.

    ``peak``: the nominal peak torque per joint [N m] the torque limits are
    fractions of; None (every nominal run diverged): no torque-limit runs.
    """
    planned: list[_Planned] = []
    for factor in QUICK_INERTIA if quick else INERTIA_FACTORS:
        planned += [
            _plan("inertia", f"{factor:g}x", d, factor, mass_scale=factor) for d in discretizations
        ]
    shown: dict[str, Any]
    for index, (label, delay, compensation) in enumerate(DELAY_CASES):
        shown = {"delay_samples": delay, "delay_compensation": compensation}
        planned += [
            _plan(
                "delay", label, d, float(index), shown, delay=delay, delay_compensation=compensation
            )
            for d in discretizations
        ]
    for sigma in QUICK_NOISE if quick else NOISE_LEVELS:
        level = f"{_sci(sigma)} rad, {_sci(sigma * RATE)} rad/s"
        shown = {"sigma_q": sigma, "sigma_v": sigma * RATE, "seed": NOISE_SEED}
        planned += [
            _plan("noise", level, d, sigma, shown, sigma_q=sigma, seed=NOISE_SEED)
            for d in discretizations
        ]
    fractions = () if peak is None else QUICK_TORQUE if quick else TORQUE_FRACTIONS
    for fraction in fractions:
        limit = [fraction * p for p in peak or ()]
        level = f"{fraction:g} ({', '.join(f'{x:.0f}' for x in limit)} N m)"
        planned += [
            _plan("torque limit", level, d, fraction, torque_limit=limit) for d in discretizations
        ]
    for friction in QUICK_FRICTION if quick else FRICTION_LEVELS:
        planned += [
            _plan("friction", f"{friction:g} N m", d, friction, friction=friction)
            for d in discretizations
        ]
    for damping in QUICK_DAMPING if quick else DAMPING_LEVELS:
        planned += [
            _plan("damping", f"{damping:g} N m s/rad", d, damping, damping=damping)
            for d in discretizations
        ]
    return planned


def _run_planned(
    planned: Sequence[_Planned],
    dur: float,
    on_case: Callable[[Case], None] | None,
    engine: dict[str, Any],
) -> list[Case]:
    """Run ``planned`` as one sweep; the cases in the order planned."""
    sweep = Sweep.from_cases(_case_tables(dur), [p.changes for p in planned])
    by_index: dict[int, Case] = {}

    def finished(rec: RunRecord) -> None:
        p = planned[rec.index]
        if rec.metrics is None:  # the run raised: the study's own cases never should
            raise ParameterError(f"{p.fault} {p.level} {p.discretization}: {rec.message}")
        verdict = _verdict(rec.status, rec.metrics)
        case = Case(p.fault, p.level, p.discretization, p.value, verdict, rec.metrics, p.settings)
        by_index[rec.index] = case
        if on_case is not None:
            on_case(case)

    run_sweep(sweep, keep_metrics=True, on_record=finished, **engine)
    return [by_index[i] for i in range(len(planned))]


def _monte_carlo(
    quick: bool,
    samples: int | None,
    dur: float,
    mc_dir: str | os.PathLike[str] | None,
    engine: dict[str, Any],
) -> list[dict[str, Any]]:
    """The Monte Carlo of combined uncertainties, every case: :func:`monte_carlo_summary` rows."""
    if samples is None:
        samples = QUICK_MONTE_CARLO_SAMPLES if quick else MONTE_CARLO_SAMPLES
    rows: list[dict[str, Any]] = []
    for name in MONTE_CARLO_CASES:
        sweep = monte_carlo_sweep(name, samples=samples, duration=dur)
        folder = None
        if mc_dir is not None:
            folder = Path(mc_dir) / f"monte-carlo-{name}{'-quick' if quick else ''}"
        result = run_sweep(sweep, folder, **engine)
        rows += monte_carlo_summary(name, sweep, result.rows)
    return rows


def write_report(report: RobustnessReport, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``robustness.md`` and ``robustness.json`` into ``out_dir`` atomically.

    Returns:
        The two paths.
    """
    out = Path(out_dir)
    md = write_text_atomic(out / "robustness.md", report.to_markdown())
    js = write_text_atomic(
        out / "robustness.json", json.dumps(report.to_dict(), indent=2, allow_nan=False) + "\n"
    )
    return [md, js]
