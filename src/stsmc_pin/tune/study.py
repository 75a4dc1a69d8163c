"""The Optuna study of ``stsmc-pin tune``: TPE over robust sets, resumable.

:func:`run_tune` asks Optuna's TPE sampler for the gains of a trial, runs
the trial's robust set on the sweep engine (this process, a
:class:`~stsmc_pin.sweep.LocalPool` shared by every trial, or a Dask
client), and tells Optuna the objective and the constraints
(:mod:`stsmc_pin.tune.evaluate`). The study lives in ``DIR/study.journal``
(Optuna's journal file storage): rerunning the same tune file continues
until the study holds ``trials`` completed trials, and a folder holding
another tune file is refused (``trials`` may grow: a larger number
continues the study). A trial cut by Ctrl-C is marked failed and not
counted; the next run asks a new one.

When the configuration's own values of the tuned keys lie in their ranges,
the first trial evaluates them (the preset), so the best trial is never
worse than the preset on the tuning's robust set.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stsmc_pin.config import tomllib
from stsmc_pin.errors import ConfigError, MissingDependencyError
from stsmc_pin.result import write_text_atomic
from stsmc_pin.sweep.engine import LocalPool
from stsmc_pin.tune.evaluate import Evaluation, evaluate
from stsmc_pin.tune.spec import TuneSpec

#: Files of a tune folder.
TUNE_FILE = "tune.toml"
STUDY_FILE = "study.journal"
STUDY_NAME = "stsmc-pin-tune"
#: User attributes of a trial that :mod:`stsmc_pin.tune.report` reads.
EVALUATION_ATTR = "evaluation"
PRESET_ATTR = "preset"


def import_optuna() -> Any:
    """Optuna, quiet; or an error saying how to install it.

    Raises:
        MissingDependencyError: Optuna is not installed.
    """
    try:
        import optuna
    except ImportError:
        raise MissingDependencyError(
            'stsmc-pin tune needs Optuna: pip install "stsmc_pin[tune]"'
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@dataclass
class TuneResult:
    """What :func:`run_tune` did.

    Attributes:
        spec: The tune file.
        study: The Optuna study.
        ran: Trials completed by this call.
        best: The best feasible trial (an Optuna ``FrozenTrial``), or None.
        wall_time: Wall time of this call [s].
        files: Output name to path (written by :mod:`stsmc_pin.tune.report`).
    """

    spec: TuneSpec
    study: Any
    ran: int
    best: Any
    wall_time: float
    files: dict[str, Path] = field(default_factory=dict)


def _same_tune(marker: Path, text: str) -> bool:
    """Whether ``marker`` holds this tune file, ``trials`` aside (it may grow)."""
    try:
        old = tomllib.loads(marker.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return False
    new = tomllib.loads(text)
    for data in (old, new):
        data.get("tune", {}).pop("trials", None)
    return bool(old == new)


def prepare(out: Path, spec: TuneSpec) -> None:
    """Create ``out`` with tune.toml, or check that it holds this same tune file.

    Raises:
        ConfigError: ``out`` holds another tune file, or a study without one.
    """
    text = spec.to_toml()
    marker = out / TUNE_FILE
    if marker.exists():
        if not _same_tune(marker, text):
            raise ConfigError(
                f"{out}: holds a different tuning (its tune.toml differs from this file); "
                "give another --out, or remove the folder to start again"
            )
        write_text_atomic(marker, text)  # the trial count may have grown
        return
    if (out / STUDY_FILE).exists():
        raise ConfigError(f"{out}: has a study but no tune.toml; give another --out")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(marker, text)


def open_study(out: Path, spec: TuneSpec) -> Any:
    """The study in ``out/study.journal`` (created if new), with stale trials marked failed."""
    optuna = import_optuna()
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    from optuna.trial import TrialState

    storage = JournalStorage(JournalFileBackend(str(out / STUDY_FILE)))
    study = optuna.create_study(
        study_name=STUDY_NAME, storage=storage, direction="minimize", load_if_exists=True
    )
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        # Only one tune runs on a folder: a running trial is one a killed run left.
        storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL)
    # Seeded by the trials already there, so a resumed study does not replay the
    # first trials' draws.
    study.sampler = optuna.samplers.TPESampler(
        seed=spec.seed + len(study.trials),
        n_startup_trials=max(2, min(10, spec.trials // 3)),
    )
    return study


def completed(study: Any) -> list[Any]:
    """The study's completed trials."""
    from optuna.trial import TrialState

    return list(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def trial_evaluation(trial: Any) -> Evaluation | None:
    """A trial's evaluation, from its user attributes."""
    data = trial.user_attrs.get(EVALUATION_ATTR)
    return None if data is None else Evaluation.from_dict(data)


def best_trial(study: Any) -> Any:
    """The completed feasible trial of lowest value (first on ties), or None."""
    best = None
    for trial in completed(study):
        evaluation = trial_evaluation(trial)
        if evaluation is None or not evaluation.feasible or not math.isfinite(trial.value):
            continue
        if best is None or trial.value < best.value:
            best = trial
    return best


def _progress(total: int, initial: int, enabled: bool | None) -> Any:
    from tqdm import tqdm

    show = sys.stderr.isatty() if enabled is None else enabled
    return tqdm(total=total, initial=initial, disable=not show, unit="trial", file=sys.stderr)


def _enqueue_preset(study: Any, spec: TuneSpec) -> None:
    """Queue the preset's values, unless a completed or waiting trial has them."""
    from optuna.trial import TrialState

    preset = spec.preset_params()
    if preset is None or any(t.user_attrs.get(PRESET_ATTR) for t in completed(study)):
        return
    if not study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        study.enqueue_trial(preset)


def _run_trial(
    study: Any, spec: TuneSpec, executor: Any, preset: dict[str, float] | None
) -> Evaluation:
    from optuna.trial import TrialState

    trial = study.ask()
    try:
        params = {
            name: trial.suggest_float(name, p.low, p.high, log=p.kind == "loguniform")
            for p in spec.params
            for name in p.names
        }
        evaluation = evaluate(spec, spec.trial_sweep(params), executor)
    except BaseException:
        study.tell(trial, state=TrialState.FAIL)
        raise
    trial.set_user_attr(EVALUATION_ATTR, evaluation.to_dict())
    trial.set_user_attr(PRESET_ATTR, params == preset)
    for name, value in evaluation.constraints.items():
        trial.set_constraint(name, value)
    study.tell(trial, evaluation.value)
    return evaluation


def run_tune(
    spec: TuneSpec,
    out_dir: str | os.PathLike[str],
    *,
    executor: Any = None,
    workers: int | None = 1,
    progress: bool | None = None,
    report: bool = True,
) -> TuneResult:
    """Run the study until it holds ``spec.trials`` completed trials, then write the outputs.

    Args:
        spec: The tune file.
        out_dir: The tune folder (tune.toml, study.journal, trials.csv,
            best.toml, figures, report.md; see :mod:`stsmc_pin.tune.report`).
        executor: Where the robust sets run: a
            :class:`~stsmc_pin.sweep.LocalPool`, a
            :class:`concurrent.futures.Executor` or a Dask ``Client``;
            None: ``workers`` local processes (one pool for every trial).
        workers: Local worker processes when ``executor`` is None; 1 runs
            in this process; None: one per core.
        progress: A progress bar of the trials on stderr; None: when stderr
            is a terminal.
        report: Write best.toml, the figures and report.md at the end.

    Returns:
        The study and its best feasible trial.

    Raises:
        ConfigError: ``out_dir`` holds another tune file, or a bad worker count.
        MissingDependencyError: Optuna is not installed.
        SweepError: The executor lost runs; the trials told stay.
        KeyboardInterrupt: Ctrl-C; the trials told stay.
    """
    import_optuna()
    wall0 = time.perf_counter()
    out = Path(out_dir)
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError(f"workers: expected an integer >= 1, got {workers!r}")
    prepare(out, spec)
    study = open_study(out, spec)
    start = len(completed(study))
    _enqueue_preset(study, spec)
    pool: LocalPool | None = None
    if executor is None and (workers is None or workers > 1):
        pool = LocalPool(workers)
        executor = pool
    try:
        ran = _run_trials(study, spec, executor, out, start, progress)
        result = TuneResult(spec, study, ran, best_trial(study), 0.0)
        if report:
            from stsmc_pin.tune.report import write_outputs

            result.files = write_outputs(result, out, executor=executor)
    finally:
        if pool is not None:
            pool.stop()
    result.wall_time = time.perf_counter() - wall0
    return result


def _run_trials(
    study: Any, spec: TuneSpec, executor: Any, out: Path, start: int, progress: bool | None
) -> int:
    """Trials until the study holds ``spec.trials`` completed ones; trials.csv after each."""
    from stsmc_pin.tune.report import write_trials_csv

    preset = spec.preset_params()
    bar = _progress(spec.trials, min(start, spec.trials), progress)
    ran = 0
    try:
        while len(completed(study)) < spec.trials:
            _run_trial(study, spec, executor, preset)
            ran += 1
            write_trials_csv(study, spec, out)
            best = best_trial(study)
            bar.set_postfix_str("none feasible" if best is None else f"best {best.value:.3g}")
            bar.update(1)
    finally:
        bar.close()
    return ran
