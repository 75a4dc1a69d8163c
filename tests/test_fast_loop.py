"""The package's closed loop computes what the plain reference loop computes.

``benchmarks/reference_loop.py`` is the straightforward loop the benchmarks
measure the package against (written for clarity: allocating numpy, one
classic RK4 step per sample, ``pin.aba`` per stage). The package's simulator
is written for speed (stacked state, preallocated stage buffers, compiled
stage arithmetic): these tests prove the speed-ups change nothing, to 1e-12
on a short run, with the same controller and the same plant, and check every
plant integrator the package runs (fixed RK4 steps, Dormand-Prince 5(4) and
Bogacki-Shampine 3(2) adapted to a tolerance) against the plain loop's RK4,
divergence handling included.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from stsmc_pin import RobotModel
from stsmc_pin.control import make_controller
from stsmc_pin.disturbance import make_disturbance
from stsmc_pin.integrators import BOGACKI_SHAMPINE_32, AdaptiveRK, FixedStepRK, RungeKutta
from stsmc_pin.reference import SineReference, make_reference
from stsmc_pin.result import Result
from stsmc_pin.simulate import simulate

# The module, not the function stsmc_pin.simulate that the package exports.
simulate_module = importlib.import_module("stsmc_pin.simulate")

TOL = 1e-12
DT = 1e-3
DURATION = 0.2
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _load_reference_loop() -> ModuleType:
    """benchmarks/reference_loop.py, imported by path (benchmarks/ is not a package)."""
    spec = importlib.util.spec_from_file_location(
        "reference_loop", BENCHMARKS / "reference_loop.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


ref = _load_reference_loop()


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    return RobotModel.from_example("ur5")


def _sine(robot: RobotModel) -> SineReference:
    return SineReference(0.3, 0.5, phase=np.linspace(0.0, np.pi / 2, robot.nv), offset=robot.home())


def _plain_sine(robot: RobotModel) -> Any:
    """The same sine as :func:`_sine`, written plainly (allocating, no shared buffers)."""
    phase = np.linspace(0.0, np.pi / 2, robot.nv)
    home, omega = robot.home(), 2.0 * np.pi * 0.5

    def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = omega * t + phase
        return (
            home + 0.3 * np.sin(arg),
            0.3 * omega * np.cos(arg),
            -0.3 * omega**2 * np.sin(arg),
        )

    return reference


def _assert_same_run(result: Result, run: Any) -> None:
    n = run.q.shape[0]
    assert result.completed
    assert result.t.shape[0] == n + 1  # the package also logs the final sample
    np.testing.assert_allclose(result.t[:n], run.t, rtol=0, atol=TOL)
    np.testing.assert_allclose(result.q[:n], run.q, rtol=0, atol=TOL)
    np.testing.assert_allclose(result.v[:n], run.v, rtol=0, atol=TOL)
    np.testing.assert_allclose(result.tau[:n], run.tau, rtol=1e-9, atol=TOL)


def test_ct_pd_package_loop_equals_reference_loop(ur5: RobotModel) -> None:
    """Package simulator + package CT-PD vs plain loop + plain CT-PD, perturbed plant."""
    plant = ur5.perturbed(1.2)
    q0 = ur5.home() + 0.05
    v0 = np.zeros(ur5.nv)
    controller = make_controller("ct-pd", ur5, DT, kp=100.0, kd=20.0)
    result = simulate(
        controller, _sine(ur5), duration=DURATION, plant=plant, q0=q0, v0=v0, progress=False
    )
    run = ref.reference_closed_loop(
        plant, ref.ReferenceComputedTorque(ur5, 100.0, 20.0), _plain_sine(ur5), q0, v0, DT, DURATION
    )
    # The run moves: a loop that did nothing would not match a moving reference.
    assert np.max(np.abs(run.q[-1] - run.q[0])) > 1e-2
    _assert_same_run(result, run)


def test_bf_sta_package_loop_equals_reference_loop(ur5: RobotModel) -> None:
    """The same package BF-STA controller driven by both loops gives the same run."""
    plant = ur5.perturbed(0.9)
    q0 = ur5.home() + 0.05
    v0 = np.zeros(ur5.nv)
    result = simulate(
        make_controller("bf-sta", ur5, DT),
        _sine(ur5),
        duration=DURATION,
        plant=plant,
        q0=q0,
        v0=v0,
        # The unlimited start exceeds the UR5's velocity limits (the run would stop
        # there as limit_exceeded); the reference loop does not check them.
        check_limits=False,
        progress=False,
    )
    run = ref.reference_closed_loop(
        plant, make_controller("bf-sta", ur5, DT), _plain_sine(ur5), q0, v0, DT, DURATION
    )
    _assert_same_run(result, run)


def _integrated(
    integrator: RungeKutta | None, plant: RobotModel, disturbance: Any = None
) -> Result:
    """The paper's arm under CT-PD with ``integrator``, from ``q0 = [0.3, -0.2]``, ``v0 = [0, 0.5]``."""
    robot = RobotModel.default()
    return simulate(
        make_controller("ct-pd", robot, DT, kp=100.0, kd=20.0),
        _sine(robot),
        duration=DURATION,
        plant=plant,
        disturbance=disturbance,
        integrator=integrator,
        q0=[0.3, -0.2],
        v0=[0.0, 0.5],
        progress=False,
    )


