"""The compiled code's disk cache never serves machine code older than the source.

Numba caches a compiled function with the source stamp of its own file only,
yet the machine code of a kernel includes every compiled function it calls,
from other modules too. These tests edit a called function in a scratch copy
of the package (the controller's kernel in control/bfsta.py calls the gain
law of control/gains.py, which calls ``fmin`` of _jit.py) and check, in fresh
processes sharing one cache folder, that the edit is what runs, and that an
unchanged package is still served from the cache.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "stsmc_pin"

# One controller step with the barrier on at once (t1 = 0, |s| < eps): its
# k2 = eps b / (eps - min(|s|, (1 - delta) eps)) goes through fmin.
_PROBE = """
import json
import numpy as np
import stsmc_pin
from stsmc_pin.control import make_controller
from stsmc_pin.control.bfsta import _sliding_sta_step
from stsmc_pin.robot import RobotModel

ctrl = make_controller("bf-sta", RobotModel.default(), 1e-3, t1=0.0)
zero = np.zeros(2)
ctrl.step(0.0, np.array([1e-3, -2e-3]), zero, zero, zero, zero)
stats = _sliding_sta_step.stats
print(json.dumps({
    "package": stsmc_pin.__file__,
    "s": ctrl.signals.s.tolist(),
    "k2": ctrl.signals.k2.tolist(),
    "hits": sum(stats.cache_hits.values()),
    "misses": sum(stats.cache_misses.values()),
}))
"""

# fmin(a, b) made to return the larger value: the clamp then always applies.
_FMIN = "return a if (a <= b or a != a) else b"
_FMIN_EDITED = "return b if (a <= b or a != a) else a"


def _probe(src: Path, cache: Path) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(cache))
    done = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    info = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(str(info["package"])).resolve().is_relative_to(src.resolve())
    return info


@pytest.mark.slow
def test_editing_a_called_function_in_another_module_is_seen(tmp_path: Path) -> None:
    src, cache = tmp_path / "src", tmp_path / "numba-cache"
    shutil.copytree(
        PACKAGE, src / "stsmc_pin", ignore=shutil.ignore_patterns("__pycache__", "*.so")
    )
    before = _probe(src, cache)
    s = [abs(x) for x in before["s"]]  # type: ignore[union-attr]
    assert max(s) < 0.099  # inside the barrier, below the clamp: the edit changes k2
    assert before["k2"] == pytest.approx([0.1 * 100.0 / (0.1 - x) for x in s], rel=1e-12)

    again = _probe(src, cache)  # nothing edited: served from the cache
    assert again["k2"] == before["k2"]
    assert again["hits"] and not again["misses"]

    jit_py = src / "stsmc_pin" / "_jit.py"
    text = jit_py.read_text(encoding="utf-8")
    assert text.count(_FMIN) == 1, "_jit.fmin changed: update this test's edit"
    jit_py.write_text(text.replace(_FMIN, _FMIN_EDITED), encoding="utf-8")
    edited = _probe(src, cache)
    # Every joint now clamped: k2 = eps b / (eps - 0.99 eps) = 100 b.
    assert edited["k2"] == pytest.approx([100.0 * 100.0] * 2, rel=1e-9)
    assert edited["misses"]
