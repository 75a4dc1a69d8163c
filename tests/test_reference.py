"""References: analytic derivatives agree with finite differences, inputs are checked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stsmc_pin.errors import ParameterError
from stsmc_pin.reference import (
    PaperReference,
    QuinticReference,
    SineReference,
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
        q_d, v_d, a_d = ref.sample(t)
        pi = math.pi
        np.testing.assert_allclose(q_d, [math.sin(pi * t), math.cos(pi * t)], atol=1e-15)
        np.testing.assert_allclose(v_d, [pi * math.cos(pi * t), -pi * math.sin(pi * t)], atol=1e-14)
        np.testing.assert_allclose(a_d, -(pi**2) * q_d, atol=1e-13)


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
        _, v_d, a_d = ref.sample(float(t))
        np.testing.assert_allclose(v_d, dq, atol=1e-6)
        np.testing.assert_allclose(a_d, dv, atol=1e-6)


def test_quintic_endpoints_and_rest() -> None:
    ref = QuinticReference(q0=[0.0, 1.0], q1=[1.0, -2.0], t0=0.5, t1=2.0)
    for t, q in ((0.0, [0.0, 1.0]), (0.5, [0.0, 1.0]), (2.0, [1.0, -2.0]), (3.0, [1.0, -2.0])):
        q_d, v_d, a_d = ref.sample(t)
        np.testing.assert_allclose(q_d, q, atol=1e-14)
        np.testing.assert_allclose(v_d, 0.0, atol=1e-14)
        np.testing.assert_allclose(a_d, 0.0, atol=1e-14)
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
