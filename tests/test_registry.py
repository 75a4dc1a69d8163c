"""A new reference kind and a new controller kind, declared in this file alone.

Each is run from a TOML configuration (in this process) and from the CLI (a
subprocess that loads this file with ``--plugin``). The kinds are registered
only for the tests that use them (a fixture here; in the subprocess, on
import as a plugin) so that the rest of the suite sees the package's kinds.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from pydantic import Field

from stsmc_pin.config import Experiment
from stsmc_pin.control import CONTROLLERS, ControllerSignals
from stsmc_pin.control.kinds import ControllerParams
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import Number, PerJoint, PerJointPositive
from stsmc_pin.reference import REFERENCES, ReferenceContext, ReferenceParams
from stsmc_pin.registry import Registry, load_plugin
from stsmc_pin.robot import RobotModel

HERE = Path(__file__).resolve()


class Ramp:
    """``q_ref = start + slope t`` per joint (a reference written for this test)."""

    def __init__(self, start: np.ndarray, slope: np.ndarray) -> None:
        self.nv = start.shape[0]
        self.start, self.slope = start, slope
        self._a = np.zeros(self.nv)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.start + self.slope * t, self.slope.copy(), self._a

    def describe(self) -> dict[str, Any]:
        return {"kind": "ramp-test", "slope": self.slope.tolist()}


class RampParams(ReferenceParams):
    """Keys of ``[reference] kind = "ramp-test"``."""

    default_blend: ClassVar[float] = 0.0

    slope: PerJoint = Field(0.1, description="[rad/s]")
    start: PerJoint | None = Field(None, description="[rad] (initial_q)")

    def build(self, ctx: ReferenceContext) -> Ramp:
        start = self.start if self.start is not None else ctx.q0
        return Ramp(
            np.broadcast_to(np.asarray(start, dtype=float), (ctx.nv,)).copy(),
            np.broadcast_to(np.asarray(self.slope, dtype=float), (ctx.nv,)).copy(),
        )


class GravityPd:
    """``tau = G0(q) + kp (q_ref - q) + kd (v_ref - v)`` (a controller written for this test)."""

    kind = "gpd-test"

    def __init__(self, robot: RobotModel, dt: float, record: GravityPdParams) -> None:
        self.robot, self.dt, self.params = robot, dt, record
        self.kp = np.broadcast_to(np.asarray(record.kp, dtype=float), (robot.nv,))
        self.kd = np.broadcast_to(np.asarray(record.kd, dtype=float), (robot.nv,))
        self.signals = ControllerSignals.zeros(robot.nv)

    def reset(self, t0: float | None = None) -> None:
        pass

    def step(self, t: float, q: np.ndarray, v: np.ndarray, q_ref: np.ndarray,
             v_ref: np.ndarray, a_ref: np.ndarray) -> np.ndarray:  # fmt: skip
        g = np.array(self.robot.gravity(q), dtype=float)
        return g + self.kp * (q_ref - q) + self.kd * (v_ref - v)


class GravityPdParams(ControllerParams):
    """Keys of ``[controller] kind = "gpd-test"``; the record is the model itself."""

    kp: PerJointPositive = Field(900.0, description="[N m / rad]")
    kd: PerJointPositive = Field(60.0, description="[N m s / rad]")
    note: Number = 0.0

    @classmethod
    def build(cls, robot: RobotModel, dt: float, record: Any, tau_max: Any = None) -> GravityPd:
        return GravityPd(robot, dt, record)


def register() -> None:
    """Declare the two kinds (what a plugin module does on import)."""
    REFERENCES.add("ramp-test", RampParams, replace=True)
    CONTROLLERS.add("gpd-test", GravityPdParams, replace=True)


if __name__.startswith("stsmc_pin_plugin_"):  # imported by ``stsmc-pin --plugin``
    register()


@pytest.fixture
def kinds() -> Iterator[None]:
    register()
    yield
    REFERENCES.remove("ramp-test")
    CONTROLLERS.remove("gpd-test")


CONFIG = """\
[reference]
kind = "ramp-test"
slope = [0.2, -0.1]

[controller]
kind = "gpd-test"
kp = 400.0

[disturbance]
kind = "none"

