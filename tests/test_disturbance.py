"""Disturbances: the paper's formula with its t = 0 guard, sine, none, input checks, blocks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stsmc_pin.control import make_controller
from stsmc_pin.disturbance import (
    PAPER_HOLD_TIME,
    NoDisturbance,
    PaperDisturbance,
    SineDisturbance,
    make_disturbance,
)
from stsmc_pin.errors import ParameterError
from stsmc_pin.reference import PaperReference
from stsmc_pin.robot import RobotModel
from stsmc_pin.simulate import simulate


def test_paper_formula_and_guard() -> None:
    d = PaperDisturbance()
    t = 0.37
    np.testing.assert_allclose(d(t), [math.sin(20 / (math.pi * t)), math.cos(20 / (math.pi * t))])
    held = d(PAPER_HOLD_TIME).copy()
    for t_small in (0.0, 1e-9, 0.5 * PAPER_HOLD_TIME):
        out = d(t_small)
        assert np.all(np.isfinite(out))
        np.testing.assert_array_equal(out, held)


def test_paper_other_joint_counts_alternate_sine_cosine() -> None:
    d = PaperDisturbance(nv=5, amplitude=2.0)
    arg = 20 / (math.pi * 0.4)
    s, c = 2 * math.sin(arg), 2 * math.cos(arg)
    np.testing.assert_allclose(d(0.4), [s, c, s, c, s])


def test_sine_and_none() -> None:
    d = SineDisturbance(2, amplitude=[1.0, 3.0], frequency=10.0, phase=[0.0, math.pi / 2])
    t = 0.013
    np.testing.assert_allclose(
        d(t), [math.sin(20 * math.pi * t), 3 * math.cos(20 * math.pi * t)], atol=1e-14
    )
    assert not d.is_zero
    z = NoDisturbance(3)
    assert z.is_zero and z(1.0).tolist() == [0.0, 0.0, 0.0]


def test_make_disturbance_and_errors() -> None:
    assert make_disturbance("none", 2).is_zero
    assert make_disturbance("paper", 2, amplitude=0.5).describe()["amplitude"] == [0.5, 0.5]
    with pytest.raises(ParameterError, match="accepted"):
        make_disturbance("noise", 2)
    with pytest.raises(ParameterError, match="frequency"):
        make_disturbance("sine", 2, frequency=-1.0)
    with pytest.raises(ParameterError, match="amplitude"):
        make_disturbance("sine", 2, amplitude=[1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="none"):
        make_disturbance("none", 2, amplitude=1.0)
    with pytest.raises(ParameterError, match="nv"):
        NoDisturbance(0)


@pytest.mark.parametrize(
    "dist",
    [
        PaperDisturbance(),
        PaperDisturbance(3, amplitude=[1.0, 2.0, 3.0]),
        SineDisturbance(2, amplitude=[1.0, 2.0], frequency=[3.0, 0.5], phase=[0.0, 1.0]),
    ],
)
def test_sample_many_equals_call(dist: PaperDisturbance | SineDisturbance) -> None:
    t = np.concatenate([[0.0, 1e-4, 1e-3], np.linspace(0.0, 3.0, 3001)])
    np.testing.assert_array_equal(dist.sample_many(t), np.array([dist(x).copy() for x in t]))


class _CallOnly:
    """A user disturbance with ``__call__`` only: the simulator calls it per stage time."""

    is_zero = False

    def __init__(self, inner: PaperDisturbance) -> None:
        self.inner, self.nv = inner, inner.nv

    def __call__(self, t: float) -> np.ndarray:
        return self.inner(t)

    def describe(self) -> dict[str, str]:
        return {"kind": "call-only"}


def test_sample_many_and_call_drive_the_same_run() -> None:
    robot = RobotModel.default()
    runs = [
        simulate(
            make_controller("bf-sta", robot, 1e-3),
            PaperReference(),
            duration=0.3,
            substeps=3,
            disturbance=d,
        )
        for d in (PaperDisturbance(), _CallOnly(PaperDisturbance()))
    ]
    for name in ("q", "v", "tau"):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))
