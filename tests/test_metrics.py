"""Metrics on synthetic results whose answers are known in closed form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from stsmc_pin.metrics import (
    comparison_table,
    compute_metrics,
    moving_average_residual,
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
    assert m["peak_k1"] == [3.0, 3.0] and m["peak_k2"] == [4.0, 4.0]


def test_ripple_of_a_square_wave_and_a_ramp() -> None:
    # A period-2 square wave of amplitude A: the 5-sample centred average is
    # +-A/5, so the residual is +-4A/5 and its RMS is 4A/5. A ramp's centred
    # average equals the ramp: zero ripple.
    t = np.arange(3001) * DT
    a = 0.7
    square = a * (-1.0) ** np.arange(3001)
    tau = np.stack([square, 5.0 * t], axis=1)
    m = compute_metrics(_result(t, np.zeros_like(tau), tau))
    assert m["ripple_window_samples"] == 5
    assert m["ripple"][0] == pytest.approx(0.8 * a, rel=1e-12)
    assert m["ripple"][1] == pytest.approx(0.0, abs=1e-10)
    # Total variation of the square wave: 2A per sample, 1000 samples per second.
    assert m["total_variation_rate"][0] == pytest.approx(2 * a * 1000, rel=1e-9)


def test_moving_average_residual_shape_and_odd_width() -> None:
    x = np.arange(10.0)[:, None]
    assert moving_average_residual(x, 5).shape == (6, 1)
    with pytest.raises(ValueError, match="odd"):
        moving_average_residual(x, 4)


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
