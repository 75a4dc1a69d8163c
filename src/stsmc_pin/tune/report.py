"""What a tuning leaves in its folder: trials.csv, best.toml, the figures and report.md.

* ``trials.csv``: one row per trial (number, state, each parameter, the
  objective, its parts, feasibility and each constraint, runs by status,
  largest saturation fraction), rewritten after every trial;
* ``best.toml``: the configuration with the best feasible trial's values,
  resolved (every default filled in, paths absolute): ``stsmc-pin run``
  runs it as it is;
* ``history.png``: each trial's objective (infeasible ones marked) and the
  best so far; ``importance.png``: each parameter's importance, by Optuna's
  PED-ANOVA evaluator (which needs no scikit-learn), over the completed
  trials with a finite objective;
* ``holdout.json`` and ``report.md``: the preset and the best trial run on
  the held-out robust set (``[tune.robust] holdout_seed``, draws the tuning
  never saw), every metric of the sweep summary side by side. The held-out
  evaluations are kept in holdout.json, so a rerun does not run them again.
"""

from __future__ import annotations

import csv
import io
import json
import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stsmc_pin.config import Experiment, to_toml
from stsmc_pin.result import write_text_atomic
from stsmc_pin.sweep.runs import METRIC_COLUMNS
from stsmc_pin.sweep.spec import _lookup
from stsmc_pin.tune.evaluate import Evaluation, evaluate
from stsmc_pin.tune.spec import TuneSpec

if TYPE_CHECKING:
    from stsmc_pin.tune.study import TuneResult

#: Statistics of each metric in the sweep summary.
STATISTICS = ("min", "median", "p95", "max")


