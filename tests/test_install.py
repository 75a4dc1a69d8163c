"""A non-editable install works: the wheel ships the package and its default URDF.

The wheel is built with this interpreter's hatchling (the dev extra installs
it), with no build isolation and no index: offline. It is
installed with ``--no-deps`` into a fresh venv whose dependencies (pin, numpy,
...) come from the running environment, and used from an unrelated folder.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

_PROBE = """
import json, sys
import numpy as np
import stsmc_pin
from stsmc_pin.robot import RobotModel, default_urdf_path
robot = RobotModel.default()
M = robot.mass_matrix(np.zeros(2))
print(json.dumps({
    "package": stsmc_pin.__file__,
    "urdf": str(robot.urdf_path),
    "default_urdf": str(default_urdf_path()),
    "M": M.tolist(),
    "version": stsmc_pin.__version__,
    "prefix": sys.prefix,
}))
"""


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> str:
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{args} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.mark.slow
def test_wheel_install_loads_default_arm_from_another_folder(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # Offline: build with the hatchling the dev extra installed and never ask an index.
    assert importlib.util.find_spec("hatchling") is not None, (
        "hatchling is missing: pip install -e '.[dev]'"
    )
    build = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "--no-build-isolation"]
    env["PIP_NO_INDEX"] = "1"
    wheels = tmp_path / "wheels"
    _run([*build, "-w", str(wheels), str(ROOT)], tmp_path, env)
    (wheel,) = wheels.glob("stsmc_pin-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
    assert {"stsmc_pin/urdf/two_link.urdf", "stsmc_pin/py.typed"} <= names
    assert not any(n.startswith(("tests/", "src/")) for n in names)

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path, env)
    python = venv / "bin" / "python"
    venv_site = Path(
        _run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            tmp_path,
            env,
        ).strip()
    )
    # The dependencies (pin, numpy, ...) come from this interpreter's environment,
    # which may itself be a venv: --system-site-packages would only reach the base.
    # They sit after the venv's own site-packages, so the installed wheel wins.
    deps = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    (venv_site / "_test_deps.pth").write_text(
        "".join(f"import site; site.addsitedir({d!r})\n" for d in deps), encoding="utf-8"
    )
    install = ["install", "-q", "--no-deps", "--no-index", str(wheel)]
    _run([sys.executable, "-m", "pip", "--python", str(python), *install], tmp_path, env)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    info = json.loads(_run([str(python), "-c", _PROBE], elsewhere, env))
    site = Path(info["prefix"]).resolve()
    assert site == venv.resolve()
    for key in ("package", "urdf", "default_urdf"):
        path = Path(info[key]).resolve()
        assert path.is_relative_to(venv.resolve()), f"{key} {path} is not inside the venv"
        assert not path.is_relative_to(ROOT), f"{key} {path} comes from the source tree"
    assert Path(info["urdf"]).read_bytes() == (ROOT / "urdf" / "two_link.urdf").read_bytes()
    np.testing.assert_allclose(info["M"], [[14.0, 2.0], [2.0, 1.0]], atol=1e-9)
    assert info["version"]
