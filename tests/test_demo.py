"""``stsmc-pin demo`` end to end, as a user runs it (subprocess, fresh output folder)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from stsmc_pin.config import Experiment
from stsmc_pin.figures import FIGURES
from stsmc_pin.result import Result


@pytest.mark.slow
def test_demo_end_to_end(tmp_path) -> None:
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", "demo", "--out", str(out), "--duration", "2"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    expected = {"run.npz", "metrics.json", "config.toml", "comparison.md", "replay.html"}
    expected |= {f"{name}.png" for name in FIGURES}
    assert expected <= {p.name for p in out.iterdir()}

    result = Result.load(out / "run.npz")
    assert result.completed and result.t[-1] == pytest.approx(2.0)
    assert result.meta["discretization"] == "implicit" and result.meta["rate_hz"] == 1000.0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed" and max(metrics["rms_error"]) < 1e-4

    # The resolved configuration reloads to the same case.
    exp = Experiment.from_toml(out / "config.toml")
    assert exp.duration == 2.0 and exp.rate == 1000.0

    table = (out / "comparison.md").read_text()
    for label in (
        "BF-STA implicit 1 kHz",
        "BF-STA explicit 1 kHz",
        "BF-STA explicit 10 kHz",
        "fixed-gain STA 1 kHz",
        "computed-torque PD 1 kHz",
        "BF-STA implicit-dc 1 kHz",
    ):
        assert label in table and label in proc.stdout
    explicit_1k = next(line for line in table.splitlines() if "explicit 1 kHz" in line)
    assert "diverged at t = " in explicit_1k or "never" in explicit_1k
    assert "Traceback" not in proc.stderr
