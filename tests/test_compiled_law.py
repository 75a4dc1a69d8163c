"""The compiled control law: one source, the same torques as plain Python, checked inputs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stsmc_pin.control import make_controller
from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel

DT = 1e-3

# Every branch of the law: both surfaces, every scheme and switch mode, delay
# compensation, the fixed-gain STA and the PD baseline.
VARIANTS: list[tuple[str, dict[str, object]]] = [
    ("ct-pd", {}),
    ("fixed-sta", {"discretization": "explicit", "surface": "nonsingular"}),
    ("fixed-sta", {"discretization": "implicit-dc", "delay_compensation": True}),
]
for _disc in ("explicit", "implicit", "implicit-dc"):
    for _mode in ("latch", "time", "event"):
        VARIANTS.append(("bf-sta", {"discretization": _disc, "mode": _mode, "t1": 0.02}))
VARIANTS += [
    ("bf-sta", {"surface": "nonsingular", "discretization": "implicit-dc", "mode": "event"}),
    ("bf-sta", {"delay_compensation": True, "t1": 0.02}),
]

_RUN = """
import sys
import numpy as np
from stsmc_pin.robot import RobotModel
sys.path.insert(0, {tests!r})
from test_compiled_law import torques
np.save({out!r}, torques(RobotModel.default()))
"""


def torques(robot: RobotModel) -> np.ndarray:
    """Torques and signals of every variant over 60 samples of a wandering state."""
    rng = np.random.default_rng(11)
    n = 60
    grow = np.geomspace(1e-4, 1e-1, n)[:, None]  # near the surface first, then well off it
    q = robot.home() + grow * rng.normal(0.0, 1.0, (n, robot.nv))
    v = grow * rng.normal(0.0, 3.0, (n, robot.nv))
    q_ref = robot.home() + 0.01 * np.sin(np.arange(n) * 0.05)[:, None]
    zero = np.zeros(robot.nv)
    rows = []
    for kind, overrides in VARIANTS:
        ctrl = make_controller(kind, robot, DT, **overrides)  # type: ignore[arg-type]
        for k in range(n):
            tau = ctrl.step(k * DT, q[k], v[k], q_ref[k], zero, zero)
            sig = ctrl.signals
            rows.append(np.concatenate([tau, sig.s, sig.k1, sig.k2, sig.w, sig.u]))
            rows.append(np.concatenate([sig.switched, sig.clamp_hit, sig.clamp_count]))
    return np.array(rows, dtype=object)


def test_compiled_law_equals_the_same_code_run_as_python(
    two_link: RobotModel, tmp_path: Path
) -> None:
    """NUMBA_DISABLE_JIT=1 runs the law's source as plain Python: same numbers."""
    out = tmp_path / "python.npy"
    tests = str(Path(__file__).parent)
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = _RUN.format(tests=tests, out=str(out))
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300)
    python = np.load(out, allow_pickle=True)
    compiled = torques(two_link)
    assert python.shape == compiled.shape
    for k, (a, b) in enumerate(zip(python, compiled, strict=True)):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if k % 2:  # flags and clamp counts: identical
            np.testing.assert_array_equal(a, b)
        else:
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(a).max())


@pytest.mark.parametrize("kind", ["bf-sta", "ct-pd"])
def test_step_accepts_sequences_and_names_a_wrong_argument(two_link: RobotModel, kind: str) -> None:
    ctrl = make_controller(kind, two_link, DT)
    q, zero = np.array([0.1, -0.2]), np.zeros(2)
    expected = ctrl.step(0.0, q, zero, zero, zero, zero).copy()
    ctrl.reset()
    got = ctrl.step(0, [0.1, -0.2], [0, 0], (0.0, 0.0), zero, np.zeros(2, dtype=np.float32))
    np.testing.assert_array_equal(got, expected)
    cases = {
        "q": (np.zeros(3), zero, zero, zero, zero),
        "v": (q, [1.0], zero, zero, zero),
        "q_ref": (q, zero, None, zero, zero),
        "v_ref": (q, zero, zero, ["a", "b"], zero),
        "a_ref": (q, zero, zero, zero, np.zeros((2, 1))),
    }
    for name, args in cases.items():
        with pytest.raises(ParameterError, match=rf"^{name}: expected"):
            ctrl.step(0.0, *args)  # type: ignore[arg-type]


def test_works_where_numba_has_no_cache_folder(two_link: RobotModel, tmp_path: Path) -> None:
    """A read-only install with no user cache: compiled in the process, same torque."""
    code = (
        "import numba.core.caching as c\n"
        "c.CacheImpl._locator_classes = []  # what Numba sees with no writable folder\n"
        "import numpy as np\n"
        "from stsmc_pin import RobotModel, make_controller\n"
        "ctrl = make_controller('bf-sta', RobotModel.default(), 1e-3)\n"
        "q = np.array([0.1, -0.2]); z = np.zeros(2)\n"
        f"np.save({str(tmp_path / 'tau.npy')!r}, ctrl.step(0.0, q, z, z, z, z))\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
    ctrl = make_controller("bf-sta", two_link, DT)
    q, zero = np.array([0.1, -0.2]), np.zeros(2)
    np.testing.assert_array_equal(np.load(tmp_path / "tau.npy"), ctrl.step(0.0, q, *[zero] * 4))


@pytest.mark.parametrize("kind", ["bf-sta", "ct-pd"])
def test_a_copied_or_unpickled_controller_continues_on_its_own_state(
    two_link: RobotModel, kind: str
) -> None:
    import copy
    import pickle

    ctrl = make_controller(kind, two_link, DT, tau_max=50.0)
    rng = np.random.default_rng(3)
    zero = np.zeros(2)
    states = [(rng.normal(0.0, 0.3, 2), rng.normal(0.0, 2.0, 2)) for _ in range(12)]
    for k, (q, v) in enumerate(states[:6]):
        ctrl.step(k * DT, q, v, zero, zero, zero)
    copies = [copy.deepcopy(ctrl), pickle.loads(pickle.dumps(ctrl))]
    before = ctrl.signals.w.copy(), ctrl.signals.saturation_count.copy()
    expected = []
    for k, (q, v) in enumerate(states[6:], start=6):
        expected.append(ctrl.step(k * DT, q, v, zero, zero, zero).copy())
    for other in copies:
        assert other.signals.w.tolist() == before[0].tolist()  # not moved by the original
        assert other.signals.saturation_count.tolist() == before[1].tolist()
        for (q, v), tau, k in zip(states[6:], expected, range(6, 12), strict=True):
            np.testing.assert_array_equal(other.step(k * DT, q, v, zero, zero, zero), tau)
        np.testing.assert_array_equal(other.signals.w, ctrl.signals.w)
