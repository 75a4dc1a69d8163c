"""The ramp-then-barrier gain schedule: ramp, switch modes, barrier, clamp."""

from __future__ import annotations

import numpy as np
import pytest

from stsmc_pin.control import (
    BarrierGainLaw,
    BarrierGainParams,
    FixedGainLaw,
    FixedGainParams,
    GainScheduleParams,
)
from stsmc_pin.errors import ParameterError

K1 = GainScheduleParams(rho=7000.0, zeta=1.0, b=600.0, eps=0.1)
K2 = GainScheduleParams(rho=500.0, zeta=5.0, b=100.0, eps=0.1)


def _gains(mode: str = "latch", nv: int = 2, **kw: float) -> BarrierGainLaw:
    return BarrierGainLaw(BarrierGainParams(K1, K2, t1=0.5, mode=mode, **kw), nv)


def test_ramp_before_t1_whatever_s() -> None:
    g = _gains()
    for t in (0.0, 0.1, 0.49):
        g.update(t, np.array([0.0, 5.0]))
        np.testing.assert_allclose(g.k1, 7000.0 * t + 1.0)
        np.testing.assert_allclose(g.k2, 500.0 * t + 5.0)
        assert not g.switched.any() and not g.clamp_hit.any()


def test_latch_switches_each_joint_at_first_small_s_after_t1_and_stays() -> None:
    g = _gains()
    g.update(0.6, np.array([0.05, 0.2]))  # joint 1 inside eps, joint 2 not
    np.testing.assert_array_equal(g.switched, [True, False])
    np.testing.assert_allclose(g.k1, [0.1 * 600.0 / (0.1 - 0.05), 7000.0 * 0.6 + 1.0])
    np.testing.assert_allclose(g.k2, [0.1 * 100.0 / (0.1 - 0.05), 500.0 * 0.6 + 5.0])
    g.update(0.7, np.array([0.0, -0.09]))
    np.testing.assert_array_equal(g.switched, [True, True])
    np.testing.assert_allclose(g.k1, [600.0, 0.1 * 600.0 / (0.1 - 0.09)])
    # Latched: |s| leaving eps does not bring back the ramp; the clamp bounds the gain.
    g.update(0.8, np.array([0.5, 0.0]))
    np.testing.assert_array_equal(g.switched, [True, True])
    np.testing.assert_allclose(g.k1, [0.1 * 600.0 / (0.01 * 0.1), 600.0])
    np.testing.assert_array_equal(g.clamp_hit, [True, False])
    np.testing.assert_array_equal(g.clamp_count, [1, 0])
    g.update(0.9, np.array([-0.2, 0.0]))
    np.testing.assert_array_equal(g.clamp_count, [2, 0])
    g.reset()
    assert not g.switched.any() and not g.clamp_count.any()
    g.update(0.2, np.array([0.0, 0.0]))
    np.testing.assert_allclose(g.k1, 7000.0 * 0.2 + 1.0)


def test_modes_differ_as_specified() -> None:
    s = np.array([0.2, 0.04])  # joint 1 outside eps, joint 2 inside eps / 2
    latch, time, event = _gains("latch"), _gains("time"), _gains("event")
    for g in (latch, time, event):
        g.update(0.1, s)
    # Before t1 only "event" switches, and only where |s| <= eps / 2.
    np.testing.assert_array_equal(latch.switched, [False, False])
    np.testing.assert_array_equal(time.switched, [False, False])
    np.testing.assert_array_equal(event.switched, [False, True])
    for g in (latch, time, event):
        g.update(0.5, s)
    # At t1: "time" switches every joint (joint 1 clamped), "latch" only inside eps.
    np.testing.assert_array_equal(latch.switched, [False, True])
    np.testing.assert_array_equal(time.switched, [True, True])
    np.testing.assert_array_equal(time.clamp_hit, [True, False])
    np.testing.assert_array_equal(event.switched, [False, True])
    # |s| = 0.07: inside eps but not eps / 2: latch switches, event does not.
    for g in (latch, event):
        g.update(0.6, np.array([0.07, 0.0]))
    np.testing.assert_array_equal(latch.switched, [True, True])
    np.testing.assert_array_equal(event.switched, [False, True])


