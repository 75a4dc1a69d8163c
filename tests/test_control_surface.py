"""Sliding surfaces: values, commanded acceleration, guards, parameters."""

from __future__ import annotations

import numpy as np
import pytest

from stsmc_pin.control import (
    NonsingularSurface,
    NonsingularSurfaceParams,
    TerminalSurface,
    TerminalSurfaceParams,
    make_surface,
    surface_params_from_dict,
)
from stsmc_pin.errors import ParameterError


def test_terminal_surface_value_and_command() -> None:
    surf = TerminalSurface(TerminalSurfaceParams(beta=[2.0, 3.0, 4.0], alpha=0.5), 3)
    e, de = np.array([-4.0, 0.0, 9.0]), np.array([1.0, 2.0, -1.0])
    surf.update(e, de)
    np.testing.assert_allclose(surf.s, [1.0 - 2.0 * 2.0, 2.0, -1.0 + 4.0 * 3.0])
    # a = a_ref - beta alpha |e|^(alpha - 1) de + u, with |e| floored at e_min = 1e-6.
    a = surf.command(np.ones(3), np.full(3, 10.0), np.zeros(3))
    expected = 11.0 - np.array(
        [2.0 * 0.5 / 2.0 * 1.0, 3.0 * 0.5 / 1e-3 * 2.0, 4.0 * 0.5 / 3.0 * -1.0]
    )
    np.testing.assert_allclose(a, expected)


def test_linear_surface_when_alpha_is_one() -> None:
    surf = make_surface(TerminalSurfaceParams(beta=5.0, alpha=1.0), 2)
    surf.update(np.array([-0.1, 0.0]), np.array([0.3, -0.2]))
    np.testing.assert_allclose(surf.s, [0.3 - 0.5, -0.2])
    np.testing.assert_allclose(surf.command(np.zeros(2), np.zeros(2), np.zeros(2)), [-1.5, 1.0])


def test_nonsingular_surface_value_and_input_gain() -> None:
    params = NonsingularSurfaceParams(beta=2.0, gamma=1.5, de_min=1e-2)
    surf = make_surface(params, 3)
    assert isinstance(surf, NonsingularSurface)
    e, de = np.array([0.1, -0.2, 0.3]), np.array([4.0, -1e-4, 0.0])
    surf.update(e, de)
    np.testing.assert_allclose(surf.s, e + np.sign(de) * np.abs(de) ** 1.5 / 2.0)
    u = np.array([1.0, 1.0, 1.0])
    a = surf.command(np.zeros(3), u, np.zeros(3))
    gain = 2.0 / 1.5 * np.maximum(np.abs(de), 1e-2) ** (1 - 1.5)
    np.testing.assert_allclose(a, -2.0 / 1.5 * np.sign(de) * np.abs(de) ** 0.5 + gain * u)
    # ds/dt = de + (gamma / beta) |de|^(gamma - 1) a (a_ref = 0): u where |de| >= de_min.
    ds_dt = de + 1.5 / 2.0 * np.abs(de) ** 0.5 * a
    assert ds_dt[0] == pytest.approx(u[0], rel=1e-12)
    assert 0 < ds_dt[1] < u[1]  # reduced rate of the same sign below de_min
    assert ds_dt[2] == 0.0


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: TerminalSurfaceParams(beta=0.0), "beta"),
        (lambda: TerminalSurfaceParams(beta=[1.0, -1.0]), "beta"),
        (lambda: TerminalSurfaceParams(beta=1.0, alpha=0.0), "alpha"),
        (lambda: TerminalSurfaceParams(beta=1.0, alpha=1.1), "alpha"),
        (lambda: TerminalSurfaceParams(beta=1.0, e_min=0.0), "e_min"),
        (lambda: TerminalSurfaceParams(beta=float("inf")), "beta"),
        (lambda: TerminalSurfaceParams(beta=True), "beta"),
        (lambda: NonsingularSurfaceParams(beta=1.0, gamma=2.0), "gamma"),
        (lambda: NonsingularSurfaceParams(beta=1.0, gamma=1.0), "gamma"),
        (lambda: NonsingularSurfaceParams(beta=1.0, de_min=-1.0), "de_min"),
        (lambda: surface_params_from_dict({"surface": "flat", "beta": 1.0}), "surface"),
        (lambda: make_surface(TerminalSurfaceParams(beta=[1.0, 2.0, 3.0]), 2), "beta"),
    ],
)
def test_bad_surface_parameters_name_the_parameter(make, name: str) -> None:
    with pytest.raises(ParameterError, match=rf"^{name}(\[\d+\])*:"):
        make()


def test_surface_params_round_trip() -> None:
    for params in (
        TerminalSurfaceParams(beta=[17.0, 20.0], alpha=0.9),
        NonsingularSurfaceParams(beta=3.0, gamma=1.4, de_min=[1e-3, 2e-3]),
    ):
        assert surface_params_from_dict(params.to_dict()) == params
    with pytest.raises(ParameterError, match="unknown parameter.*gamma"):
        surface_params_from_dict({"surface": "terminal", "beta": 1.0, "gamma": 1.5})
