"""An STA discretization declared by a ``--plugin`` file is accepted by the CLI and the config.

The CLI builds its choices (``--discretization``), the configuration's
``discretization`` check and the JSON Schema after the plugins load, so a
plugin's scheme is one of them. The run's first torque is checked against
the scheme's equations written here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from independent import two_link_terms
from test_control_kinds import _SCHEME

# The plugin: test_control_kinds' scheme ("symplectic" Euler, the integral first).
PLUGIN = _SCHEME
SCHEME = "symplectic"

CONFIG = """\
[controller]
kind = "fixed-sta"
discretization = "{scheme}"

[disturbance]
kind = "none"

[simulation]
duration = 0.01
initial_q = [0.1, -0.2]
"""


def _cli(
    tmp_path: Path, *args: str, plugin: bool = True, compiles: bool = False
) -> subprocess.CompletedProcess[str]:
    path = tmp_path / "symplectic_test_plugin.py"
    path.write_text(PLUGIN, encoding="utf-8")
    env = dict(os.environ)
    if compiles:  # a scratch cache: the shared one never holds a kind only this test imports
        env = {k: v for k, v in env.items() if not k.startswith("NUMBA_")}
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    head = ["--plugin", str(path)] if plugin else []
    return subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", *head, *args],
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
        env=env,
    )


def _run(tmp_path: Path, scheme: str) -> dict[str, np.ndarray]:
    config = tmp_path / f"{scheme}.toml"
    config.write_text(CONFIG.format(scheme=scheme), encoding="utf-8")
    out = tmp_path / scheme
    proc = _cli(
        tmp_path,
        "run",
        str(config),
        "--out",
        str(out),
        "--no-figures",
        "--no-replay",
        compiles=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert f'discretization = "{scheme}"' in (out / "config.toml").read_text(encoding="utf-8")
    with np.load(out / "run.npz") as run:
        return {k: run[k].copy() for k in ("q", "v", "q_ref", "v_ref", "tau", "s", "k2")}


def test_the_cli_lists_a_plugin_scheme_and_the_schema_has_it(tmp_path: Path) -> None:
    helped = _cli(tmp_path, "demo", "--help")
    assert helped.returncode == 0, helped.stderr
    assert SCHEME in helped.stdout
    schema = _cli(tmp_path, "schema")
    assert schema.returncode == 0, schema.stderr
    assert f'"{SCHEME}"' in json.dumps(json.loads(schema.stdout))
    # Without the plugin the choice is refused, in one line naming those it knows.
    refused = _cli(tmp_path, "demo", "--discretization", SCHEME, plugin=False)
    assert refused.returncode == 2
    assert "invalid choice: 'symplectic'" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_a_plugin_scheme_runs_from_a_configuration_on_the_cli(tmp_path: Path) -> None:
    new = _run(tmp_path, SCHEME)
    old = _run(tmp_path, "explicit")
    # The same start (q0, v0, reference): the schemes differ in the first
    # sample by h k2 sign(s) on u only (w0 = 0), so the torques differ by
    # M(q0) (-h k2 sign(s0)), M written afresh.
    np.testing.assert_array_equal(new["s"][0], old["s"][0])
    h = 1e-3
    M, _, _ = two_link_terms(new["q"][0], new["v"][0])
    expected = M @ (-h * new["k2"][0] * np.sign(new["s"][0]))
    np.testing.assert_allclose(new["tau"][0] - old["tau"][0], expected, rtol=1e-9, atol=1e-9)
    assert np.all(np.isfinite(new["tau"]))
    # Without the plugin the configuration names the schemes it knows.
    config = tmp_path / f"{SCHEME}.toml"
    proc = _cli(tmp_path, "run", str(config), "--out", str(tmp_path / "o"), plugin=False)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        "stsmc-pin run: error: controller.discretization: 'symplectic' unknown; "
        "accepted: explicit, implicit, implicit-dc"
    )