def test_two_link_paper_arm_equals_reference_loop() -> None:
    robot = RobotModel.default()
    q0, v0 = np.array([0.3, -0.2]), np.array([0.0, 0.5])
    result = _integrated(None, robot.copy())  # simulate's default plant step
    run = ref.reference_closed_loop(
        robot.copy(),
        ref.ReferenceComputedTorque(robot, 100.0, 20.0),
        _plain_sine(robot),
        q0,
        v0,
        DT,
        DURATION,
    )
    _assert_same_run(result, run)


# ------------------------------------------------------------ every plant step
@pytest.mark.parametrize(
    ("integrator", "substeps", "atol", "disturbed"),
    [
        (FixedStepRK(3), 3, TOL, True),  # the same RK4 steps: round-off
        (FixedStepRK(1), 1, TOL, True),
        (FixedStepRK(1), 1, TOL, False),  # one step, undisturbed: the inline period
        (AdaptiveRK(1e-12), 40, 1e-11, True),  # Dormand-Prince 5(4) vs fine RK4 steps
        (AdaptiveRK(1e-12, BOGACKI_SHAMPINE_32), 40, 1e-10, True),
    ],
    ids=["rk4 x3", "rk4 x1", "rk4 x1 undisturbed", "dp54", "bs32"],
)
def test_every_plant_step_equals_reference_loop(
    integrator: RungeKutta, substeps: int, atol: float, disturbed: bool
) -> None:
    """Every plant step the package runs, against the plain loop's RK4 (heavier plant)."""
    robot = RobotModel.default()
    plant = robot.perturbed(1.2)
    disturbance = make_disturbance("sine", 2, amplitude=5.0, frequency=3.0) if disturbed else None
    result = _integrated(integrator, plant, disturbance)
    run = ref.reference_closed_loop(
        plant,
        ref.ReferenceComputedTorque(robot, 100.0, 20.0),
        _plain_sine(robot),
        np.array([0.3, -0.2]),
        np.array([0.0, 0.5]),
        DT,
        DURATION,
        substeps=substeps,
        disturbance=None if disturbance is None else lambda t: disturbance(t).copy(),
    )
    n = run.q.shape[0]
    assert result.completed and np.max(np.abs(run.q[-1] - run.q[0])) > 1e-2
    np.testing.assert_allclose(result.q[:n], run.q, rtol=0, atol=atol)
    np.testing.assert_allclose(result.v[:n], run.v, rtol=0, atol=100 * atol)


