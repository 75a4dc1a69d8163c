"""The configuration schema: JSON Schema, the docs' key tables, all problems at once."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from stsmc_pin.cli import main
from stsmc_pin.config import Experiment, json_schema, read_toml
from stsmc_pin.config.schema import fill_key_tables
from stsmc_pin.errors import ConfigError
from stsmc_pin.fields import MAX_PROBLEMS
from stsmc_pin.reference import REFERENCES

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))


def _validator() -> jsonschema.Draft202012Validator:
    schema = json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_the_example_configurations_satisfy_the_json_schema(path: Path) -> None:
    errors = list(_validator().iter_errors(read_toml(path)))
    assert not errors, [e.message for e in errors]


@pytest.mark.parametrize(
    "data",
    [
        {"simulation": {"speed": 2.0}},  # unknown key
        {"solver": {}},  # unknown table
        {"simulation": {"rate": "fast"}},  # wrong type
        {"simulation": {"rate": -5.0}},  # out of range
        {"controller": {"kind": "pid"}},  # unknown kind
        {"controller": {"kind": "ct-pd", "discretization": "implicit"}},  # not a ct-pd key
        {"reference": {"kind": "circle", "frame": "tool0", "center": [0, 0]}},  # 2 of 3
    ],
)
def test_the_json_schema_refuses_what_the_loader_refuses(data: dict[str, Any]) -> None:
    assert list(_validator().iter_errors(data)), data
    with pytest.raises(ConfigError):
        Experiment.from_dict(data)


def test_the_json_schema_names_every_kind_and_key() -> None:
    text = json.dumps(json_schema())
    for kind in ("sine", "cartesian", "circle", "bf-sta", "ct-pd", "implicit-dc"):
        assert f'"{kind}"' in text
    for key in ("plant_tolerance", "locked_joints", "noise_seed", "model_friction", "rho"):
        assert f'"{key}"' in text


TUNE_FILE = {
    "reference": {"kind": "sine"},
    "tune": {
        "trials": 4,
        "quantile": 0.8,
        "vary": {"controller.beta": {"loguniform": [1.0, 50.0]}},
        "robust": {"samples": 2, "vary": {"plant.mass_scale": {"uniform": [0.9, 1.2]}}},
    },
}


def test_sweep_and_tune_files_satisfy_the_json_schema_and_bad_tune_keys_do_not() -> None:
    validator = _validator()
    sweep = {"sweep": {"samples": 3, "vary": {"plant.mass_scale": {"uniform": [0.9, 1.1]}}}}
    assert not list(validator.iter_errors(sweep))
    assert not list(validator.iter_errors(TUNE_FILE))
    for bad in (
        {"tune": {"quantile": 1.5}},  # above its range
        {"tune": {"trails": 3}},  # unknown key
        {"tune": {"robust": {"samples": 0}}},
        {"tune": {"objective": "speed"}},
        {"trajectory": {"kind": "sine"}, "reference": {"kind": "sine", "wobble": 1}},
    ):
        assert list(validator.iter_errors(bad)), bad
    # The old table name is in the schema, marked deprecated, with the new one's kinds.
    old = json_schema()["properties"]["trajectory"]
    assert old["deprecated"] is True
    assert old["anyOf"] == json_schema()["properties"]["reference"]["anyOf"]


def test_a_tune_file_reports_its_problems_at_once_key_first() -> None:
    pytest.importorskip("optuna")
    from stsmc_pin.tune import TuneSpec

    bad = {"tune": {**TUNE_FILE["tune"], "quantile": 0.0, "trails": 3, "robust": {"samples": 0}}}
    with pytest.raises(ConfigError) as info:
        TuneSpec.from_dict(bad)
    assert sorted(info.value.problems) == [
        "tune.quantile: expected a number > 0.0, got 0.0",
        "tune.robust.samples: expected an integer >= 1, got 0",
        "tune.trails: unknown key; valid keys here: trials, seed, objective, quantile, "
        "chattering_weight, allow_limit_exceeded, max_saturation_fraction, vary, robust",
    ]


def test_schema_command_prints_the_json_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == json_schema()


def test_the_docs_key_tables_are_the_schemas() -> None:
    page = ROOT / "docs" / "configuration.md"
    text = page.read_text(encoding="utf-8")
    assert text.count("<!-- keys ") >= 10
    assert fill_key_tables(text) == text, "run: python tools/key_tables.py"


def test_a_new_kind_joins_the_schema_and_its_table() -> None:
    from stsmc_pin.config.schema import key_tables
    from stsmc_pin.fields import PerJoint
    from stsmc_pin.reference import ReferenceParams

    class HoldParams(ReferenceParams):
        """Hold a position."""

        where: PerJoint = 0.0

    REFERENCES.add("hold-test", HoldParams)
    try:
        assert '"hold-test"' in json.dumps(json_schema())
        assert "`where`" in key_tables()["reference.hold-test"]
    finally:
        REFERENCES.remove("hold-test")


BAD = {
    "simulation": {"rate": "fast", "initial_v": [0.0]},
    "plant": {"damping": -1.0},
    "reference": {"kind": "sine", "amplitude": [1.0, 2.0, 3.0]},
    "controller": {"beta": [17.0, float("nan")], "mode": "late"},
    "faults": {"delay": -1},
}


def test_every_problem_is_reported_at_once_key_first() -> None:
    with pytest.raises(ConfigError) as info:
        Experiment.from_dict(BAD)
    problems = info.value.problems
    assert problems == [
        "simulation.rate: expected a number, got the string 'fast'",
        "simulation.initial_v: expected a number or 2 numbers, got 1",
        "plant.damping: expected a number >= 0.0, got -1.0",
        "reference.amplitude: expected a number or 2 numbers, got 3",
        "controller.beta[1]: expected a finite number, got nan",
        "controller.mode: 'late' unknown; accepted: latch, time, event",
        "faults.delay: expected an integer >= 0, got -1",
    ]
    assert str(info.value) == f"{len(problems)} problems: " + "; ".join(problems)


def test_at_most_ten_problems_are_reported() -> None:
    data = {"simulation": {f"x{i}": 1 for i in range(15)}}
    with pytest.raises(ConfigError) as info:
        Experiment.from_dict(data)
    assert len(info.value.problems) == MAX_PROBLEMS
    assert all(p.startswith("simulation.x") and "unknown key" in p for p in info.value.problems)


def test_the_cli_prints_the_count_then_one_line_per_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('[simulation]\nrate = "fast"\n\n[faults]\njitter = 2\n')
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "stsmc-pin run: error: 2 problems:",
        "stsmc-pin run: error:   simulation.rate: expected a number, got the string 'fast'",
        "stsmc-pin run: error:   faults.jitter: unknown key; valid keys here: sigma_q, sigma_v, "
        "noise_seed, delay",
    ]
    assert not (tmp_path / "o").exists()
