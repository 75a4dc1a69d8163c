"""The packaged 2-link arm against the closed form of controller.md section 1.

The closed form is written here from the spec, not from Pinocchio, so a wrong
joint axis, gravity sign, mass placement or Coriolis factorization fails.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel, default_urdf_path
from stsmc_pin.two_link import (
    PAPER_GRAVITY,
    two_link_urdf,
    two_link_urdf_string,
    write_two_link_urdf,
)

N_STATES = 200
TOL = 1e-9
POINT_INERTIA = 1e-12  # [kg m^2], the generator's tip inertias (three axes)


def closed_form(
    q: np.ndarray,
    v: np.ndarray,
    m1: float = 10.0,
    m2: float = 1.0,
    r1: float = 1.0,
    r2: float = 1.0,
    g: float = 9.8,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M [kg m^2], Christoffel C [kg m^2/s] and G [N m] of the point-mass planar arm."""
    a22 = m2 * r2**2
    a12 = a22 + m2 * r1 * r2 * np.cos(q[1])
    a11 = (m1 + m2) * r1**2 + 2.0 * a12 - a22
    M = np.array([[a11, a12], [a12, a22]])
    h = m2 * r1 * r2 * np.sin(q[1])
    C = np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])
    g2 = m2 * r2 * g * np.cos(q[0] + q[1])
    g1 = (m1 + m2) * r1 * g * np.cos(q[0]) + g2
    return M, C, np.array([g1, g2])


def random_states(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``n`` random (q [rad], v [rad/s], tau [N m]) triples covering the joint range."""
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5.0, 5.0, 2), rng.uniform(-200, 200, 2))
        for _ in range(n)
    ]


def assert_matches_closed_form(
    robot: RobotModel,
    states: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    rtol: float = 0.0,
    **params: float,
) -> None:
    """M, C, G, C v + G, ABA and RNEA equal the closed form (``atol`` 1e-9, plus ``rtol``)."""
    for q, v, tau in states:
        M, C, G = closed_form(q, v, **params)
        np.testing.assert_allclose(robot.mass_matrix(q), M, rtol=0, atol=TOL)
        np.testing.assert_allclose(robot.coriolis(q, v), C, rtol=0, atol=TOL)
        np.testing.assert_allclose(robot.gravity(q), G, rtol=0, atol=TOL)
        np.testing.assert_allclose(robot.nle(q, v), C @ v + G, rtol=0, atol=TOL)
        a = np.linalg.solve(M, tau - C @ v - G)
        # The 1e-12 point inertias perturb ABA by ~1e-12 relative, times cond(M).
        np.testing.assert_allclose(robot.aba(q, v, tau), a, rtol=rtol, atol=TOL)
        # The URDF's point inertias add at most sum(I |a|) to each torque.
        bound = TOL + 2 * POINT_INERTIA * np.abs(a).sum()
        np.testing.assert_allclose(robot.rnea(q, v, a), tau, rtol=0, atol=bound)


def test_default_matches_closed_form_at_random_states(two_link: RobotModel) -> None:
    assert two_link.joint_names == ["joint1", "joint2"]
    assert two_link.model.gravity.linear[2] == -PAPER_GRAVITY
    assert_matches_closed_form(two_link, random_states(N_STATES, seed=1))


def test_closed_form_sign_checks(two_link: RobotModel) -> None:
    """Hand-checkable states: arm horizontal (full gravity torque) and arm up (none)."""
    np.testing.assert_allclose(two_link.gravity(np.zeros(2)), [11 * 9.8 + 9.8, 9.8], atol=TOL)
    np.testing.assert_allclose(two_link.gravity(np.array([np.pi / 2, 0.0])), [0, 0], atol=TOL)
    # Elbow straight: M = [[m1 r1^2 + m2 (r1 + r2)^2, m2 r2 (r1 + r2)], [., m2 r2^2]].
    np.testing.assert_allclose(two_link.mass_matrix(np.zeros(2)), [[14, 2], [2, 1]], atol=TOL)


def test_limits_from_urdf(two_link: RobotModel) -> None:
    np.testing.assert_array_equal(two_link.lower_position_limit, [-np.pi, -np.pi])
    np.testing.assert_array_equal(two_link.upper_position_limit, [np.pi, np.pi])
    np.testing.assert_array_equal(two_link.effort_limit, [1000.0, 1000.0])
    np.testing.assert_array_equal(two_link.velocity_limit, [50.0, 50.0])
    np.testing.assert_array_equal(two_link.home(), [0.0, 0.0])


def test_shipped_urdf_equals_generator_output() -> None:
    shipped = default_urdf_path().read_bytes()
    assert shipped == two_link_urdf_string().encode("utf-8")


def test_top_level_urdf_folder_is_the_packaged_one() -> None:
    top = Path(__file__).resolve().parents[1] / "urdf" / "two_link.urdf"
    assert top.read_bytes() == default_urdf_path().read_bytes()


@pytest.mark.parametrize(
    "params",
    [
        {"m1": 2.5, "m2": 0.7, "r1": 0.4, "r2": 0.9},
        {"m1": 1.0, "m2": 30.0, "r1": 2.0, "r2": 0.25},
    ],
)
def test_generator_with_other_parameters_matches_closed_form(
    tmp_path: Path, params: dict[str, float]
) -> None:
    path = write_two_link_urdf(tmp_path / "arm.urdf", **params)
    assert path.read_text(encoding="utf-8") == two_link_urdf_string(**params)
    robot = RobotModel.from_urdf(path, gravity=PAPER_GRAVITY)
    states = random_states(40, seed=2)
    assert_matches_closed_form(robot, states, rtol=1e-9, **params, g=PAPER_GRAVITY)


def test_generator_has_visual_geometry(two_link: RobotModel) -> None:
    """A pivot sphere, then per link a rod (cylinder) and a tip mass (sphere)."""
    geom = two_link.visual_model()
    shapes = [
        (g.parentJoint, type(g.geometry).__name__, float(g.placement.translation[0]))
        for g in geom.geometryObjects
    ]
    assert sorted(shapes) == [
        (0, "Sphere", 0.0),
        (1, "Cylinder", 0.5),
        (1, "Sphere", 1.0),
        (2, "Cylinder", 0.5),
        (2, "Sphere", 1.0),
    ]


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("m1", 0.0),
        ("m2", -1.0),
        ("r1", float("nan")),
        ("r2", float("inf")),
        ("effort_limit", 0.0),
        ("velocity_limit", -5.0),
    ],
)
def test_generator_rejects_bad_parameters(name: str, value: float) -> None:
    with pytest.raises(ParameterError, match=name):
        two_link_urdf(**{name: value})
