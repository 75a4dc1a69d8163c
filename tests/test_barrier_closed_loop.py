"""The barrier phase in closed loop, checked against references that share no code with the package.

- On the paper's case (5 s, the barrier on from ``t1 = 0.5 s``) and on a case
  that hits the clamp, the logged ``k1``, ``k2`` are the ramp of docs/theory.md
  before each joint's switch and ``eps b / (eps - min(|s|, (1 - delta) eps))``
  of the logged ``s`` after it, the switch sample being found from the logged
  ``s`` by the latch rule.
- The whole paper case, with the fixed-step RK4 plant, equals an independent
  simulation (``independent.py``: the closed-form 2-link arm, the law in
  plain numpy, its own RK4) on ``q``, ``s``, ``k1`` and ``k2`` at every
  sample, barrier phase included.
"""

from __future__ import annotations

import independent as ind
import numpy as np
import pytest

from stsmc_pin.config import Experiment, paper_case_config, run_paper_case
from stsmc_pin.result import Result

# Paper values (docs/theory.md, section 4), written here rather than read from the package.
RHO, ZETA, B, EPS = (
    {"k1": 7000.0, "k2": 500.0},
    {"k1": 1.0, "k2": 5.0},
    {"k1": 600.0, "k2": 100.0},
    0.1,
)
T1, DELTA = 0.5, 0.01


@pytest.fixture(scope="module")
def paper_run() -> Result:
    run = run_paper_case(progress=False)
    assert run.status == "completed"
    return run


def _check_schedule(run: Result, t1: float, switch_at_t1: bool) -> np.ndarray:
    """Ramp before each joint's switch, barrier of the logged s after; returns the switch samples.

    ``switch_at_t1``: the ``"time"`` rule (every joint at the first sample with
    ``t >= t1``), else the latch rule (the first with ``t >= t1`` and ``|s| < eps``).
    """
    t, s = run.t[:, None], np.abs(run.s)
    eligible = (t >= t1) & ((s >= 0) if switch_at_t1 else (s < EPS))
    assert eligible.any(axis=0).all(), "a joint never switched to the barrier"
    first = np.argmax(eligible, axis=0)
    on = np.arange(t.shape[0])[:, None] >= first
    for name in ("k1", "k2"):
        ramp = RHO[name] * t + ZETA[name]
        barrier = EPS * B[name] / (EPS - np.minimum(s, (1.0 - DELTA) * EPS))
        expected = np.where(on, barrier, ramp)
        np.testing.assert_allclose(getattr(run, name), expected, rtol=1e-12, err_msg=name)
    clamped = on & (s > (1.0 - DELTA) * EPS)
    assert run.meta["barrier_clamp_hits"] == clamped.sum(axis=0).tolist()
    return first


def test_paper_case_gains_are_the_ramp_then_the_barrier_of_the_logged_s(
    paper_run: Result,
) -> None:
    first = _check_schedule(paper_run, T1, switch_at_t1=False)
    # Both joints latch at t1 (|s| is already small) and stay inside the band.
    np.testing.assert_array_equal(paper_run.t[first], [T1, T1])
    after = paper_run.t >= T1
    assert np.abs(paper_run.s[after]).max() < (1.0 - DELTA) * EPS
    # The barrier gain exceeds b by |s| / (eps - |s|): large enough to see a wrong formula.
    assert np.all(paper_run.k2[after] > B["k2"]) and np.median(np.abs(paper_run.s[after])) > 1e-5


def test_clamp_in_closed_loop_with_the_time_switch() -> None:
    """``mode = "time"``, ``t1 = 0``: the barrier from the first sample, |s| far outside it."""
    config = paper_case_config(duration=0.3)
    config["controller"].update(mode="time", t1=0.0)
    run = Experiment.from_dict(config).run(progress=False)
    assert run.status == "completed"
    first = _check_schedule(run, 0.0, switch_at_t1=True)
    np.testing.assert_array_equal(first, [0, 0])
    hits = run.meta["barrier_clamp_hits"]
    assert min(hits) > 0 and max(hits) < run.t.size  # clamped at first, then inside the band
    assert run.k1.max() == pytest.approx(B["k1"] / DELTA, rel=1e-12)


def test_paper_case_equals_an_independent_simulation() -> None:
    """The package's run and ``independent.paper_closed_loop`` agree at every sample.

    Both integrate the plant with classic RK4 steps of 0.1 ms (``substeps =
    10``, the package's fixed-step option), so they differ by round-off only;
    a wrong gain formula moves k1, k2 by about |s| / eps, 1e-3 here, and the
    state with them.
    """
    config = paper_case_config()
    config["simulation"]["substeps"] = 10
    run = Experiment.from_dict(config).run(progress=False)
    assert run.status == "completed" and run.meta["integrator"] == "rk4"
    ref = ind.paper_closed_loop(ind.paper_law(), duration=5.0, substeps=10)
    np.testing.assert_array_equal(run.t, ref["t"])
    np.testing.assert_allclose(run.q, ref["q"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(run.s, ref["s"], rtol=0, atol=1e-9)
    for name in ("k1", "k2"):
        np.testing.assert_allclose(getattr(run, name), ref[name], rtol=1e-9, err_msg=name)
    # The comparison covers the barrier phase: 90 % of the samples.
    assert np.mean(ref["t"] >= T1) > 0.89
