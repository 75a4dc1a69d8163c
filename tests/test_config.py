"""Experiment configurations: validation naming the key, defaults, resolution, TOML round trip."""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomllib
from hypothesis import given, settings
from hypothesis import strategies as st

from stsmc_pin.config import Experiment, read_toml, to_toml
from stsmc_pin.errors import ConfigError, ParameterError
from stsmc_pin.reference import WaypointsReference
from stsmc_pin.robot import default_urdf_path

UR5 = {"robot": {"example": "ur5"}}


def _expect(data: dict[str, Any], prefix: str, *words: str) -> str:
    with pytest.raises(ConfigError) as info:
        Experiment.from_dict(data)
    message = str(info.value)
    assert message.startswith(prefix), message
    for word in words:
        assert word in message, message
    return message


# ------------------------------------------------------------ refusals


@pytest.mark.parametrize(
    ("data", "prefix", "words"),
    [
        ({"robots": {}}, "robots: unknown table", ("robot, plant, reference",)),
        ({"simulation": {"rat": 1000}}, "simulation.rat: unknown key", ("duration, rate",)),
        ({"reference": {"kind": "sine", "q1": 1.0}}, "reference.q1: unknown key", ("amplitude",)),
        ({"disturbance": {"kind": "none", "amplitude": 1.0}}, "disturbance.amplitude: unknown", ()),
        ({"controller": {"kind": "ct-pd", "beta": 1.0}}, "controller.beta: unknown key", ("kp",)),
        ({"controller": {"k1": {"rh": 1.0}}}, "controller.k1.rh: unknown key", ("rho, zeta",)),
        ({"plant": {"masses": 1.2}}, "plant.masses: unknown key", ("mass_scale",)),
    ],
)
def test_unknown_keys_are_refused_listing_the_valid_ones(
    data: dict[str, Any], prefix: str, words: tuple[str, ...]
) -> None:
    _expect(data, prefix, "valid", *words)


@pytest.mark.parametrize(
    ("data", "prefix"),
    [
        ({"simulation": {"rate": "fast"}}, "simulation.rate: expected a number"),
        ({"simulation": {"duration": True}}, "simulation.duration: expected a number"),
        ({"simulation": {"substeps": 1.5}}, "simulation.substeps: expected an integer"),
        ({"simulation": {"substeps": 0}}, "simulation.substeps: expected an integer >= 1"),
        ({"simulation": {"initial_q": "home"}}, "simulation.initial_q: expected a number or 2"),
        ({"robot": {"locked_joints": "joint1"}}, "robot.locked_joints: expected a list of strings"),
        ({"robot": "ur5"}, "robot: expected a table"),
        ({"reference": {"kind": 3}}, "reference.kind: expected a string"),
        ({"reference": {"kind": "spiral"}}, "reference.kind: 'spiral' unknown"),
        ({"controller": {"kind": "pid"}}, "controller.kind: 'pid' unknown"),
        ({"controller": {"discretization": "rk4"}}, "controller.discretization: 'rk4' unknown"),
        ({"controller": {"delay_compensation": 1}}, "controller.delay_compensation: expected true"),
        ({"controller": {"k1": 5.0}}, "controller.k1: expected a table"),
        ({"controller": {"alpha": 1.5}}, "controller.alpha"),
        ({"controller": {"k2": {"eps": -1.0}}}, "controller.k2.eps"),
        ({"plant": {"mass_scale": 0.0}}, "plant.mass_scale: expected a number > 0"),
        ({"plant": {"mass_scale": [1.0, -1.0]}}, "plant.mass_scale[1]: expected a number > 0"),
        ({"disturbance": {"kind": "sine", "frequency": -1.0}}, "disturbance.frequency"),
        ({"simulation": {"torque_limit": "max"}}, "simulation.torque_limit: 'max' unknown"),
        ({"simulation": {"torque_limit": -5.0}}, "simulation.torque_limit: expected a number > 0"),
        ({"faults": {"delay": -1}}, "faults.delay: expected an integer >= 0"),
        ({"faults": {"delay": 0.5}}, "faults.delay: expected an integer"),
        ({"faults": {"sigma_q": -1e-3}}, "faults.sigma_q: expected a number >= 0"),
        ({"faults": {"sigma_v": [0.1]}}, "faults.sigma_v: expected a number or 2"),
        ({"faults": {"noise_seed": -2}}, "faults.noise_seed: expected an integer >= 0"),
        ({"faults": {"jitter": 1}}, "faults.jitter: unknown key"),
    ],
)
def test_wrong_types_and_values_name_the_key(data: dict[str, Any], prefix: str) -> None:
    _expect(data, prefix)


