"""Property tests: finite torques for any valid input, clean errors for any config.

Hypothesis draws states, references and valid controller parameters for every
controller kind and discretization, and whole configurations from the
schema's keys; the budgets (``max_examples``) keep the module within about
30 s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stsmc_pin.config import Experiment
from stsmc_pin.control import SWITCH_MODES, make_controller
from stsmc_pin.errors import StsmcError
from stsmc_pin.robot import RobotModel

#: (kind, discretization) of every controller variant.
VARIANTS = [
    ("bf-sta", "explicit"),
    ("bf-sta", "implicit"),
    ("bf-sta", "implicit-dc"),
    ("fixed-sta", "explicit"),
    ("fixed-sta", "implicit"),
    ("fixed-sta", "implicit-dc"),
    ("ct-pd", None),
]


def _pos(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Positive floats spread over decades between ``lo`` and ``hi``."""
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda x: 10.0**x)


# Errors of exactly 0 (the singular point of the terminal surface) and tiny
# ones are drawn often; so are reference jumps and large velocities.
_error = st.one_of(st.just(0.0), st.floats(-1e-9, 1e-9), st.floats(-1.0, 1.0))
_speed = st.one_of(st.just(0.0), st.floats(-100.0, 100.0))


def _overrides(data: st.DataObject, kind: str, nv: int) -> dict[str, Any]:
    """Valid overrides of the preset, per kind."""
    if kind == "ct-pd":
        return {"kp": data.draw(_pos(1e-2, 1e5)), "kd": data.draw(_pos(1e-2, 1e3))}
    over: dict[str, Any] = {
        "beta": data.draw(_pos(0.1, 100.0)),
        "delay_compensation": data.draw(st.booleans()),
        "w0": data.draw(st.floats(-100.0, 100.0)),
    }
    if data.draw(st.booleans()):
        over["surface"] = "terminal"
        over["alpha"] = data.draw(st.floats(0.5, 1.0))
        over["e_min"] = data.draw(_pos(1e-9, 1e-3))
    else:
        over["surface"] = "nonsingular"
        over["gamma"] = data.draw(st.floats(1.05, 1.95))
        over["de_min"] = data.draw(_pos(1e-6, 1e-2))
    if kind == "fixed-sta":
        over["k1"] = data.draw(_pos(1e-2, 1e4))
        over["k2"] = data.draw(_pos(1e-2, 1e4))
        return over
    for name in ("k1", "k2"):
        over[name] = {
            "rho": data.draw(st.one_of(st.just(0.0), _pos(1e-2, 1e4))),
            "zeta": data.draw(_pos(1e-2, 1e3)),
            "b": data.draw(_pos(1e-2, 1e4)),
            "eps": data.draw(_pos(1e-3, 1.0)),
        }
    over["t1"] = data.draw(st.floats(0.0, 2.0))
    over["mode"] = data.draw(st.sampled_from(SWITCH_MODES))
    over["delta"] = data.draw(st.floats(1e-3, 0.5))
    return over


def _check_finite_torques(
    robot: RobotModel, kind: str, discretization: str | None, data: st.DataObject
) -> None:
    nv = robot.nv
    dt = data.draw(st.sampled_from([1e-4, 1e-3, 5e-3]))
    controller = make_controller(
        kind, robot, dt, discretization=discretization, **_overrides(data, kind, nv)
    )
    controller.reset()
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    # A few consecutive samples, so the STA state and gain schedule evolve.
    t = data.draw(st.floats(0.0, 5.0))
    for _ in range(data.draw(st.integers(1, 6))):
        q_ref = data.draw(st.lists(st.floats(-3.0, 3.0), min_size=nv, max_size=nv))
        q_ref = np.clip(q_ref, lo, hi)
        e = np.array(data.draw(st.lists(_error, min_size=nv, max_size=nv)))
        v = np.array(data.draw(st.lists(_speed, min_size=nv, max_size=nv)))
        v_ref = np.array(data.draw(st.lists(_speed, min_size=nv, max_size=nv)))
        a_ref = np.array(data.draw(st.lists(st.floats(-1e3, 1e3), min_size=nv, max_size=nv)))
        tau = controller.step(t, q_ref + e, v, q_ref, v_ref, a_ref)
        assert tau.shape == (nv,)
        assert np.all(np.isfinite(tau)), (tau, controller.signals)
        t += dt


@pytest.mark.parametrize(("kind", "discretization"), VARIANTS)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_two_link_torque_is_finite(
    two_link: RobotModel, kind: str, discretization: str | None, data: st.DataObject
) -> None:
    _check_finite_torques(two_link, kind, discretization, data)


@pytest.mark.parametrize(("kind", "discretization"), VARIANTS)
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_ur5_torque_is_finite(
    ur5: RobotModel, kind: str, discretization: str | None, data: st.DataObject
) -> None:
    _check_finite_torques(ur5, kind, discretization, data)


