"""The paper's case: its 2-link arm on its reference, as a configuration."""

from __future__ import annotations

from typing import Any

from stsmc_pin.config.experiment import Experiment, is_paper_arm
from stsmc_pin.result import Result

#: Divergence bound of the paper case: the 2-link arm's URDF velocity limit [rad/s],
#: about 16 times the reference's peak speed; beyond it a run means nothing
#: for the arm and is reported as diverged.
PAPER_CASE_V_MAX = 50.0


def paper_case_config(
    kind: str = "bf-sta",
    rate: float = 1000.0,
    discretization: str | None = None,
    duration: float = 5.0,
    mass_scale: float = 1.0,
) -> dict[str, dict[str, Any]]:
    """The configuration tables of the paper's 2-link case (the paper's section IV, with the initial state it leaves open).

    The default arm, ``q_ref = [sin(pi t), cos(pi t)]``, the paper's disturbance,
    ``q(0) = [0, 0]``, ``v(0) = 0``, the ``"paper"`` preset, the plant
    integrated to the configuration's default ``plant_tolerance`` whatever
    the control rate (so rates are compared on the same plant) and
    :data:`PAPER_CASE_V_MAX` as divergence bound.

    Args:
        kind: Controller kind (``"bf-sta"``, ``"fixed-sta"``, ``"ct-pd"``).
        rate: Control rate [Hz].
        discretization: STA discretization; None: the controller's default
            (leave None for ``"ct-pd"``).
        duration: Simulated time [s].
        mass_scale: Plant masses relative to the controller's model.
    """
    controller: dict[str, Any] = {"kind": kind, "preset": "paper"}
    if discretization is not None:
        controller["discretization"] = discretization
    return {
        "plant": {"mass_scale": mass_scale},
        "reference": {"kind": "paper"},
        "controller": controller,
        "disturbance": {"kind": "paper"},
        "simulation": {
            "duration": duration,
            "rate": rate,
            "initial_q": [0.0, 0.0],
            "initial_v": [0.0, 0.0],
            "v_max": PAPER_CASE_V_MAX,
        },
    }


def is_paper_case(experiment: Experiment) -> bool:
    """Whether ``experiment`` is the paper's case: its 2-link arm on its reference.

    Only there do the paper's claims (q1 within 0.12 s, q2 within 0.21 s) mean
    something; tables of other arms leave them out.
    """
    return is_paper_arm(experiment.robot) and experiment.config["reference"]["kind"] == "paper"


def run_paper_case(
    kind: str = "bf-sta",
    rate: float = 1000.0,
    discretization: str | None = None,
    duration: float = 5.0,
    mass_scale: float = 1.0,
    progress: bool | None = None,
) -> Result:
    """Simulate the paper's case with one controller; arguments as :func:`paper_case_config`.

    Raises:
        ConfigError: An invalid argument (named by its configuration key).
    """
    config = paper_case_config(kind, rate, discretization, duration, mass_scale)
    return Experiment.from_dict(config).run(progress=progress)