def test_clamp_margin_and_gains_stay_finite() -> None:
    g = _gains("time", delta=0.1)
    g.update(1.0, np.array([0.1, 1e9]))
    np.testing.assert_allclose(g.k1, 600.0 / 0.1)
    np.testing.assert_allclose(g.k2, 100.0 / 0.1)
    assert g.clamp_hit.all()


def test_switch_uses_the_smaller_eps_of_the_two_gains() -> None:
    k2 = GainScheduleParams(rho=500.0, zeta=5.0, b=100.0, eps=0.05)
    g = BarrierGainLaw(BarrierGainParams(K1, k2), 1)
    g.update(0.6, np.array([0.07]))  # inside eps1 = 0.1, outside eps2 = 0.05
    assert not g.switched[0]
    g.update(0.6, np.array([0.04]))
    assert g.switched[0]
    np.testing.assert_allclose(g.k2, 0.05 * 100.0 / (0.05 - 0.04))


def test_per_joint_schedules_and_fixed_gains() -> None:
    k1 = GainScheduleParams(rho=[7000.0, 1.0, 1.0], zeta=1.0, b=[600.0, 50.0, 50.0], eps=0.1)
    g = BarrierGainLaw(BarrierGainParams(k1, K2), 3)
    g.update(0.2, np.zeros(3))
    np.testing.assert_allclose(g.k1, [1401.0, 1.2, 1.2])
    with pytest.raises(ParameterError, match="k1.rho"):
        BarrierGainLaw(BarrierGainParams(k1, K2), 2)
    f = FixedGainLaw(FixedGainParams(k1=[1.0, 2.0], k2=3.0), 2)
    f.update(10.0, np.array([1.0, -1.0]))
    np.testing.assert_allclose(f.k1, [1.0, 2.0])
    np.testing.assert_allclose(f.k2, [3.0, 3.0])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"rho": -1.0}, "rho"),
        ({"zeta": 0.0}, "zeta"),
        ({"b": [1.0, -2.0]}, "b"),
        ({"eps": float("nan")}, "eps"),
        ({"eps": [[0.1]]}, "eps"),
        ({"b": "big"}, "b"),
    ],
)
def test_bad_schedule_values_name_the_parameter(kwargs: dict[str, object], name: str) -> None:
    base: dict[str, object] = {"rho": 1.0, "zeta": 1.0, "b": 1.0, "eps": 0.1}
    with pytest.raises(ParameterError, match=rf"^{name}(\[\d+\])*:"):
        GainScheduleParams(**{**base, **kwargs})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"t1": -0.1}, "t1"),
        ({"mode": "never"}, "mode"),
        ({"delta": 1.0}, "delta"),
        ({"delta": 0}, "delta"),
    ],
)
def test_bad_law_values_name_the_parameter(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(ParameterError, match=rf"^{name}(\[\d+\])*:"):
        BarrierGainParams(K1, K2, **kwargs)  # type: ignore[arg-type]


def test_round_trip_through_dict() -> None:
    p = BarrierGainParams(
        K1, GainScheduleParams(rho=[1.0, 2.0], zeta=1.0, b=3.0, eps=0.2), mode="event"
    )
    d = p.to_dict()
    assert d["k2"] == {"rho": [1.0, 2.0], "zeta": 1.0, "b": 3.0, "eps": 0.2}
    assert BarrierGainParams.from_dict(d) == p
    with pytest.raises(ParameterError, match="unknown parameter"):
        BarrierGainParams.from_dict({**d, "t2": 1.0})
    with pytest.raises(ParameterError, match="missing parameter.*eps"):
        GainScheduleParams.from_dict({"rho": 1.0, "zeta": 1.0, "b": 1.0})
