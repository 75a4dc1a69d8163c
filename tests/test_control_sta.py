"""The STA step: the implicit inclusion, and the chattering levels of each scheme."""

from __future__ import annotations

import numpy as np
import pytest

from stsmc_pin.control import (
    FixedGainParams,
    FixedGainSta,
    FixedStaParams,
    TerminalSurfaceParams,
    explicit_sta_step,
    implicit_sta_step,
)


def _inclusion_residual(s, w, h, k1, k2, d=None):
    """Residual of s+ + h k1 sig(s+)^(1/2) + h^2 k2 sigma = z, relative to its terms."""
    s_next, u, w_next, sigma = implicit_sta_step(s, w, h, k1, k2, d)
    z = s + h * (w if d is None else w + d)
    root = np.sign(s_next) * np.sqrt(np.abs(s_next))
    terms = (np.abs(s_next), h * k1 * np.abs(root), h * h * k2 * np.abs(sigma), np.abs(z))
    scale = np.maximum(np.maximum.reduce(terms), np.finfo(float).tiny)
    residual = np.abs(s_next + h * k1 * root + h * h * k2 * sigma - z) / scale
    return s_next, u, w_next, sigma, residual


def test_implicit_step_solves_its_inclusion_on_random_cases() -> None:
    rng = np.random.default_rng(20200101)
    n = 10_000
    h = 10.0 ** rng.uniform(-5, -1, n)
    k1 = 10.0 ** rng.uniform(-2, 4, n)
    k2 = 10.0 ** rng.uniform(-2, 4, n)
    s = rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-12, 1, n)
    w = rng.normal(0.0, 1.0, n) * 10.0 ** rng.uniform(-3, 3, n)
    # A third of the cases inside |z| <= h^2 k2, built from a target z.
    inner = rng.random(n) < 1 / 3
    z_in = rng.uniform(-1, 1, n) * h * h * k2
    w = np.where(inner, (z_in - s) / h, w)
    s_next, u, w_next, sigma, residual = _inclusion_residual(s, w, h, k1, k2)
    z = s + h * w
    in_region = np.abs(z) <= h * h * k2
    assert in_region.sum() > 2000 and (~in_region).sum() > 2000
    assert np.max(residual) < 1e-12
    # sigma is a selection of Sign(s+).
    assert np.all(np.abs(sigma) <= 1.0)
    nonzero = s_next != 0
    assert np.all(sigma[nonzero] == np.sign(s_next[nonzero]))
    assert np.all(s_next[in_region] == 0.0)
    # The step is consistent: s+ = s + h u and w+ = w - h k2 sigma.
    np.testing.assert_allclose(s_next, s + h * u, rtol=1e-9, atol=1e-12 * np.abs(s).max())
    assert np.all(np.abs(w_next - (w - h * k2 * sigma)) <= 1e-14 * (np.abs(w) + h * k2))


def test_implicit_step_with_disturbance_term_and_zero_gains() -> None:
    rng = np.random.default_rng(7)
    n = 1000
    s, w, d = rng.normal(size=(3, n))
    k1 = np.where(rng.random(n) < 0.5, 0.0, 50.0)
    k2 = np.where(rng.random(n) < 0.5, 0.0, 20.0)
    s_next, u, _, _, residual = _inclusion_residual(s, w, 1e-3, k1, k2, d)
    assert np.all(np.isfinite(u))
    assert np.max(residual) < 1e-12
    np.testing.assert_allclose(s_next, s + 1e-3 * (u + d), rtol=1e-9, atol=1e-15)
    # z = 0 with zero gains: nothing to do, and no 0/0.
    s_next, u, w_next, sigma = implicit_sta_step(
        np.zeros(1), np.zeros(1), 1e-3, np.zeros(1), np.zeros(1)
    )
    assert s_next[0] == u[0] == w_next[0] == sigma[0] == 0.0


def test_explicit_step_is_forward_euler() -> None:
    s = np.array([-4.0, 0.0, 9.0])
    w = np.array([1.0, 2.0, 3.0])
    u, w_next = explicit_sta_step(s, w, 0.01, np.full(3, 2.0), np.full(3, 10.0))
    np.testing.assert_allclose(u, [1.0 + 2.0 * 2.0, 2.0, 3.0 - 2.0 * 3.0])
    np.testing.assert_allclose(w_next, [1.0 + 0.1, 2.0, 3.0 - 0.1])


