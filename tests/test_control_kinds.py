"""A kind of the compiled law is a record type and its functions, declared where it is used.

A new STA discretization, written in a script of its own (a record type, its
step function registered for it, its name), runs inside the controllers'
compiled step; its torques are checked against the equations written here.
Each process runs on a scratch Numba cache, and a process that cannot
import the script still runs on the cache that holds the script's entries.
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

# The new scheme: the integral advanced first, then used ("symplectic" Euler).
_SCHEME = """
import math
from typing import NamedTuple

from stsmc_pin._jit import jit
from stsmc_pin.control.sta import SCHEMES, Discretization, sta_update, uses_disturbance


class SymplecticStep(NamedTuple):
    h: float


@sta_update.register(SymplecticStep)
@jit
def _symplectic(scheme, s, w, k1, k2, d):
    w_next = w - scheme.h * k2 * (1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0))
    return w_next - k1 * math.copysign(math.sqrt(abs(s)), s), w_next


@uses_disturbance.register(SymplecticStep)
@jit
def _no_disturbance(scheme):
    return False


SCHEMES.add("symplectic", Discretization("symplectic", "integral first", SymplecticStep))
"""

_RUN = """
import json, sys
import numpy as np
from stsmc_pin.control import FixedGainParams, FixedGainSta, FixedStaParams, TerminalSurfaceParams
from stsmc_pin.control.bfsta import _sliding_sta_step
from stsmc_pin.robot import RobotModel

inputs = json.loads(sys.argv[1])
discretization = inputs["discretization"]
if discretization == "symplectic":
    import my_scheme  # noqa: F401  (declares the kind)
params = FixedStaParams(
    TerminalSurfaceParams(beta=[17.0, 20.0], alpha=0.9),
    FixedGainParams(k1=[30.0, 40.0], k2=[200.0, 300.0]),
    discretization=discretization,
)
ctrl = FixedGainSta(RobotModel.default(), 1e-3, params)
taus, ws = [], []
for t, q, v, q_ref in zip(inputs["t"], inputs["q"], inputs["v"], inputs["q_ref"], strict=True):
    zero = np.zeros(2)
    taus.append(ctrl.step(t, np.array(q), np.array(v), np.array(q_ref), zero, zero).tolist())
    ws.append(ctrl.signals.w.tolist())
kinds = [str(sig[-1]) for sig in _sliding_sta_step.signatures]
print(json.dumps({"tau": taus, "w": ws, "kinds": kinds}))
"""


def _run(tmp_path: Path, inputs: dict[str, object], with_scheme: bool) -> dict[str, list]:
    """The controller's torques in a fresh process on the scratch cache ``tmp_path/cache``."""
    scripts = tmp_path / ("with" if with_scheme else "without")
    scripts.mkdir(exist_ok=True)
    if with_scheme:
        (scripts / "my_scheme.py").write_text(_SCHEME, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(scripts))
    done = subprocess.run(
        [sys.executable, "-c", _RUN, json.dumps(inputs)],
        env=env,
        cwd=scripts,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


@pytest.mark.slow
def test_a_scheme_declared_in_a_script_runs_compiled_and_a_process_without_it_still_runs(
    tmp_path: Path,
) -> None:
    rng = np.random.default_rng(18)
    n, h = 40, 1e-3
    q_ref = np.column_stack([np.sin(np.arange(n) * h * np.pi), np.cos(np.arange(n) * h * np.pi)])
    q = q_ref + rng.normal(0.0, 0.02, (n, 2))
    v = rng.normal(0.0, 0.3, (n, 2))
    inputs = {"t": (np.arange(n) * h).tolist(), "q": q.tolist(), "v": v.tolist()}
    inputs["q_ref"] = q_ref.tolist()

    got = _run(tmp_path, {**inputs, "discretization": "symplectic"}, with_scheme=True)
    assert any("SymplecticStep" in kind for kind in got["kinds"])  # compiled for the new kind

    # The law of sections 2-3 with the new scheme, written afresh.
    beta, alpha, e_min = np.array([17.0, 20.0]), 0.9, 1e-6
    k1, k2 = np.array([30.0, 40.0]), np.array([200.0, 300.0])
    w = np.zeros(2)
    for k in range(n):
        e, de = q[k] - q_ref[k], v[k]
        s = de + beta * np.abs(e) ** alpha * np.sign(e)
        a_eq = -beta * alpha * np.maximum(np.abs(e), e_min) ** (alpha - 1.0) * de
        w = w - h * k2 * np.sign(s)
        u = w - k1 * np.sqrt(np.abs(s)) * np.sign(s)
        M, C, G = two_link_terms(q[k], v[k])
        tau = M @ (a_eq + u) + C @ v[k] + G
        np.testing.assert_allclose(got["w"][k], w, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got["tau"][k], tau, rtol=1e-9, atol=1e-9 * np.abs(tau).max())

    # Same cache, a process that cannot import my_scheme: it runs the built-in kinds.
    plain = _run(tmp_path, {**inputs, "discretization": "explicit"}, with_scheme=False)
    assert len(plain["tau"]) == n and np.all(np.isfinite(plain["tau"]))
    assert not any("SymplecticStep" in kind for kind in plain["kinds"])
