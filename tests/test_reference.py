"""References: analytic derivatives agree with finite differences, inputs are checked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stsmc_pin.errors import ParameterError
from stsmc_pin.reference import (
    BlendedReference,
    PaperReference,
    QuinticReference,
    SineReference,
    WaypointsReference,
    blend_in,
    make_reference,
)


def _central_difference(ref, t: float, h: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """(dq/dt, dv/dt) by central differences (error ~ h^2 |q'''| ~ 1e-9 here)."""
    qp, vp, _ = (x.copy() for x in ref.sample(t + h))
    qm, vm, _ = (x.copy() for x in ref.sample(t - h))
    return (qp - qm) / (2 * h), (vp - vm) / (2 * h)


def test_paper_reference_matches_formula() -> None:
    ref = PaperReference()
    for t in (0.0, 0.3, 1.7):
        q_ref, v_ref, a_ref = ref.sample(t)
        pi = math.pi
        np.testing.assert_allclose(q_ref, [math.sin(pi * t), math.cos(pi * t)], atol=1e-15)
        np.testing.assert_allclose(
            v_ref, [pi * math.cos(pi * t), -pi * math.sin(pi * t)], atol=1e-14
        )
        np.testing.assert_allclose(a_ref, -(pi**2) * q_ref, atol=1e-13)


@pytest.mark.parametrize(
    "ref",
    [
        PaperReference(),
        SineReference(
            amplitude=[0.2, 0.5, 1.0], frequency=[0.3, 1.0, 2.0], phase=0.4, offset=[1, 2, 3]
        ),
        QuinticReference(q0=[0.0, 1.0], q1=[1.0, -2.0], t0=0.5, t1=2.0),
    ],
    ids=["paper", "sine", "quintic"],
)
def test_derivatives_match_finite_differences(ref) -> None:
    # Tolerance 1e-6: finite-difference truncation (~1e-9) plus round-off
    # (~1e-16 / 1e-5 = 1e-11, amplified by the 2 pi f factors), far below it.
    for t in np.linspace(0.6, 1.9, 7):
        dq, dv = _central_difference(ref, float(t))
        _, v_ref, a_ref = ref.sample(float(t))
        np.testing.assert_allclose(v_ref, dq, atol=1e-6)
        np.testing.assert_allclose(a_ref, dv, atol=1e-6)


def test_quintic_endpoints_and_rest() -> None:
    ref = QuinticReference(q0=[0.0, 1.0], q1=[1.0, -2.0], t0=0.5, t1=2.0)
    for t, q in ((0.0, [0.0, 1.0]), (0.5, [0.0, 1.0]), (2.0, [1.0, -2.0]), (3.0, [1.0, -2.0])):
        q_ref, v_ref, a_ref = ref.sample(t)
        np.testing.assert_allclose(q_ref, q, atol=1e-14)
        np.testing.assert_allclose(v_ref, 0.0, atol=1e-14)
        np.testing.assert_allclose(a_ref, 0.0, atol=1e-14)
    q_mid, _, a_mid = ref.sample(1.25)
    np.testing.assert_allclose(q_mid, [0.5, -0.5], atol=1e-14)  # p(1/2) = 1/2 by symmetry
    np.testing.assert_allclose(a_mid, 0.0, atol=1e-12)  # acceleration changes sign mid-way


def test_sine_scalars_need_nv_and_broadcast() -> None:
    with pytest.raises(ParameterError, match="nv"):
        SineReference(amplitude=1.0, frequency=1.0)
    ref = SineReference(amplitude=1.0, frequency=1.0, nv=3)
    assert ref.sample(0.25)[0].tolist() == pytest.approx([1.0, 1.0, 1.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"amplitude": [1.0, 2.0], "frequency": [1.0, 2.0, 3.0]}, "frequency"),
        ({"amplitude": [1.0, float("nan")], "frequency": 1.0}, "amplitude"),
        ({"amplitude": [1.0, 1.0], "frequency": -1.0}, "frequency"),
    ],
)
def test_sine_rejects_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        SineReference(**kwargs)


def test_quintic_rejects_bad_times_and_sizes() -> None:
    with pytest.raises(ParameterError, match="t1"):
        QuinticReference(q0=[0.0], q1=[1.0], t0=1.0, t1=1.0)
    with pytest.raises(ParameterError, match="q1"):
        QuinticReference(q0=[0.0, 0.0], q1=[1.0, 1.0, 1.0], t1=1.0)


def test_make_reference() -> None:
    assert isinstance(make_reference("paper", 2), PaperReference)
    sine = make_reference("sine", 2, amplitude=0.1, frequency=0.5)
    assert sine.nv == 2 and sine.describe()["kind"] == "sine"
    with pytest.raises(ParameterError, match="paper"):
        make_reference("paper", 7)
    with pytest.raises(ParameterError, match="accepted"):
        make_reference("spiral", 2)
    with pytest.raises(ParameterError, match="sine"):
        make_reference("sine", 2, amplitude=0.1, frequency=0.5, wobble=1.0)


# ------------------------------------------------------------------ the blend
def _quintic_through(t1: float, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Coefficients c0..c5 of the quintic with (p, p', p'') = start at 0 and end at t1.

    Solved here from its six boundary conditions, not from the package's formula.
    """
    rows = []
    for t in (0.0, t1):
        rows.append([t**k for k in range(6)])
        rows.append([k * t ** (k - 1) if k >= 1 else 0.0 for k in range(6)])
        rows.append([k * (k - 1) * t ** (k - 2) if k >= 2 else 0.0 for k in range(6)])
    rhs = [start[0], start[1], start[2], end[0], end[1], end[2]]
    return np.linalg.solve(np.array(rows), rhs)


def test_the_blend_starts_at_the_robot_and_joins_the_reference() -> None:
    inner = SineReference(amplitude=[0.3, 0.2], frequency=[0.5, 0.8], phase=[0.0, 1.0], offset=0.1)
    q0, v0, T = np.array([-0.2, 0.6]), np.array([0.0, 0.3]), 0.7
    blended = make_reference(
        "sine", 2, amplitude=[0.3, 0.2], frequency=[0.5, 0.8], phase=[0.0, 1.0], offset=0.1,
        start=(q0, v0), blend=T,
    )  # fmt: skip
    assert isinstance(blended, BlendedReference)
    q, v, a = (x.copy() for x in blended.sample(0.0))
    np.testing.assert_allclose(q, q0, atol=1e-15)
    np.testing.assert_allclose(v, v0, atol=1e-14)
    np.testing.assert_allclose(a, 0.0, atol=1e-13)
    # From T on: the reference itself, the same numbers.
    for t in (T, T + 0.1, 3.0):
        for x, y in zip(blended.sample(t), inner.sample(t), strict=True):
            np.testing.assert_array_equal(x, y)
    # During the blend: the reference plus the quintic from (q0 - q_r, v0 - v_r, -a_r) to 0.
    r0 = [x.copy() for x in inner.sample(0.0)]
    for j in range(2):
        start = np.array([q0[j] - r0[0][j], v0[j] - r0[1][j], -r0[2][j]])
        c = _quintic_through(T, start, np.zeros(3))
        for t in np.linspace(0.0, T, 9)[:-1]:
            r = [x.copy() for x in inner.sample(t)]
            b = [x.copy() for x in blended.sample(t)]
            powers = np.array([t**k for k in range(6)])
            d1 = np.array([k * t ** (k - 1) if k else 0.0 for k in range(6)])
            d2 = np.array([k * (k - 1) * t ** (k - 2) if k > 1 else 0.0 for k in range(6)])
            np.testing.assert_allclose(b[0][j], r[0][j] + c @ powers, atol=1e-12)
            np.testing.assert_allclose(b[1][j], r[1][j] + c @ d1, atol=1e-11)
            np.testing.assert_allclose(b[2][j], r[2][j] + c @ d2, atol=1e-10)
    # Continuous position, velocity and acceleration where it joins the reference.
    before = [x.copy() for x in blended.sample(T - 1e-9)]
    after = [x.copy() for x in blended.sample(T)]
    for x, y in zip(before, after, strict=True):
        np.testing.assert_allclose(x, y, atol=1e-7)
    # sample_many gives the same numbers as sample.
    grid = np.linspace(-0.1, 1.5, 41)
    many = blended.sample_many(grid)
    for i, t in enumerate(grid):
        for k, x in enumerate(blended.sample(float(t))):
            np.testing.assert_allclose(many[k][i], x, rtol=0, atol=1e-15)
    assert blended.describe()["blend"] == T and blended.describe()["kind"] == "sine"


def test_the_blend_works_without_sample_many() -> None:
    """A reference with only ``sample`` (waypoints) blends the same way."""
    inner = WaypointsReference([0.0, 1.0, 2.0], [[0.0, 0.0], [0.5, -0.5], [0.2, 0.1]])
    blended = blend_in(inner, [0.3, -0.1], duration=0.4)
    grid = np.linspace(0.0, 1.0, 11)
    many = blended.sample_many(grid)
    for i, t in enumerate(grid):
        np.testing.assert_allclose(many[0][i], blended.sample(float(t))[0], atol=1e-15)
    np.testing.assert_allclose(blended.sample(0.0)[0], [0.3, -0.1], atol=1e-15)


def test_no_blend_without_a_jump_or_when_off() -> None:
    inner = SineReference(amplitude=0.3, frequency=0.5, phase=np.pi / 2, nv=2)
    q0 = inner.sample(0.0)[0].copy()
    assert blend_in(inner, q0, 0.0) is inner  # starts at rest on it
    assert blend_in(inner, q0 + 0.1, 0.0, duration=0.0) is inner  # blend = 0: off
    assert make_reference("sine", 2, amplitude=0.3, frequency=0.5).describe().get("blend") is None
    assert isinstance(blend_in(inner, q0 + 0.1, 0.0), BlendedReference)
    assert isinstance(blend_in(inner, q0, 0.2), BlendedReference)  # a velocity jump


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": -1.0}, "blend: expected a finite time >= 0"),
        ({"duration": math.nan}, "blend: expected a finite time >= 0"),
        ({"q0": [0.0, 0.0, 0.0]}, "q0: expected a number or 2 numbers, got 3"),
    ],
)
def test_blend_rejects_bad_input(kwargs: dict, match: str) -> None:
    args = {"q0": [0.1, 0.0], "v0": 0.0, "duration": 0.5} | kwargs
    with pytest.raises(ParameterError, match=match):
        blend_in(make_reference("paper", 2), **args)
