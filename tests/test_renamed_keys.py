"""Former names of configuration tables and keys: read as the new ones, with one warning."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from stsmc_pin.cli import main
from stsmc_pin.config import Experiment, tomllib
from stsmc_pin.errors import ConfigError, RenamedKeyWarning
from stsmc_pin.sweep.spec import Sweep
from stsmc_pin.tune import TuneSpec

SINE = {"kind": "sine", "amplitude": 0.2, "frequency": 0.25}
SHORT = {"simulation": {"duration": 0.05}}


def test_the_former_trajectory_table_is_read_as_reference_with_one_warning() -> None:
    with pytest.warns(RenamedKeyWarning) as caught:
        old = Experiment.from_dict({"trajectory": SINE, **SHORT})
    assert [str(w.message) for w in caught] == [
        "trajectory: renamed; write [reference] (the former name is read for now)"
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new name warns of nothing
        new = Experiment.from_dict({"reference": SINE, **SHORT})
    assert old.config == new.config
    assert "trajectory" not in old.config
    assert old.config["reference"]["amplitude"] == [0.2, 0.2]
    # The run tracks the sine asked for, not the default reference of the 2-link arm.
    assert old.config["reference"]["kind"] == "sine"


def test_both_names_at_once_are_refused() -> None:
    with pytest.raises(
        ConfigError, match=r"^trajectory: the former name of \[reference\]; give one of them"
    ):
        Experiment.from_dict({"trajectory": SINE, "reference": SINE})


def test_with_changes_takes_the_former_name_too() -> None:
    base = Experiment.from_dict({"reference": SINE, **SHORT})
    with pytest.warns(RenamedKeyWarning):
        changed = base.with_changes({"trajectory": {**SINE, "amplitude": 0.1}})
    assert changed.config["reference"]["amplitude"] == [0.1, 0.1]


def test_a_sweep_reads_former_dotted_keys_and_refuses_both() -> None:
    data = {
        "trajectory": SINE,
        **SHORT,
        "sweep": {"samples": 2, "vary": {"trajectory.amplitude": {"uniform": [0.1, 0.2]}}},
    }
    with pytest.warns(RenamedKeyWarning) as caught:
        sweep = Sweep.from_dict(data)
    messages = {str(w.message) for w in caught}
    assert messages == {
        "trajectory: renamed; write [reference] (the former name is read for now)",
        'sweep.vary."trajectory.amplitude": renamed; write "reference.amplitude" '
        "(the former name is read for now)",
    }
    assert [v.key for v in sweep.vary] == ["reference.amplitude"]
    assert "trajectory" not in sweep.tables
    drawn = sweep.run_tables(sweep.values(0))["reference"]["amplitude"]
    assert len(drawn) == 2 and all(0.1 <= x <= 0.2 for x in drawn)  # per joint
    both = {
        "sweep": {
            "vary": {
                "trajectory.amplitude": {"uniform": [0.1, 0.2]},
                "reference.amplitude": {"uniform": [0.1, 0.2]},
            }
        }
    }
    with pytest.raises(ConfigError, match=r'^sweep.vary."trajectory.amplitude": the former name'):
        Sweep.from_dict(both)


def test_a_tune_file_reads_former_dotted_keys() -> None:
    pytest.importorskip("optuna")
    data = {
        **SHORT,
        "tune": {
            "trials": 1,
            "vary": {"trajectory.amplitude": {"uniform": [0.1, 0.2]}},
            "robust": {"samples": 1, "vary": {"trajectory.frequency": {"uniform": [0.2, 0.3]}}},
        },
        "trajectory": SINE,
    }
    with pytest.warns(RenamedKeyWarning):
        spec = TuneSpec.from_dict(data)
    assert [p.key for p in spec.params] == ["reference.amplitude"]
    assert [v.key for v in spec.robust.vary] == ["reference.frequency"]


def test_the_cli_prints_the_warning_as_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "old.toml"
    path.write_text(
        '[trajectory]\nkind = "sine"\namplitude = 0.2\n[simulation]\nduration = 0.02\n',
        encoding="utf-8",
    )
    out = tmp_path / "out"
    status = main(["run", str(path), "--out", str(out), "--no-replay", "--no-figures"])
    err = capsys.readouterr().err
    assert status == 0, err
    warned = [line for line in err.splitlines() if "warning" in line]
    assert warned == [
        "stsmc-pin run: warning: trajectory: renamed; write [reference] "
        "(the former name is read for now)"
    ], err
    written = tomllib.loads((out / "config.toml").read_text(encoding="utf-8"))
    assert "reference" in written and "trajectory" not in written
