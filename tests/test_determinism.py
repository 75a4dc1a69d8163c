"""Determinism: the same configuration and seed give a bit-identical run.npz.

The file bytes themselves differ between two runs, for two reasons that carry
no result: ``meta`` records the wall time of the run, and ``np.savez`` stamps
each archive member with the current time (``zipfile`` takes the clock). So
the tests compare every member of the archive byte for byte except ``meta``,
and ``meta`` as JSON without its wall time.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stsmc_pin.config import Experiment
from stsmc_pin.result import JOINT_ARRAYS, Result
from stsmc_pin.robustness import run_case

#: meta entries that measure the run rather than describe it.
_CLOCK_KEYS = ("wall_time_s",)


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _meta(path: Path) -> dict[str, Any]:
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    for key in _CLOCK_KEYS:
        meta.pop(key)
    return meta


def assert_same_run_file(a: Path, b: Path) -> None:
    """Every array member bit-identical, ``meta`` equal but for the wall time."""
    ma, mb = _members(a), _members(b)
    assert sorted(ma) == sorted(mb)
    for name in ma:
        if name != "meta.npy":
            assert ma[name] == mb[name], name
    assert _meta(a) == _meta(b)


def _assert_same_arrays(a: Result, b: Result) -> None:
    for name in ("t", *JOINT_ARRAYS):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_cli_runs_in_separate_processes_give_the_same_file(tmp_path: Path) -> None:
    config = tmp_path / "c.toml"
    config.write_text(
        '[robot]\nexample = "ur5"\n[plant]\nmass_scale = 1.2\n[controller]\n'
        'discretization = "implicit-dc"\n[simulation]\nduration = 0.5\n'
    )
    outs = []
    for name in ("a", "b"):
        out = tmp_path / name
        proc = subprocess.run(
            [sys.executable, "-m", "stsmc_pin.cli", "run", str(config), "--out", str(out)]
            + ["--no-figures", "--no-replay"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        outs.append(out / "run.npz")
    assert_same_run_file(*outs)
    assert (tmp_path / "a" / "config.toml").read_bytes() == (
        tmp_path / "b" / "config.toml"
    ).read_bytes()
    assert (tmp_path / "a" / "metrics.json").read_bytes() == (
        tmp_path / "b" / "metrics.json"
    ).read_bytes()


@pytest.mark.parametrize("discretization", ["explicit", "implicit", "implicit-dc"])
def test_one_experiment_run_twice_is_bit_identical(tmp_path: Path, discretization: str) -> None:
    # The same Experiment object: run() must reset every controller state.
    experiment = Experiment.from_dict(
        {"controller": {"discretization": discretization}, "simulation": {"duration": 0.3}}
    )
    paths = []
    for name in ("a.npz", "b.npz"):
        paths.append(experiment.run(progress=False).save(tmp_path / name))
    assert_same_run_file(*paths)


def test_seeded_noise_repeats_and_the_seed_matters() -> None:
    a = run_case("implicit", duration=0.3, sigma_q=1e-4, seed=5)
    b = run_case("implicit", duration=0.3, sigma_q=1e-4, seed=5)
    c = run_case("implicit", duration=0.3, sigma_q=1e-4, seed=6)
    _assert_same_arrays(a, b)
    assert not np.array_equal(a.q, c.q)


def test_the_wall_time_is_the_only_difference_in_meta(tmp_path: Path) -> None:
    experiment = Experiment.from_dict({"simulation": {"duration": 0.05}})
    a = experiment.run(progress=False).save(tmp_path / "a.npz")
    b = experiment.run(progress=False).save(tmp_path / "b.npz")
    with np.load(a) as da, np.load(b) as db:
        meta_a, meta_b = json.loads(str(da["meta"])), json.loads(str(db["meta"]))
    assert {k for k in meta_a if meta_a[k] != meta_b.get(k)} <= set(_CLOCK_KEYS)