def test_wrong_vector_length_names_the_key_and_the_lengths() -> None:
    message = _expect(
        {**UR5, "reference": {"kind": "sine", "amplitude": [0.1, 0.2, 0.3]}},
        "reference.amplitude",
    )
    assert message == "reference.amplitude: expected a number or 6 numbers, got 3"
    _expect({**UR5, "controller": {"beta": [1.0, 2.0]}}, "controller.beta: expected a number or 6")
    _expect({"simulation": {"initial_v": [0.0]}}, "simulation.initial_v: expected a number or 2")


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "+nan"])
@pytest.mark.parametrize("key", ["rate", "duration"])
def test_non_finite_numbers_are_refused(tmp_path: Path, key: str, text: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(f"[simulation]\n{key} = {text}\n")
    with pytest.raises(ConfigError, match=f"^simulation.{key}: expected a finite number"):
        Experiment.from_toml(path)


def test_non_finite_in_a_vector_names_the_element(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[simulation]\ninitial_q = [0.0, nan]\n")
    with pytest.raises(ConfigError, match=r"^simulation.initial_q\[1\]: expected a finite"):
        Experiment.from_toml(path)


@pytest.mark.parametrize("key", ["rate", "duration"])
@pytest.mark.parametrize("value", [0, 0.0, -1.0])
def test_zero_or_negative_rate_and_duration_are_refused(key: str, value: float) -> None:
    _expect({"simulation": {key: value}}, f"simulation.{key}: expected a number > 0")


def test_duration_shorter_than_a_period_is_refused() -> None:
    _expect({"simulation": {"duration": 1e-4, "rate": 1000.0}}, "simulation.duration", "period")


def test_robot_errors_name_the_key(tmp_path: Path) -> None:
    _expect({"robot": {"urdf": "a.urdf", "example": "ur5"}}, "robot.urdf, robot.example")
    _expect({"robot": {"urdf": str(tmp_path / "missing.urdf")}}, "robot.urdf:", "no such file")
    _expect({"robot": {"example": "r2d2"}}, "robot.example:", "ur5")
    _expect({"robot": {"example": "ur5", "locked_joints": ["elbow"]}}, "robot.locked_joints")
    _expect({"robot": {"example": "panda"}}, "robot.example:", "mimic")
    _expect({"robot": {"gravity": -9.8}}, "robot.gravity: expected a number >= 0")


def test_a_trajectory_leaving_the_joint_limits_is_refused() -> None:
    # The 2-link arm's joints are limited to [-pi, pi].
    message = _expect(
        {"reference": {"kind": "sine", "amplitude": [0.5, 4.0]}}, "reference: joint 'joint2'"
    )
    assert "outside its limits" in message and "at t = " in message
    _expect({"simulation": {"initial_q": [0.0, 3.5]}}, "simulation.initial_q: joint 'joint2'")
    # A spline between waypoints inside the limits may overshoot them: caught too.
    _expect(
        {
            "reference": {
                "kind": "waypoints",
                "times": [0.0, 0.1, 0.2, 3.0],
                "positions": [[0.0, 0.0], [3.1, 0.0], [-3.1, 0.0], [0.0, 0.0]],
            }
        },
        "reference: joint 'joint1'",
    )


def test_paper_trajectory_needs_two_joints() -> None:
    _expect({**UR5, "reference": {"kind": "paper"}}, "reference.kind: 'paper'", "6")


def test_waypoint_errors_name_the_key() -> None:
    base = {"kind": "waypoints", "times": [0.0, 1.0], "positions": [[0.0, 0.0], [0.1, 0.1]]}
    _expect(
        {"reference": {"kind": "waypoints", "positions": base["positions"]}},
        "reference.times: required",
    )
    _expect(
        {"reference": {**base, "times": [0.0, 0.0]}},
        "reference.times: must be strictly increasing",
    )
    _expect(
        {"reference": {**base, "times": [0.0]}}, "reference.times: expected a list of at least 2"
    )
    _expect(
        {"reference": {**base, "positions": [[0.0, 0.0]]}}, "reference.positions: expected 2 rows"
    )
    _expect(
        {"reference": {**base, "positions": [[0.0, 0.0], [0.1, 0.1, 0.1]]}},
        "reference.positions[1]: expected a number or 2 numbers, got 3",
    )
    _expect({"reference": {**base, "bc_type": "periodic"}}, "reference.bc_type: 'periodic'")


def test_invalid_toml_and_missing_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[simulation\nrate = 1\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        Experiment.from_toml(bad)
    with pytest.raises(ConfigError, match="no such configuration file"):
        Experiment.from_toml(tmp_path / "none.toml")


# ------------------------------------------------------------- defaults


def test_empty_config_is_the_papers_case() -> None:
    cfg = Experiment.from_dict({}).config
    assert cfg["reference"] == {"kind": "paper", "blend": 0.0}  # keeps its own start
    assert cfg["disturbance"]["kind"] == "paper"
    assert cfg["simulation"]["initial_q"] == [0.0, 0.0]
    assert cfg["simulation"]["duration"] == 5.0
    assert cfg["robot"]["gravity"] == 9.8
    assert cfg["controller"]["kind"] == "bf-sta" and cfg["controller"]["preset"] == "paper"
    # The plant integrated to a tolerance by default, not with fixed steps.
    assert cfg["simulation"]["plant_tolerance"] == 1e-9 and "substeps" not in cfg["simulation"]


def test_other_robots_default_to_a_sine_about_home_inside_the_limits(panda: Any) -> None:
    exp = Experiment.from_dict(
        {
            "robot": {
                "example": "panda",
                "locked_joints": ["panda_finger_joint1", "panda_finger_joint2"],
            }
        }
    )
    cfg = exp.config
    home = panda.home()
    assert cfg["reference"]["kind"] == "sine"
    np.testing.assert_allclose(cfg["reference"]["offset"], home)
    np.testing.assert_allclose(cfg["simulation"]["initial_q"], home)
    assert np.all(home > panda.lower_position_limit) and np.all(home < panda.upper_position_limit)
    assert cfg["disturbance"] == {"kind": "none"}
    q_ref, _, _ = exp.reference.sample(0.0)
    np.testing.assert_allclose(q_ref, home)  # starts on the trajectory


def test_scalars_apply_to_every_joint_and_per_joint_lists_are_kept() -> None:
    exp = Experiment.from_dict(
        {**UR5, "reference": {"amplitude": 0.2, "frequency": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]}}
    )
    assert exp.config["reference"]["amplitude"] == [0.2] * 6
    assert exp.config["reference"]["frequency"] == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]


def test_controller_overrides_reach_the_controller() -> None:
    exp = Experiment.from_dict({"controller": {"beta": 12.0, "k1": {"b": 300.0}, "t1": 0.3}})
    params = exp.controller.params  # type: ignore[attr-defined]
    assert params.surface.beta == 12.0
    assert params.gains.k1.b == 300.0 and params.gains.k1.rho == 7000.0  # merged onto the preset
    assert params.gains.t1 == 0.3
    assert exp.config["controller"]["k1"]["b"] == 300.0


def test_ct_pd_takes_no_discretization() -> None:
    _expect(
        {"controller": {"kind": "ct-pd", "discretization": "implicit"}}, "controller.discretization"
    )
    cfg = Experiment.from_dict({"controller": {"kind": "ct-pd", "kp": 100.0}}).config["controller"]
    assert "discretization" not in cfg and cfg["kp"] == 100.0


def test_relative_paths_resolve_from_the_config_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sub = tmp_path / "cfg"
    sub.mkdir()
    shutil.copy(default_urdf_path(), sub / "arm.urdf")
    (sub / "run.toml").write_text('[robot]\nurdf = "arm.urdf"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    exp = Experiment.from_toml(Path("..") / "cfg" / "run.toml")
    assert Path(exp.config["robot"]["urdf"]) == (sub / "arm.urdf").resolve()
    assert exp.robot.urdf_path == (sub / "arm.urdf").resolve()


# ------------------------------------------------------- resolved output


def test_resolved_config_loads_back_to_the_same_run(tmp_path: Path) -> None:
    data = {
        **UR5,
        "plant": {"mass_scale": 1.2},
        "reference": {"kind": "quintic", "t1": 0.1},
        "controller": {"discretization": "implicit-dc", "k2": {"b": 80.0}},
        "disturbance": {"kind": "sine", "amplitude": 0.5},
        "simulation": {"duration": 0.2, "substeps": 1, "torque_limit": "urdf"},
    }
    first = Experiment.from_dict(data)
    path = tmp_path / "config.toml"
    path.write_text(first.to_toml())
    second = Experiment.from_toml(path)
    assert second.config == first.config
    assert read_toml(path) == first.config
    a, b = first.run(progress=False), second.run(progress=False)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert a.meta["config"] == first.config


def test_with_changes_swaps_a_table() -> None:
    exp = Experiment.from_dict({"simulation": {"duration": 0.1}})
    other = exp.with_changes({"controller": {"kind": "ct-pd"}})
    assert other.config["controller"]["kind"] == "ct-pd"
    assert other.config["simulation"] == exp.config["simulation"]
    assert type(other.controller).__name__ == "ComputedTorquePD"


_plain = st.recursive(
    st.one_of(
        st.booleans(),
        st.integers(-(2**62), 2**62),
        st.floats(allow_nan=False, allow_infinity=False),
        st.text(max_size=8),
    ),
    lambda inner: st.lists(inner, max_size=4),
    max_leaves=8,
)
_tables = st.dictionaries(
    st.text(min_size=1, max_size=6),
    st.dictionaries(st.text(min_size=1, max_size=6), _plain, max_size=4),
    max_size=3,
)


@settings(max_examples=150, deadline=None)
@given(_tables)
def test_toml_writer_round_trips(config: dict[str, dict[str, Any]]) -> None:
    assert tomllib.loads(to_toml(config)) == config


def test_toml_writer_refuses_non_finite_numbers() -> None:
    with pytest.raises(ConfigError, match=r"^t\.x: cannot write the non-finite"):
        to_toml({"t": {"x": [1.0, math.nan]}})


# ----------------------------------------------------- waypoints reference


def _waypoints(bc_type: str) -> WaypointsReference:
    return WaypointsReference(
        [0.5, 1.0, 2.0, 2.5], [[0.0, 1.0], [0.4, 0.8], [-0.2, 1.1], [0.1, 1.0]], bc_type=bc_type
    )


@pytest.mark.parametrize("bc_type", ["clamped", "natural"])
def test_waypoints_pass_through_the_points_with_consistent_derivatives(bc_type: str) -> None:
    ref = _waypoints(bc_type)
    for t, p in zip(ref.times, ref.positions, strict=True):
        np.testing.assert_allclose(ref.sample(float(t))[0], p, atol=1e-12)
    h = 1e-6
    for t in (0.7, 1.3, 1.99, 2.2):
        q_ref, v_ref, a_ref = (x.copy() for x in ref.sample(t))
        q_p, v_p, _ = (x.copy() for x in ref.sample(t + h))
        q_m, v_m, _ = (x.copy() for x in ref.sample(t - h))
        np.testing.assert_allclose(v_ref, (q_p - q_m) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(a_ref, (v_p - v_m) / (2 * h), atol=1e-4)


def test_waypoint_end_conditions_and_holds() -> None:
    clamped, natural = _waypoints("clamped"), _waypoints("natural")
    eps = 1e-9
    for t in (0.5 + eps, 2.5 - eps):
        np.testing.assert_allclose(clamped.sample(t)[1], 0.0, atol=1e-6)  # zero end velocity
        np.testing.assert_allclose(natural.sample(t)[2], 0.0, atol=1e-6)  # zero end acceleration
    # Before the first time and after the last, the end waypoints are held at rest.
    for ref in (clamped, natural):
        for t, row in ((0.0, 0), (3.0, -1)):
            q_ref, v_ref, a_ref = ref.sample(t)
            np.testing.assert_array_equal(q_ref, ref.positions[row])
            assert not v_ref.any() and not a_ref.any()


def test_waypoints_reference_refuses_bad_input() -> None:
    with pytest.raises(ParameterError, match="times"):
        WaypointsReference([1.0, 0.5], [[0.0], [1.0]])
    with pytest.raises(ParameterError, match="positions"):
        WaypointsReference([0.0, 1.0], [[0.0], [1.0], [2.0]])
    with pytest.raises(ParameterError, match="bc_type"):
        WaypointsReference([0.0, 1.0], [[0.0], [1.0]], bc_type="periodic")