[simulation]
duration = 0.5
initial_q = [0.1, -0.2]
"""


def _check_run(q: np.ndarray, t: np.ndarray, q_ref: np.ndarray) -> None:
    # The ramp written afresh: start at initial_q, slopes 0.2 and -0.1 rad/s.
    expected = np.array([0.1, -0.2]) + np.outer(t, [0.2, -0.1])
    np.testing.assert_allclose(q_ref, expected, atol=1e-12)
    # The PD with gravity compensation follows the ramp (started at rest) to
    # a few centiradians, and to under one at the end; with zero torque the
    # arm would fall by far more.
    assert np.max(np.abs(q - expected)) < 5e-2
    assert np.max(np.abs(q[-1] - expected[-1])) < 1e-2


def test_new_kinds_run_from_a_toml_configuration(kinds: None, tmp_path: Path) -> None:
    path = tmp_path / "ramp.toml"
    path.write_text(CONFIG)
    experiment = Experiment.from_toml(path)
    assert experiment.config["reference"] == {
        "kind": "ramp-test",
        "slope": [0.2, -0.1],
        "blend": 0.0,
    }
    assert experiment.config["controller"]["kind"] == "gpd-test"
    assert experiment.config["controller"]["kp"] == 400.0
    assert experiment.config["controller"]["kd"] == 60.0
    result = experiment.run(progress=False)
    assert result.completed
    _check_run(result.q, result.t, result.q_ref)
    # The resolved configuration loads back to the same run.
    again = tmp_path / "again.toml"
    again.write_text(experiment.to_toml())
    assert Experiment.from_toml(again).config == experiment.config


def test_new_kinds_are_checked_like_the_package_ones(kinds: None) -> None:
    from stsmc_pin.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^reference\.slope: expected a number or 2 numbers"):
        Experiment.from_dict({"reference": {"kind": "ramp-test", "slope": [1.0, 2.0, 3.0]}})
    with pytest.raises(ConfigError, match=r"^controller\.kp: expected a number > 0"):
        Experiment.from_dict({"controller": {"kind": "gpd-test", "kp": -1.0}})
    with pytest.raises(ConfigError, match=r"^controller\.beta: unknown key; valid keys here: kp"):
        Experiment.from_dict({"controller": {"kind": "gpd-test", "beta": 1.0}})


def test_new_kinds_run_from_the_cli_with_a_plugin(tmp_path: Path) -> None:
    path = tmp_path / "ramp.toml"
    path.write_text(CONFIG)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", "--plugin", str(HERE), "run", str(path),
         "--out", str(out), "--no-figures", "--no-replay"],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed"
    with np.load(out / "run.npz") as run:
        _check_run(run["q"], run["t"], run["q_ref"])
    assert 'kind = "gpd-test"' in (out / "config.toml").read_text()


def test_without_the_plugin_the_cli_names_the_kinds_it_knows(tmp_path: Path) -> None:
    path = tmp_path / "ramp.toml"
    path.write_text(CONFIG)
    proc = subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", "run", str(path), "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    # Both unknown kinds, reported at once: the count, then one line each.
    assert proc.stderr.strip().splitlines() == [
        "stsmc-pin run: error: 2 problems:",
        "stsmc-pin run: error:   reference.kind: 'ramp-test' unknown; accepted: "
        + ", ".join(REFERENCES),
        "stsmc-pin run: error:   controller.kind: 'gpd-test' unknown; accepted: "
        + ", ".join(CONTROLLERS),
    ]


def test_a_plugin_that_does_not_load_is_one_line_exit_2(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", "--plugin", "no_such_module_xyz", "robots"],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "plugin: no module named 'no_such_module_xyz'" in lines[0]


def test_the_registry_refuses_a_second_declaration_and_lists_kinds() -> None:
    reg: Registry[int] = Registry("widget")
    reg.add("a", 1)
    with pytest.raises(ParameterError, match="already declared"):
        reg.add("a", 2)
    reg.add("a", 3, replace=True)
    assert reg["a"] == 3 and list(reg) == ["a"]
    with pytest.raises(ParameterError, match=r"^widget kind 'b' unknown; accepted: a$"):
        reg.get("b")


def test_a_plugin_file_is_imported_once(tmp_path: Path) -> None:
    plugin = tmp_path / "count_plugin.py"
    plugin.write_text("LOADS = []\nLOADS.append(1)\n")
    first = load_plugin(str(plugin))
    assert load_plugin(str(plugin)) is first and first.LOADS == [1]


def test_the_documented_plugin_example_runs(tmp_path: Path) -> None:
    examples = HERE.parent.parent / "examples" / "plugins"
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", "--plugin", str(examples / "ramp.py"), "run",
         str(examples / "ramp.toml"), "--out", str(out), "--no-figures", "--no-replay"],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with np.load(out / "run.npz") as run:
        t, q_ref = run["t"], run["q_ref"]
    # The default blend (0.5 s) starts it at rest; from then on the ramp itself.
    late = t >= 0.5
    expected = np.array([0.1, -0.2]) + np.outer(t[late], [0.2, -0.1])
    np.testing.assert_allclose(q_ref[late], expected, atol=1e-12)