def _cell(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return repr(x) if math.isfinite(x) else "inf"
    return str(x)


def write_trials_csv(study: Any, spec: TuneSpec, out: Path) -> Path:
    """Write ``out/trials.csv``: one row per trial of the study."""
    from stsmc_pin.tune.study import PRESET_ATTR, trial_evaluation

    constraint_names = ["failed", "limit_exceeded"]
    if spec.max_saturation_fraction is not None:
        constraint_names.append("saturation")
    statuses = ("completed", "diverged", "limit_exceeded", "error")
    header = [
        "trial",
        "state",
        "preset",
        *spec.param_names,
        "value",
        f"{spec.objective}_q{spec.quantile:g}",
        f"chattering_max_q{spec.quantile:g}",
        "feasible",
        *(f"constraint_{c}" for c in constraint_names),
        *(f"runs_{s}" for s in statuses),
        "saturation_max",
    ]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for trial in study.trials:
        ev = trial_evaluation(trial)
        row: list[Any] = [
            trial.number,
            trial.state.name.lower(),
            "true" if trial.user_attrs.get(PRESET_ATTR) else "false",
            *(trial.params.get(name) for name in spec.param_names),
        ]
        if ev is None:
            row += [""] * (len(header) - len(row))
        else:
            row += [
                ev.value,
                ev.objective_quantile,
                ev.chattering_quantile,
                "true" if ev.feasible else "false",
                *(ev.constraints.get(c) for c in constraint_names),
                *(ev.counts.get(s, 0) for s in statuses),
                ev.saturation_max,
            ]
        writer.writerow([_cell(x) for x in row])
    return write_text_atomic(out / "trials.csv", buffer.getvalue())


def best_toml(spec: TuneSpec, trial: Any) -> str:
    """The resolved configuration of a trial's values, with a header saying where it came from."""
    experiment = Experiment.from_dict(spec.trial_tables(trial.params), spec.base_dir)
    values = ", ".join(f"{k} = {v:.6g}" for k, v in trial.params.items())
    origin = f" of {spec.path}" if spec.path else ""
    header = (
        f"stsmc-pin tune: trial {trial.number}{origin}, the best feasible one "
        f"({spec.objective} q{spec.quantile:g} = {trial.value:.4g} on its robust set).\n"
        f"Tuned: {values}.\nRun it with: stsmc-pin run best.toml"
    )
    return to_toml(experiment.config, header=header)


def _figures(result: TuneResult, out: Path) -> dict[str, Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from stsmc_pin.figures import save_figure
    from stsmc_pin.tune.study import completed, trial_evaluation

    spec = result.spec
    files: dict[str, Path] = {}
    trials = [t for t in completed(result.study) if t.value is not None]
    if not trials:
        return files
    numbers = np.array([t.number for t in trials])
    values = np.array([t.value for t in trials], dtype=float)
    feasible = np.array([bool((e := trial_evaluation(t)) and e.feasible) for t in trials])
    shown = np.isfinite(values)
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ok, bad = shown & feasible, shown & ~feasible
    ax.scatter(numbers[ok], values[ok], s=14, color="C0", label="feasible")
    ax.scatter(numbers[bad], values[bad], s=14, color="C3", marker="x", label="infeasible")
    best = np.where(feasible & shown, values, np.inf)
    running = np.minimum.accumulate(best)
    steps = np.isfinite(running)
    ax.step(numbers[steps], running[steps], where="post", color="C1", label="best feasible")
    if ok.any() and values[shown].min() > 0 and values[shown].max() > 10 * values[shown].min():
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel(f"objective: {spec.objective} q{spec.quantile:g}")
    ax.set_title(f"{len(trials)} trials, {int(ok.sum())} feasible")
    ax.legend(fontsize="small")
    files["history"] = save_figure(fig, out / "history.png")

    importance = param_importances(result.study, spec)
    if importance:
        fig = Figure(figsize=(6.4, 0.6 + 0.5 * len(importance)), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        names = list(importance)[::-1]
        ax.barh(names, [importance[n] for n in names], color="C0")
        ax.set_xlabel("importance (PED-ANOVA, Optuna)")
        files["importance"] = save_figure(fig, out / "importance.png")
    return files


def _finite_value(trial: Any) -> float:
    value = trial.value
    return float(value) if value is not None and math.isfinite(value) else 1e300


def param_importances(study: Any, spec: TuneSpec) -> dict[str, float]:
    """Each parameter's importance by Optuna's PED-ANOVA evaluator; empty if it cannot tell.

    PED-ANOVA (Optuna's ``PedAnovaImportanceEvaluator``) needs no
    scikit-learn, unlike the default fANOVA evaluator. Only completed trials
    with a finite objective count; fewer than 4 of them, or one parameter,
    give no importance.
    """
    import optuna
    from optuna.importance import PedAnovaImportanceEvaluator, get_param_importances

    finite = [
        t
        for t in study.get_trials(deepcopy=False)
        if t.value is not None and math.isfinite(t.value)
    ]
    if len(finite) < 4 or len(spec.param_names) < 2:
        return {}
    try:
        with warnings.catch_warnings():  # its note that lower is better: it is, here
            warnings.simplefilter("ignore", UserWarning)
            found = get_param_importances(
                study,
                evaluator=PedAnovaImportanceEvaluator(),
                params=spec.param_names,
                target=_finite_value,
            )
    except (ValueError, RuntimeError, ZeroDivisionError, optuna.exceptions.OptunaError):
        return {}
    return {k: float(v) for k, v in found.items()}


def _holdout(
    spec: TuneSpec, label: str, params: Mapping[str, float] | None, out: Path, executor: Any
) -> Evaluation:
    """The held-out evaluation of ``params`` (None: the preset), kept in holdout.json."""
    path = out / "holdout.json"
    cache: dict[str, Any] = {}
    if path.exists():
        try:
            cache = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            cache = {}
    key = json.dumps({"label": label, "params": params}, sort_keys=True)
    if key in cache:
        return Evaluation.from_dict(cache[key])
    evaluation = evaluate(spec, spec.trial_sweep(params, holdout=True), executor)
    cache[key] = evaluation.to_dict()
    write_text_atomic(path, json.dumps(cache, indent=2, allow_nan=False) + "\n")
    return evaluation


def _fmt(x: float | None) -> str:
    if x is None:
        return "n/a"
    if not math.isfinite(x):
        return "inf"
    return f"{x:.3g}"


def _ratio(a: float | None, b: float | None) -> str:
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or a == 0:
        return ""
    return f"{b / a:.3g}"


def holdout_table(spec: TuneSpec, preset: Evaluation, tuned: Evaluation) -> str:
    """The Markdown table of the preset and the tuned gains on the held-out set."""
    lines = [
        "| quantity | preset | tuned | tuned / preset |",
        "|---|---|---|---|",
    ]
    q = f"q{spec.quantile:g}"
    lines.append(
        f"| objective ({spec.objective} {q}"
        + (f" + {spec.chattering_weight:g} chattering_max {q}" if spec.chattering_weight else "")
        + f") | {_fmt(preset.value)} | {_fmt(tuned.value)} | {_ratio(preset.value, tuned.value)} |"
    )
    units = {
        "rms_error_max": "rad",
        "max_error_max": "rad",
        "peak_torque_max": "N m",
        "chattering_max": "N m",
    }
    for column in METRIC_COLUMNS:
        a = preset.summary["metrics"][column]
        b = tuned.summary["metrics"][column]
        for stat in STATISTICS:
            lines.append(
                f"| {column} {stat} [{units[column]}] | {_fmt(a[stat])} | {_fmt(b[stat])} "
                f"| {_ratio(a[stat], b[stat])} |"
            )
    for label, get in (
        ("saturation fraction, worst run", lambda e: f"{e.saturation_max:.1%}"),
        (
            "runs by status",
            lambda e: ", ".join(f"{k} {v}" for k, v in e.counts.items()) or "none",
        ),
        ("feasible (constraints of the tuning)", lambda e: "yes" if e.feasible else "no"),
    ):
        lines.append(f"| {label} | {get(preset)} | {get(tuned)} | |")
    sa, sb = preset.summary["success"], tuned.summary["success"]
    lines.append(
        f"| success ({sa['definition']}) | {sa['count']}/{sa['n']} "
        f"(95 % CI {sa['ci95'][0]:.0%} to {sa['ci95'][1]:.0%}) | {sb['count']}/{sb['n']} "
        f"(95 % CI {sb['ci95'][0]:.0%} to {sb['ci95'][1]:.0%}) | |"
    )
    return "\n".join(lines) + "\n"


def _report(result: TuneResult, preset: Evaluation | None, tuned: Evaluation | None) -> str:
    from stsmc_pin.tune.study import PRESET_ATTR, completed

    spec, best = result.spec, result.best
    trials = completed(result.study)
    out = io.StringIO()
    out.write(_report_intro(spec, trials))
    if best is None:
        out.write("**No trial met the constraints**: best.toml was not written.\n")
        return out.getvalue()
    out.write(
        f"Best feasible trial: {best.number}, objective {best.value:.4g} on the robust set.\n\n"
    )
    out.write(_params_table(spec, best.params))
    if spec.preset_params() is not None:
        ran = [t for t in trials if t.user_attrs.get(PRESET_ATTR)]
        if ran:
            out.write(
                f"\nTrial {ran[0].number} ran the preset's values: objective "
                f"{_fmt(ran[0].value)} on the robust set.\n"
            )
    assert preset is not None and tuned is not None
    out.write(
        f"\n## Held-out robust set\n\nThe preset and the tuned gains on {spec.holdout.n_runs} "
        f"fresh draws of the robust set (seed {spec.holdout.seed}, never seen by the tuning); "
        "metrics are the worst joint of each run, statistics over the completed runs.\n\n"
    )
    out.write(holdout_table(spec, preset, tuned))
    return out.getvalue()


def _report_intro(spec: TuneSpec, trials: list[Any]) -> str:
    """The report's title and its paragraph on the search, objective and constraints."""
    from stsmc_pin.tune.study import trial_evaluation

    feasible = sum(bool((e := trial_evaluation(t)) and e.feasible) for t in trials)
    origin = f" `{spec.path.name}`" if spec.path else ""
    weight = (
        f" plus {spec.chattering_weight:g} x that of `chattering_max`"
        if spec.chattering_weight
        else ""
    )
    saturation = (
        f", and no joint saturates more than {spec.max_saturation_fraction:.1%} of the samples"
        if spec.max_saturation_fraction is not None
        else ""
    )
    return (
        f"# Tuning{origin}\n\n"
        f"{len(trials)} completed trials ({feasible} feasible) of Optuna's TPE sampler, seed "
        f"{spec.seed}; each trial ran its gains on {spec.robust.n_runs} robust runs (seed "
        f"{spec.robust.seed}). Objective: the {spec.quantile:g}-quantile over the robust set "
        f"of `{spec.objective}`{weight}, to minimize. Feasible: every run completes"
        + ("" if spec.allow_limit_exceeded else " within the URDF limits")
        + f"{saturation}.\n\n"
    )


def _params_table(spec: TuneSpec, tuned: Mapping[str, float]) -> str:
    """Each tuned parameter: its range, the configuration's (preset's) value and the tuned one."""
    lines = ["| parameter | range | preset | tuned |", "|---|---|---|---|"]
    config = Experiment.from_dict(spec.tables, spec.base_dir).config
    for p in spec.params:
        _, value = _lookup(config, p.key)
        for j, name in enumerate(p.names):
            if isinstance(value, list):
                shown = f"{value[j]:.4g}" if p.width else ", ".join(f"{v:.4g}" for v in value)
            else:
                shown = "n/a" if value is None else f"{value:.4g}"
            lines.append(
                f"| `{name}` | {p.kind} [{p.low:g}, {p.high:g}] | {shown} | {tuned[name]:.4g} |"
            )
    return "\n".join(lines) + "\n"


def write_outputs(result: TuneResult, out: Path, *, executor: Any = None) -> dict[str, Path]:
    """Write trials.csv, best.toml, the figures, holdout.json and report.md into ``out``.

    The held-out runs use ``executor`` (as :func:`~stsmc_pin.tune.evaluate.evaluate`).
    """
    spec = result.spec
    files = {
        "tune": out / "tune.toml",
        "study": out / "study.journal",
        "trials": write_trials_csv(result.study, spec, out),
    }
    files.update(_figures(result, out))
    preset = tuned = None
    if result.best is not None:
        files["best"] = write_text_atomic(out / "best.toml", best_toml(spec, result.best))
        preset = _holdout(spec, "preset", None, out, executor)
        tuned = _holdout(
            spec, f"trial {result.best.number}", dict(result.best.params), out, executor
        )
        files["holdout"] = out / "holdout.json"
    files["report"] = write_text_atomic(out / "report.md", _report(result, preset, tuned))
    return files
