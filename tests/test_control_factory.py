"""make_controller, presets, parameter records and the computed-torque baseline."""

from __future__ import annotations

import numpy as np
import pytest

from stsmc_pin.control import (
    CONTROLLER_KINDS,
    DEFAULT_DISCRETIZATION,
    BfStaController,
    BfStaParams,
    ComputedTorquePD,
    CtPdParams,
    FixedGainSta,
    FixedStaParams,
    GainScheduleParams,
    build_controller,
    controller_params,
    make_controller,
    preset_params,
)
from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel


def test_kinds_build_their_controllers(two_link: RobotModel) -> None:
    assert isinstance(make_controller("bf-sta", two_link, 1e-3), BfStaController)
    assert isinstance(make_controller("fixed-sta", two_link, 1e-3), FixedGainSta)
    assert isinstance(make_controller("ct-pd", two_link, 1e-3), ComputedTorquePD)
    ctrl = make_controller("bf-sta", two_link, 2e-3)
    assert ctrl.dt == 2e-3 and ctrl.robot is two_link
    assert ctrl.discretization == DEFAULT_DISCRETIZATION  # type: ignore[attr-defined]


def test_paper_presets() -> None:
    p = preset_params("bf-sta", "paper", 2)
    assert isinstance(p, BfStaParams)
    assert p.surface.beta == (17.0, 20.0) and p.surface.alpha == 0.9
    assert p.gains.k1 == GainScheduleParams(rho=7000.0, zeta=1.0, b=600.0, eps=0.1)
    assert p.gains.k2 == GainScheduleParams(rho=500.0, zeta=5.0, b=100.0, eps=0.1)
    assert (p.gains.t1, p.gains.mode, p.gains.delta) == (0.5, "latch", 0.01)
    p2 = preset_params("bf-sta", "paper-set2-joint2", 2)
    assert p2.gains.k1 == GainScheduleParams(
        rho=(7000.0, 1.0), zeta=(1.0, 1.0), b=(600.0, 50.0), eps=0.1
    )
    assert p2.gains.k2 == GainScheduleParams(
        rho=(500.0, 1.0), zeta=(5.0, 1.0), b=(100.0, 50.0), eps=0.1
    )
    f = preset_params("fixed-sta", "paper-set2-joint2", 3)
    assert (f.gains.k1, f.gains.k2) == ((600.0, 50.0, 50.0), (100.0, 50.0, 50.0))  # type: ignore[union-attr]
    assert preset_params("bf-sta", "paper", 1).surface.beta == 17.0


def test_overrides_replace_preset_values(two_link: RobotModel) -> None:
    p = controller_params(
        "bf-sta",
        2,
        discretization="implicit-dc",
        k1={"rho": 100.0},
        mode="event",
        beta=[5.0, 6.0],
        delay_compensation=True,
    )
    assert isinstance(p, BfStaParams)
    assert p.gains.k1 == GainScheduleParams(rho=100.0, zeta=1.0, b=600.0, eps=0.1)
    assert p.gains.mode == "event" and p.discretization == "implicit-dc"
    assert p.surface.beta == (5.0, 6.0) and p.delay_compensation
    ns = controller_params("fixed-sta", 2, surface="nonsingular", gamma=1.2, k1=3.0)
    assert ns.surface.to_dict() == {  # type: ignore[union-attr]
        "surface": "nonsingular",
        "beta": [17.0, 20.0],
        "gamma": 1.2,
        "de_min": 1e-3,
    }
    assert controller_params("ct-pd", 2, kp=9.0) == CtPdParams(kp=9.0, kd=40.0)


def test_records_round_trip_through_dicts(two_link: RobotModel) -> None:
    for kind, cls in (
        ("bf-sta", BfStaParams),
        ("fixed-sta", FixedStaParams),
        ("ct-pd", CtPdParams),
    ):
        p = controller_params(kind, 2, preset="paper-set2-joint2")
        assert cls.from_dict(p.to_dict()) == p  # type: ignore[attr-defined]
        assert type(build_controller(two_link, 1e-3, p)) is type(
            make_controller(kind, two_link, 1e-3)
        )


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda r: make_controller("pid", r, 1e-3), r"^kind: .*bf-sta, fixed-sta, ct-pd"),
        (lambda r: make_controller("bf-sta", r, 1e-3, preset="x"), r"^preset: .*paper-set2-joint2"),
        (lambda r: make_controller("bf-sta", r, 0.0), r"^dt:"),
        (lambda r: make_controller("bf-sta", r, float("nan")), r"^dt:"),
        (
            lambda r: make_controller("bf-sta", r, 1e-3, discretization="rk4"),
            r"^discretization: .*implicit-dc",
        ),
        (
            lambda r: make_controller("ct-pd", r, 1e-3, discretization="implicit"),
            r"^discretization:",
        ),
        (lambda r: make_controller("bf-sta", r, 1e-3, kp=1.0), r"unknown parameter.*kp.*accepted"),
        (
            lambda r: make_controller("bf-sta", r, 1e-3, beta=[1.0, 2.0, 3.0]),
            r"^beta: .*2 numbers, got 3",
        ),
        (lambda r: make_controller("bf-sta", r, 1e-3, k1={"rho": -1.0}), r"^rho:"),
        (lambda r: make_controller("bf-sta", r, 1e-3, k1=5.0), r"^k1:"),
        (lambda r: make_controller("bf-sta", r, 1e-3, mode="late"), r"^mode: .*latch, time, event"),
        (
            lambda r: make_controller("bf-sta", r, 1e-3, delay_compensation=1),
            r"^delay_compensation:",
        ),
        (lambda r: make_controller("fixed-sta", r, 1e-3, k2=0.0), r"^k2:"),
        (lambda r: make_controller("fixed-sta", r, 1e-3, w0=[0.0, 1.0, 2.0]), r"^w0:"),
        (
            lambda r: make_controller("ct-pd", r, 1e-3, kd=[1.0, -1.0]),
            r"^kd\[1\]: expected a number > 0",
        ),
        (lambda r: make_controller("bf-sta", r, 1e-3, gamma=1.5), r"gamma, de_min"),
    ],
)
def test_bad_arguments_raise_parameter_errors(two_link: RobotModel, call, pattern: str) -> None:
    with pytest.raises(ParameterError, match=pattern):
        call(two_link)


def test_kinds_constant_matches_factory() -> None:
    assert CONTROLLER_KINDS == ("bf-sta", "fixed-sta", "ct-pd")


def test_computed_torque_pd_gives_the_pd_error_dynamics(ur5: RobotModel) -> None:
    ctrl = make_controller("ct-pd", ur5, 1e-3, kp=[100.0] * 6, kd=20.0)
    rng = np.random.default_rng(3)
    q, v, q_ref, v_ref, a_ref = rng.normal(size=(5, 6))
    tau = ctrl.step(0.0, q, v, q_ref, v_ref, a_ref)
    a = ur5.aba(q, v, tau)
    np.testing.assert_allclose(
        a, a_ref - 20.0 * (v - v_ref) - 100.0 * (q - q_ref), rtol=1e-9, atol=1e-9
    )
    assert not np.any(ctrl.signals.s) and not np.any(ctrl.signals.k1)