# ------------------------------------------------------------ random configs

# Leaf values: mostly plausible, sometimes of the wrong kind entirely.
_garbage = st.one_of(
    st.text(max_size=4),
    st.booleans(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.integers(-3, 3), max_size=4),
    st.dictionaries(st.sampled_from(["a", "kind"]), st.integers(), max_size=2),
)


def _maybe(valid: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """``valid`` nine times in ten, else a value of the wrong kind."""
    return st.integers(0, 9).flatmap(lambda i: _garbage if i == 0 else valid)


def _per_joint(values: st.SearchStrategy[float]) -> st.SearchStrategy[Any]:
    return _maybe(st.one_of(values, st.lists(values, min_size=1, max_size=3)))


def _table(entries: dict[str, st.SearchStrategy[Any]]) -> st.SearchStrategy[dict[str, Any]]:
    """A table with any subset of ``entries``."""
    return st.fixed_dictionaries({}, optional=entries)


_trajectory = st.one_of(
    st.just({"kind": "paper"}),
    _table(
        {
            "kind": st.just("sine"),
            "amplitude": _per_joint(st.floats(-2.0, 2.0)),
            "frequency": _per_joint(st.floats(0.0, 5.0)),
            "phase": _per_joint(st.floats(-4.0, 4.0)),
            "offset": _per_joint(st.floats(-2.0, 2.0)),
        }
    ),
    _table(
        {
            "kind": st.just("quintic"),
            "q0": _per_joint(st.floats(-2.0, 2.0)),
            "q1": _per_joint(st.floats(-2.0, 2.0)),
            "t0": _maybe(st.floats(0.0, 0.05)),
            "t1": _maybe(st.floats(0.0, 0.1)),
        }
    ),
    _table(
        {
            "kind": st.just("waypoints"),
            "times": _maybe(st.lists(st.floats(0.0, 0.1), min_size=2, max_size=4)),
            "positions": _maybe(
                st.lists(st.lists(st.floats(-2, 2), min_size=2, max_size=2), min_size=2, max_size=4)
            ),
            "bc_type": _maybe(st.sampled_from(["clamped", "natural"])),
        }
    ),
)

_controller = _table(
    {
        "kind": _maybe(st.sampled_from(["bf-sta", "fixed-sta", "ct-pd"])),
        "discretization": _maybe(st.sampled_from(["explicit", "implicit", "implicit-dc"])),
        "preset": _maybe(st.sampled_from(["paper", "paper-set2-joint2"])),
        "beta": _per_joint(st.floats(0.1, 50.0)),
        "alpha": _per_joint(st.floats(0.3, 1.0)),
        "delay_compensation": _maybe(st.booleans()),
        "k1": _maybe(
            _table({"rho": _per_joint(st.floats(0.0, 1e4)), "b": _per_joint(st.floats(1.0, 1e3))})
        ),
        "mode": _maybe(st.sampled_from(["latch", "time", "event"])),
        "kp": _per_joint(st.floats(1.0, 1e3)),
    }
)

_config = st.fixed_dictionaries(
    {
        "simulation": _table(
            {
                "duration": st.floats(0.005, 0.04),
                "rate": _maybe(st.sampled_from([200.0, 1000.0, 4000.0])),
                "substeps": _maybe(st.integers(1, 4)),
                "initial_q": _per_joint(st.floats(-2.0, 2.0)),
                "initial_v": _per_joint(st.floats(-5.0, 5.0)),
                "torque_limit": _maybe(
                    st.one_of(st.sampled_from(["none", "urdf"]), st.floats(1.0, 1e3))
                ),
                "v_max": _maybe(st.floats(1.0, 1e3)),
            }
        )
    },
    optional={
        "plant": _table({"mass_scale": _per_joint(st.floats(0.5, 2.0))}),
        "reference": _trajectory,
        "controller": _controller,
        "disturbance": _table(
            {
                "kind": _maybe(st.sampled_from(["paper", "sine", "none"])),
                "amplitude": _per_joint(st.floats(0.0, 5.0)),
            }
        ),
    },
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config=_config)
def test_random_config_runs_or_gives_a_clean_error(config: dict[str, Any]) -> None:
    try:
        experiment = Experiment.from_dict(config)
    except StsmcError as exc:
        message = str(exc)
        assert message and "\n" not in message
        return
    # A config that loads also runs (diverging is an outcome, not an error)
    # and writes back to TOML that loads to the same configuration.
    result = experiment.run(progress=False)
    assert result.status in ("completed", "diverged", "limit_exceeded")
    assert result.t.shape[0] >= 1 and np.all(np.isfinite(result.q))
    assert Experiment.from_dict(experiment.config).config == experiment.config