class _UnitDoubleIntegrator:
    """A "robot" of independent unit masses without gravity: M = I, nle = 0."""

    def __init__(self, nv: int) -> None:
        self.nv = nv
        self._m = np.eye(nv)
        self._zero = np.zeros(nv)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return self._m

    def nle(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self._zero


# delta(t) = 1 + 0.5 sin(2 t): |delta| <= 1.5, |d delta / dt| <= 1.
DELTA_MAX, DDELTA_MAX = 1.5, 1.0


def _delta_integrals(t0: float, h: float) -> tuple[float, float]:
    """Single and double integrals of delta over [t0, t0 + h]."""
    t1 = t0 + h
    single = h - 0.25 * (np.cos(2 * t1) - np.cos(2 * t0))
    double = 0.5 * h * h - 0.25 * (0.5 * (np.sin(2 * t1) - np.sin(2 * t0)) - h * np.cos(2 * t0))
    return single, double


def _tail_peak(
    discretization: str,
    h: float,
    k1: np.ndarray,
    k2: float,
    t_end: float = 4.0,
    delayed: bool = False,
    delay_compensation: bool = False,
):
    """max |s| over the second half of a run of x'' = tau + delta(t), tau held (ZOH).

    The plant is integrated exactly. Each joint has its own k1. The surface is
    s = de + 1e-3 e (linear, nearly s = v), so ds/dt = u + delta up to a
    negligible term. ``delayed``: the torque computed at a sample is applied
    over the next sample instead (one sample of computation delay).
    """
    nv = k1.size
    robot = _UnitDoubleIntegrator(nv)
    params = FixedStaParams(
        TerminalSurfaceParams(beta=1e-3, alpha=1.0),
        FixedGainParams(k1=tuple(k1), k2=k2),
        discretization=discretization,
        delay_compensation=delay_compensation,
    )
    ctrl = FixedGainSta(robot, h, params)  # type: ignore[arg-type]
    x, v = np.zeros(nv), np.full(nv, 0.5)
    zero = np.zeros(nv)
    n = int(round(t_end / h))
    peak = np.zeros(nv)
    held = np.zeros(nv)
    for k in range(n):
        t = k * h
        computed = ctrl.step(t, x, v, zero, zero, zero)
        tau = held.copy() if delayed else computed
        held[:] = computed
        single, double = _delta_integrals(t, h)
        x = x + h * v + 0.5 * h * h * tau + double
        v = v + h * tau + single
        if k >= n // 2:
            np.maximum(peak, np.abs(ctrl.signals.s), out=peak)
    return peak


H = (1e-3, 5e-4)


@pytest.mark.parametrize("discretization", ["explicit", "implicit", "implicit-dc"])
def test_chattering_levels_and_orders_on_a_double_integrator(discretization: str) -> None:
    k1 = np.array([10.0, 100.0])
    peaks = {h: _tail_peak(discretization, h, k1, k2=5.0) for h in H}
    order = np.log2(peaks[H[0]] / peaks[H[1]])
    for h in H:
        if discretization == "explicit":
            # |s| ~ (h k1)^2: grows 100x when k1 grows 10x.
            level = peaks[h] / (h * k1) ** 2
            assert np.all((level > 0.1) & (level < 1.0)), level
        elif discretization == "implicit":
            # |s| ~ h |delta|, whatever k1.
            level = peaks[h] / (h * DELTA_MAX)
            assert np.all((level > 0.5) & (level < 1.5)), level
            assert peaks[h][1] < 1.1 * peaks[h][0]
        else:
            # |s| ~ h^2 |d delta / dt|, whatever k1.
            level = peaks[h] / (h * h * DDELTA_MAX)
            assert np.all((level > 0.5) & (level < 1.5)), level
            assert peaks[h][1] < 1.1 * peaks[h][0]
    expected = 1.0 if discretization == "implicit" else 2.0
    np.testing.assert_allclose(order, expected, atol=0.2)


@pytest.mark.parametrize("discretization", ["implicit", "implicit-dc"])
def test_delay_compensation_under_one_sample_of_delay(discretization: str) -> None:
    """Delayed by one sample, the compensated schemes keep their level within a
    small factor (implicit: about 2 h |delta|, the prediction s_k + h u_(k-1)
    ignoring delta; implicit-dc: about h^2 |d delta / dt| again); without the
    compensation implicit-dc is far worse."""
    h, k1 = 1e-3, np.array([10.0, 100.0])
    on_time = _tail_peak(discretization, h, k1, 5.0)
    compensated = _tail_peak(discretization, h, k1, 5.0, delayed=True, delay_compensation=True)
    assert np.all(compensated < 3.0 * on_time), (compensated, on_time)
    if discretization == "implicit-dc":
        uncompensated = _tail_peak(discretization, h, k1, 5.0, delayed=True)
        assert np.all(~(uncompensated < 10.0 * compensated)), (uncompensated, compensated)