class _NanAfter:
    """Wraps a controller; returns a non-finite torque from time ``t_bad`` on."""

    def __init__(self, inner: Any, t_bad: float) -> None:
        self.inner, self.t_bad = inner, t_bad
        self.robot, self.dt, self.signals = inner.robot, inner.dt, inner.signals

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t: float, *args: np.ndarray) -> np.ndarray:
        tau = self.inner.step(t, *args)
        return tau * np.nan if t >= self.t_bad else tau


@pytest.mark.parametrize("torque_limit", [None, 100.0])
def test_divergence_reported_alike(torque_limit: float | None) -> None:
    """A non-finite torque and a runaway plant stop the fixed and adaptive plants at the same sample."""
    robot = RobotModel.default()
    for make, v_max in (
        (lambda: _NanAfter(make_controller("ct-pd", robot, DT), 0.05), 1e3),
        (lambda: make_controller("ct-pd", robot, DT), 0.5),  # the motion exceeds 0.5 rad/s
    ):
        runs = [
            simulate(
                make(),
                make_reference("paper", 2),
                duration=0.3,
                v_max=v_max,
                torque_limit=torque_limit,
                progress=False,
                **kwargs,
            )
            for kwargs in ({"substeps": 10}, {"plant_tolerance": 1e-10})
        ]
        assert runs[0].status == runs[1].status == "diverged"
        assert runs[0].t.shape == runs[1].t.shape
        np.testing.assert_allclose(runs[0].q, runs[1].q, rtol=0, atol=1e-9)


def _assert_close(a: Result, b: Result) -> None:
    """Same trajectory to 1e-12; the torque to 1e-9 relative.

    The BF-STA's torque amplifies round-off in ``s`` (``sqrt|s|`` near
    ``s = 0``, gains up to ~1e3), so it is held to 1e-9 relative.
    """
    assert (a.status, a.t.shape) == (b.status, b.t.shape)
    np.testing.assert_array_equal(a.t, b.t)
    for name in ("q", "v", "q_ref", "v_ref", "s"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=TOL)
    for name in ("tau", "k1", "k2"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=TOL)
    assert a.meta["torque_limit_hits"] == b.meta["torque_limit_hits"]
    assert a.meta["barrier_clamp_hits"] == b.meta["barrier_clamp_hits"]


# ------------------------------------------------------------ reference on the grid
class _PerSample:
    """A reference with only ``sample`` (no ``sample_many``): the simulator samples it per step."""

    def __init__(self, inner: SineReference) -> None:
        self.inner, self.nv = inner, inner.nv

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.inner.sample(t)

    def describe(self) -> dict[str, Any]:
        return self.inner.describe()


@pytest.mark.parametrize("kind", ["paper", "sine"])
def test_sample_many_equals_sample(kind: str) -> None:
    reference = make_reference("paper", 2) if kind == "paper" else _sine(RobotModel.default())
    t = np.arange(3001) * 1e-3
    many = reference.sample_many(t)  # type: ignore[attr-defined]
    for i, name in enumerate(("q_ref", "v_ref", "a_ref")):
        one = np.array([reference.sample(tk)[i].copy() for tk in t])
        np.testing.assert_allclose(many[i], one, rtol=0, atol=1e-15, err_msg=name)


def test_grid_reference_gives_the_same_run(ur5: RobotModel) -> None:
    """sample_many (block by block) and sample (per step) drive the same run."""
    runs = [
        simulate(
            make_controller("bf-sta", ur5, DT),
            reference,
            duration=2.5,  # more than two blocks of 1024 samples
            plant=ur5.perturbed(1.1),
            progress=False,
        )
        for reference in (_sine(ur5), _PerSample(_sine(ur5)))
    ]
    _assert_close(*runs)
    np.testing.assert_array_equal(runs[0].q_ref, runs[1].q_ref)
