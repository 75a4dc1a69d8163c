"""``stsmc-pin tune``: robust gain tuning with Optuna on the sweep engine.

The tuned case is the paper's 2-link arm with ``beta = 1`` (the paper uses
17 and 20): a preset built to be poorly tuned, whose error after 1 s is
large. Runs are 1.5 s long and the robust sets 2 draws, so a tuning of a
few trials takes seconds.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stsmc_pin.cli import main
from stsmc_pin.config import Experiment, tomllib
from stsmc_pin.errors import ConfigError, MissingDependencyError
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.sweep.engine import SweepResult
from stsmc_pin.sweep.runs import RunRecord
from stsmc_pin.tune import Evaluation, TuneSpec, best_trial, judge, run_tune
from stsmc_pin.tune import study as study_module

optuna = pytest.importorskip("optuna")  # in the dev extra: always there in CI

#: A poorly tuned case: the paper's arm with a tenth of its surface gain.
POOR = """
[controller]
beta = 1.0

[simulation]
duration = 1.5

[tune]
trials = {trials}
seed = 3

[tune.vary]
"controller.beta" = {{ loguniform = [0.5, 60.0] }}

[tune.robust]
samples = 2

[tune.robust.vary]
"plant.mass_scale" = {{ uniform = [0.9, 1.3] }}
"""


def _write(tmp_path: Path, text: str, name: str = "tune.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _trials(out: Path) -> list[dict[str, str]]:
    with (out / "trials.csv").open(encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def _quantile(values: list[float], q: float) -> float:
    """Inverted-CDF quantile, written afresh: the ceil(q n)-th smallest value."""
    ordered = sorted(values)
    return ordered[max(0, math.ceil(q * len(ordered)) - 1)]


def test_a_small_tuning_beats_the_poor_preset(tmp_path: Path) -> None:
    spec = TuneSpec.from_toml(_write(tmp_path, POOR.format(trials=5)))
    out = tmp_path / "out"
    result = run_tune(spec, out, workers=1, progress=False)
    rows = _trials(out)
    assert len(rows) == 5
    # Trial 0 is the preset (beta = 1), queued before the sampler's trials.
    assert rows[0]["preset"] == "true" and float(rows[0]["controller.beta"]) == 1.0
    assert all(r["preset"] == "false" for r in rows[1:])
    preset_value = float(rows[0]["value"])
    assert result.best is not None
    assert result.best.value < 0.1 * preset_value
    assert result.best.params["controller.beta"] > 2.0
    # The report's held-out comparison (another seed) agrees.
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "seed 4, never seen by the tuning" in text
    held = json.loads((out / "holdout.json").read_text(encoding="utf-8"))
    preset = next(v for k, v in held.items() if '"preset"' in k)
    tuned = next(v for k, v in held.items() if '"preset"' not in k)
    assert tuned["value"] < 0.1 * preset["value"]
    for name in ("history.png", "best.toml", "tune.toml", "study.journal", "holdout.json"):
        assert (out / name).is_file(), name
    # best.toml is a configuration that runs as it is, with the tuned beta.
    best = Experiment.from_toml(out / "best.toml")
    beta = np.broadcast_to(best.config["controller"]["beta"], (2,))
    assert beta == pytest.approx([result.best.params["controller.beta"]] * 2)
    assert (
        main(
            [
                "run",
                str(out / "best.toml"),
                "--out",
                str(tmp_path / "run"),
                "--no-replay",
                "--no-figures",
            ]
        )
        == 0
    )


def test_the_held_out_set_is_fresh_and_the_report_holds_every_summary_metric(
    tmp_path: Path,
) -> None:
    spec = TuneSpec.from_toml(_write(tmp_path, POOR.format(trials=3)))
    # Same robust keys, other draws.
    assert spec.holdout.seed != spec.robust.seed
    train = [spec.robust.values(i) for i in range(spec.robust.n_runs)]
    held = [spec.holdout.values(i) for i in range(spec.holdout.n_runs)]
    assert not any(a == b for a in train for b in held)
    run_tune(spec, tmp_path / "out", workers=1, progress=False)
    text = (tmp_path / "out" / "report.md").read_text(encoding="utf-8")
    for column in ("rms_error_max", "max_error_max", "peak_torque_max", "chattering_max"):
        for stat in ("min", "median", "p95", "max"):
            assert f"| {column} {stat} [" in text
    assert "| success (status completed) |" in text
    # The held-out rows of the preset really are the preset run on the held-out draws.
    cache = json.loads((tmp_path / "out" / "holdout.json").read_text(encoding="utf-8"))
    preset = next(v for k, v in cache.items() if '"preset"' in k)
    rms = []
    for i in range(spec.holdout.n_runs):
        tables = spec.holdout.run_tables(spec.holdout.values(i))
        m = compute_metrics(Experiment.from_dict(tables, tmp_path).run(progress=False))
        rms.append(max(m["rms_error"]))
    assert preset["summary"]["metrics"]["rms_error_max"]["median"] == pytest.approx(
        float(np.median(rms)), rel=1e-12
    )
    assert preset["objective_quantile"] == pytest.approx(_quantile(rms, 0.9), rel=1e-12)


def test_rerunning_continues_without_redoing_trials(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _write(tmp_path, POOR.format(trials=4))
    out = tmp_path / "out"
    calls: list[int] = []
    real = study_module.evaluate

    def cut_on_third(*args: Any) -> Evaluation:
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(study_module, "evaluate", cut_on_third)
    with pytest.raises(KeyboardInterrupt):
        run_tune(TuneSpec.from_toml(path), out, workers=1, progress=False)
    first = _trials(out)
    assert [r["state"] for r in first] == ["complete", "complete"]
    monkeypatch.setattr(study_module, "evaluate", real)

    counted: list[int] = []

    def counting(*args: Any) -> Evaluation:
        counted.append(1)
        return real(*args)

    monkeypatch.setattr(study_module, "evaluate", counting)
    result = run_tune(TuneSpec.from_toml(path), out, workers=1, progress=False)
    assert result.ran == 2 and len(counted) == 2  # only the missing trials ran
    rows = _trials(out)
    states = [r["state"] for r in rows]
    assert states.count("complete") == 4 and states.count("fail") == 1  # the cut trial
    assert rows[:2] == first  # earlier trials unchanged
    params = [r["controller.beta"] for r in rows if r["state"] == "complete"]
    assert len(set(params)) == 4  # the resumed sampler does not replay earlier draws

    # The same file again: nothing to do. More trials: the study continues.
    assert run_tune(TuneSpec.from_toml(path), out, workers=1, progress=False).ran == 0
    more = run_tune(
        TuneSpec.from_toml(_write(tmp_path, POOR.format(trials=5))), out, workers=1, progress=False
    )
    assert more.ran == 1 and len(_trials(out)) == 6


def test_a_folder_of_another_tuning_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_tune(
        TuneSpec.from_toml(_write(tmp_path, POOR.format(trials=1))),
        out,
        workers=1,
        progress=False,
        report=False,
    )
    other = _write(tmp_path, POOR.format(trials=1).replace("seed = 3", "seed = 4"), "b.toml")
    with pytest.raises(ConfigError, match="holds a different tuning"):
        run_tune(TuneSpec.from_toml(other), out, workers=1, progress=False)


def _record(i: int, status: str, rms: float | None, saturation: float = 0.0) -> RunRecord:
    values = {
        "rms_error_max": rms,
        "max_error_max": rms,
        "peak_torque_max": 1.0,
        "chattering_max": 0.5,
    }
    return RunRecord(i, status, values, "", 0.0, {"saturation_fraction": [0.0, saturation]})


def test_judge_counts_failed_runs_and_checks_the_constraints(tmp_path: Path) -> None:
    text = POOR.format(trials=1).replace("seed = 3", "seed = 3\nmax_saturation_fraction = 0.1")
    spec = TuneSpec.from_toml(_write(tmp_path, text))
    sweep = spec.trial_sweep(None)

    def verdict(*records: RunRecord) -> Evaluation:
        rows = {
            r.index: {
                "status": r.status,
                "max_error_max": "",
                "rms_error_max": "",
                "peak_torque_max": "",
                "chattering_max": "",
            }
            for r in records
        }
        return judge(spec, SweepResult(sweep, rows, {r.index: r for r in records}))

    rms = [3e-3, 1e-3, 2e-3, 5e-4, 4e-3]
    ok = verdict(*(_record(i, "completed", x) for i, x in enumerate(rms)))
    assert ok.feasible and ok.value == pytest.approx(_quantile(rms, 0.9))
    # A diverged run counts as infinite and makes the trial infeasible.
    diverged = verdict(_record(0, "completed", 1e-3), _record(1, "diverged", None))
    assert not diverged.feasible and diverged.constraints["failed"] == 1.0
    assert math.isinf(diverged.value)
    # Leaving the URDF limits is a violation (allow_limit_exceeded = false).
    limit = verdict(_record(0, "completed", 1e-3), _record(1, "limit_exceeded", 1e-4))
    assert not limit.feasible and limit.constraints["limit_exceeded"] == 1.0
    # Saturating above the bound is a violation.
    sat = verdict(_record(0, "completed", 1e-3, saturation=0.25))
    assert not sat.feasible and sat.constraints["saturation"] == pytest.approx(0.15)


def test_a_constraint_violation_is_never_best(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The lowest objective of the study belongs to an infeasible trial.
    values = iter([5e-3, 1e-6, 2e-3, 1e-7])

    def fake(spec: TuneSpec, sweep: Any, executor: Any) -> Evaluation:
        value = next(values, 1.0)
        infeasible = value < 1e-5
        constraints = {"failed": 0.0, "limit_exceeded": 1.0 if infeasible else 0.0}
        return Evaluation(
            value, value, 0.0, constraints, {"completed": 2}, 0.0, {"metrics": {}, "success": {}}
        )

    monkeypatch.setattr(study_module, "evaluate", fake)
    out = tmp_path / "out"
    result = run_tune(
        TuneSpec.from_toml(_write(tmp_path, POOR.format(trials=4))),
        out,
        workers=1,
        progress=False,
        report=False,
    )
    assert result.best is not None
    assert result.best.value == pytest.approx(2e-3)
    assert best_trial(result.study).number == result.best.number
    rows = _trials(out)
    assert [r["feasible"] for r in rows] == ["true", "false", "true", "false"]


def test_no_feasible_trial_writes_no_best(tmp_path: Path) -> None:
    # A 1 N m torque limit saturates every trial; no saturation is allowed.
    text = (
        POOR.format(trials=2)
        .replace("duration = 1.5", "duration = 1.5\ntorque_limit = 1.0")
        .replace("seed = 3", "seed = 3\nmax_saturation_fraction = 0.0")
    )
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["tune", str(path), "--out", str(out), "--workers", "1"]) == 1
    assert not (out / "best.toml").exists()
    assert "No trial met the constraints" in (out / "report.md").read_text(encoding="utf-8")
    assert all(r["feasible"] == "false" for r in _trials(out))


BAD = [
    ("trails = 3", "tune.trails: unknown key"),
    ("trials = 0", "tune.trials: expected an integer >= 1, got 0"),
    ('objective = "speed"', "tune.objective: 'speed' unknown; accepted: rms_error_max"),
    ("quantile = 1.5", "tune.quantile: expected a number in (0, 1], got 1.5"),
    ("quantile = 0.0", "tune.quantile: expected a number > 0"),
    ("chattering_weight = -1.0", "tune.chattering_weight: expected a number >= 0"),
    ('allow_limit_exceeded = "no"', "tune.allow_limit_exceeded: expected true or false"),
    ("max_saturation_fraction = 2.0", "tune.max_saturation_fraction: expected a number in [0, 1]"),
]
BAD_VARY = [
    ('"beta" = { uniform = [1.0, 2.0] }', 'tune.vary."beta": expected a dotted configuration key'),
    ('"controller.beta" = { normal = [1.0, 2.0] }', 'tune.vary."controller.beta".normal: unknown'),
    ('"controller.beta" = { loguniform = [0.0, 2.0] }', "expected 0 < lo < hi, got [0, 2]"),
    ('"controller.beta" = { uniform = [5.0, 1.0] }', "expected lo < hi, got [5, 1]"),
    ('"controller.beta" = { uniform = [1.0] }', "expected [lo, hi], two finite numbers"),
    ('"controller.beta" = 3.0', 'tune.vary."controller.beta": expected a table'),
    ('"controller.beta" = { uniform = [-5.0, 1.0] }', "the value -5 is refused: controller.beta"),
    ('"controller.nope" = { uniform = [1.0, 2.0] }', "controller.nope: unknown key"),
    ('"controller.beta" = { uniform = [1.0, 2.0], per_joint = 1 }', "per_joint: expected true"),
]
BAD_ROBUST = [
    ("samples = 0", "tune.robust.samples: expected an integer >= 1, got 0"),
    ("holdout_seed = 0\nseed = 0", "tune.robust.holdout_seed: must differ"),
    ("colour = 1", "tune.robust.colour: unknown key"),
]


def _cli_error(tmp_path: Path, text: str, capsys: pytest.CaptureFixture[str]) -> str:
    path = _write(tmp_path, text)
    out = tmp_path / "never"
    status = main(["tune", str(path), "--out", str(out), "--workers", "1"])
    err = capsys.readouterr().err
    assert status == 2, err
    assert not out.exists()  # checked before anything is written
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(("line", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_tune_keys_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, message: str
) -> None:
    text = POOR.format(trials=2)
    if line.startswith("trials"):
        text = text.replace("trials = 2", line)
    else:
        text = text.replace("seed = 3", f"seed = 3\n{line}")
    assert message in _cli_error(tmp_path, text, capsys)


@pytest.mark.parametrize(("line", "message"), BAD_VARY, ids=[b[0] for b in BAD_VARY])
def test_bad_tuned_ranges_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, message: str
) -> None:
    text = POOR.format(trials=2).replace('"controller.beta" = { loguniform = [0.5, 60.0] }', line)
    assert message in _cli_error(tmp_path, text, capsys)


@pytest.mark.parametrize(("line", "message"), BAD_ROBUST, ids=[b[0] for b in BAD_ROBUST])
def test_bad_robust_sets_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, message: str
) -> None:
    text = POOR.format(trials=2).replace("samples = 2", line)
    assert message in _cli_error(tmp_path, text, capsys)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[robot]\n", "tune: a tune file needs a [tune] table"),
        ("[tune]\ntrials = 2\n", "tune.vary: expected a table of the dotted keys to tune"),
        (
            POOR.format(trials=2).replace(
                '"plant.mass_scale" = { uniform = [0.9, 1.3] }',
                '"controller.beta" = { uniform = [1.0, 2.0] }',
            ),
            'tune.robust.vary."controller.beta": is also tuned',
        ),
        (
            POOR.format(trials=2).replace("uniform = [0.9, 1.3]", "uniform = [-1.0, 1.3]"),
            'tune.robust.vary."plant.mass_scale": the value -1.0 is refused',
        ),
    ],
)
def test_bad_tune_files_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    assert message in _cli_error(tmp_path, text, capsys)


def test_without_optuna_the_command_says_how_to_install_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna raises ImportError
    with pytest.raises(MissingDependencyError, match=r'pip install "stsmc_pin\[tune\]"'):
        study_module.import_optuna()
    line = _cli_error(tmp_path, POOR.format(trials=2), capsys)
    assert 'pip install "stsmc_pin[tune]"' in line


def test_resolved_tune_file_reads_back_to_the_same_tuning(tmp_path: Path) -> None:
    spec = TuneSpec.from_toml(_write(tmp_path, POOR.format(trials=2)))
    again = TuneSpec.from_dict(tomllib.loads(spec.to_toml()), tmp_path)
    assert again.to_dict() == spec.to_dict()
    assert again.robust.to_dict() == spec.robust.to_dict()


def test_per_joint_parameters_are_one_optuna_parameter_per_joint(tmp_path: Path) -> None:
    text = POOR.format(trials=2).replace(
        "{ loguniform = [0.5, 60.0] }", "{ loguniform = [0.5, 60.0], per_joint = true }"
    )
    spec = TuneSpec.from_toml(_write(tmp_path, text))
    assert spec.param_names == ["controller.beta[0]", "controller.beta[1]"]
    assert spec.preset_params() == {"controller.beta[0]": 1.0, "controller.beta[1]": 1.0}
    tables = spec.trial_tables({"controller.beta[0]": 3.0, "controller.beta[1]": 4.0})
    assert Experiment.from_dict(tables, tmp_path).config["controller"]["beta"] == [3.0, 4.0]


def test_dask_gives_the_same_trials_as_this_process(tmp_path: Path, dask_client: Any) -> None:
    path = _write(tmp_path, POOR.format(trials=3))
    run_tune(TuneSpec.from_toml(path), tmp_path / "inline", workers=1, progress=False, report=False)
    run_tune(
        TuneSpec.from_toml(path),
        tmp_path / "dask",
        executor=dask_client,
        progress=False,
        report=False,
    )
    assert _trials(tmp_path / "dask") == _trials(tmp_path / "inline")
