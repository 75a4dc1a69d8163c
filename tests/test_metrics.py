"""Metrics on synthetic results whose answers are known in closed form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from stsmc_pin.errors import ParameterError
from stsmc_pin.metrics import (
    CHATTER_CUTOFF_FRACTION,
    comparison_table,
    compute_metrics,
    high_pass,
    paper_claims,
    settle_times,
    write_metrics,
)
from stsmc_pin.result import Result

DT = 1e-3


def _result(t: np.ndarray, e: np.ndarray, tau: np.ndarray, status: str = "completed") -> Result:
    n, nv = e.shape
    zeros = np.zeros((n, nv))
    return Result(
        t=t,
        q=e.copy(),
        v=zeros,
        q_ref=zeros,
        v_ref=zeros,
        tau=tau,
        s=zeros,
        k1=np.full((n, nv), 3.0),
        k2=np.full((n, nv), 4.0),
        joint_names=[f"j{i}" for i in range(nv)],
        status=status,
        meta={"dt": DT, "barrier_clamp_hits": [0] * nv, "torque_limit_hits": [0] * nv},
    )


def test_settle_time_of_a_decaying_exponential() -> None:
    # e = 0.1 exp(-t / 0.1): |e| <= 0.01 from t = 0.1 ln 10, <= 0.001 from 0.1 ln 100;
    # on the 1 ms grid the first sample at or after that time.
    t = np.arange(3001) * DT
    e = np.stack([0.1 * np.exp(-t / 0.1), -0.1 * np.exp(-t / 0.2)], axis=1)
    m = compute_metrics(_result(t, e, np.zeros_like(e)))
    expected = {
        "0.01": [0.1 * math.log(10), 0.2 * math.log(10)],
        "0.001": [0.1 * math.log(100), 0.2 * math.log(100)],
    }
    for key, values in expected.items():
        for got, want in zip(m["settle_time"][key], values, strict=True):
            assert want <= got < want + DT + 1e-12


def test_settle_time_counts_the_last_excursion_and_never() -> None:
    t = np.arange(11) * 0.1
    e = np.zeros((11, 3))
    e[:3, 0] = 1.0  # settles at t[3] = 0.3
    e[7, 1] = 1.0  # a late excursion: settles at t[8] = 0.8
    e[10, 2] = 1.0  # outside at the end: never
    assert settle_times(t, e, 0.01) == [pytest.approx(0.3), pytest.approx(0.8), None]
    assert settle_times(t, np.zeros((11, 1)), 0.01) == [0.0]


def test_rms_peak_energy_and_variation() -> None:
    t = np.arange(2001) * DT  # 0 .. 2 s
    e = np.where(t[:, None] >= 1.0, 0.002, 0.5) * np.ones((1, 2))
    tau = np.where(t[:, None] >= 1.0, 3.0, -10.0) * np.array([[1.0, 2.0]])
    m = compute_metrics(_result(t, e, tau))
    assert m["rms_error"] == pytest.approx([0.002, 0.002])
    assert m["peak_torque"] == pytest.approx([10.0, 20.0])
    assert m["peak_torque_steady"] == pytest.approx([3.0, 6.0])
    # ZOH energy: 1000 samples of 100 (resp. 400) and 1000 applied of 9 (resp. 36), times dt.
    assert m["energy"] == pytest.approx(
        [(1000 * 100 + 1000 * 9) * DT, (1000 * 400 + 1000 * 36) * DT]
    )
    assert m["total_variation_rate"] == pytest.approx([0.0, 0.0])  # constant after 1 s
    # One jump of 13 (resp. 26) N m over the 2 s run.
    assert m["torque_variation"] == pytest.approx([6.5, 13.0])
    assert m["peak_k1"] == [3.0, 3.0] and m["peak_k2"] == [4.0, 4.0]


def test_chattering_of_fast_and_slow_sines() -> None:
    # Closed form: the zero-phase Butterworth passes a sine at f with gain
    # g = r / (1 + r), r = (f / fc)^(2 order); its RMS is g A / sqrt(2).
    # 200 Hz at fc = 50 Hz: g = 1 - 1.5e-5. A 0.5 Hz sine (g = 1e-16) and a
    # cubic (no content above any cutoff) leave nothing.
    t = np.arange(4001) * DT
    a = 0.7
    fast = 5.0 + a * np.sin(2 * np.pi * 200.0 * t + 0.3)
    slow = 20.0 * np.sin(2 * np.pi * 0.5 * t)
    cubic = 3.0 + 2.0 * t - 1.5 * t**2 + 0.25 * t**3
    tau = np.stack([fast, slow, cubic, slow + fast - 5.0], axis=1)
    m = compute_metrics(_result(t, np.zeros_like(tau), tau))
    fc = CHATTER_CUTOFF_FRACTION / DT
    assert m["chattering_cutoff_hz"] == pytest.approx(fc)
    r = (200.0 / fc) ** 8
    expected = r / (1 + r) * a / math.sqrt(2)
    assert m["chattering"][0] == pytest.approx(expected, rel=1e-3)
    assert m["chattering"][1] < 1e-9 * 20.0
    assert m["chattering"][2] < 1e-9
    assert m["chattering"][3] == pytest.approx(expected, rel=1e-3)  # the slow part adds nothing


def test_chattering_of_a_period_two_cycle_and_its_window() -> None:
    # A +-A alternation (the explicit STA's cycle, at the Nyquist rate) is
    # passed whole: chattering A. Only t >= t_steady counts: a cycle that
    # stops at 1 s leaves nothing after it.
    t = np.arange(3001) * DT
    a = 0.4
    cycle = a * (-1.0) ** np.arange(3001)
    early = np.where(t < 0.9, cycle, 0.0)
    m = compute_metrics(_result(t, np.zeros((3001, 2)), np.stack([cycle, early], axis=1)))
    assert m["chattering"][0] == pytest.approx(a, rel=1e-4)  # the ends cost 6e-5
    assert m["chattering"][1] < 1e-6 * a
    # Total variation: 2A per sample, 1000 samples per second, the whole run.
    assert m["torque_variation"][0] == pytest.approx(2 * a * 3000 / 3.0, rel=1e-12)
    # 899 jumps of 2A among the first 900 samples, then one of A back to zero.
    assert m["torque_variation"][1] == pytest.approx((2 * a * 899 + a) / 3.0, rel=1e-12)
    assert m["total_variation_rate"][1] == pytest.approx(0.0)


def test_chattering_cutoff_and_high_pass_bounds() -> None:
    t = np.arange(2001) * DT
    tau = np.sin(2 * np.pi * 30.0 * t)[:, None]
    # 30 Hz is below the default 50 Hz cutoff and above a 10 Hz one. The
    # smooth extension at the end damps the last ~0.1 s of an oscillation
    # (a time constant of a 10 Hz filter): 0.4 % of this 1 s window.
    low = compute_metrics(_result(t, np.zeros_like(tau), tau))["chattering"][0]
    high = compute_metrics(_result(t, np.zeros_like(tau), tau), chattering_cutoff=10.0)
    assert low < 0.05 and high["chattering"][0] == pytest.approx(1 / math.sqrt(2), rel=1e-2)
    assert high["chattering_cutoff_hz"] == 10.0
    with pytest.raises(ParameterError, match="cutoff"):
        high_pass(tau, DT, 500.0)  # the Nyquist frequency
    assert high_pass(tau[:1], DT, 50.0).shape == (1, 1)


def test_max_error_after_the_steady_time() -> None:
    t = np.arange(2001) * DT
    e = np.stack([np.where(t < 1.0, 3.0, 0.01 * np.sin(7 * t)), -0.02 * np.ones_like(t)], axis=1)
    m = compute_metrics(_result(t, e, np.zeros_like(e)))
    assert m["max_error"][0] == pytest.approx(np.max(np.abs(0.01 * np.sin(7 * t[t >= 1.0]))))
    assert m["max_error"][1] == pytest.approx(0.02)


def test_diverged_run_has_no_settle_time_and_json_round_trips(tmp_path) -> None:
    t = np.arange(100) * DT
    e = np.zeros((100, 2))
    m = compute_metrics(_result(t, e, np.zeros_like(e), status="diverged"))
    assert m["settle_time"]["0.01"] == [None, None]
    assert m["rms_error"] == [None, None]  # no sample after 1 s
    assert paper_claims(m) == [False, False]
    path = write_metrics(m, tmp_path / "metrics.json")
    assert json.loads(path.read_text()) == m
    table = comparison_table([("run", m)])
    assert "diverged at t = 0.099 s" in table and "never" in table


def test_paper_claims() -> None:
    m = {"settle_time": {"0.01": [0.11, 0.22]}}
    assert paper_claims(m) == [True, False]


def test_smooth_controller_on_the_ur5_does_not_chatter() -> None:
    # Computed-torque PD on a 0.5 Hz sine: a smooth torque, whose content
    # above 50 Hz is far below 1e-6 of its RMS (the measure has no floor set
    # by the task, unlike a moving-average residual).
    from stsmc_pin.config import Experiment

    experiment = Experiment.from_dict(
        {
            "robot": {"example": "ur5"},
            "reference": {"kind": "sine", "frequency": 0.5},
            "controller": {"kind": "ct-pd"},
            "simulation": {"duration": 3.0},
        }
    )
    result = experiment.run(progress=False)
    m = compute_metrics(result)
    assert result.completed
    steady = result.t >= m["t_steady"]
    tau_rms = np.sqrt(np.mean(result.tau[steady] ** 2, axis=0))
    assert np.all(tau_rms > 0.1)
    for chatter, rms in zip(m["chattering"], tau_rms, strict=True):
        assert chatter is not None and chatter < 1e-6 * rms
