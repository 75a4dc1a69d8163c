"""Shared helpers of the replay tests: synthetic runs and reading an exported page."""

from __future__ import annotations

import base64
import re
from pathlib import Path
from typing import Any

import numpy as np
import umsgpack

from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel

#: Page commands as written by stsmc_pin.replay: one base64 msgpack blob per call.
COMMAND = re.compile(r'cmd\("([A-Za-z0-9+/=]*)"\);')


def synthetic_run(robot: RobotModel, duration: float = 10.0, dt: float = 1e-3) -> Result:
    """A run logged at ``1/dt`` Hz: a sine reference per joint and a decaying error.

    The motion is large (0.4-0.8 rad amplitude, 0.2 Hz) so poses a second
    apart differ visibly.
    """
    t = np.arange(round(duration / dt) + 1) * dt
    amplitude = np.linspace(0.8, 0.4, robot.nv)
    q_ref = robot.home() + amplitude * np.sin(2 * np.pi * 0.2 * t[:, None] + np.arange(robot.nv))
    q = q_ref + 0.3 * np.exp(-t[:, None])
    zero = np.zeros_like(q)
    return Result(
        t=t,
        q=q,
        v=zero,
        q_ref=q_ref,
        v_ref=zero,
        tau=zero,
        s=zero,
        k1=zero,
        k2=zero,
        joint_names=robot.joint_names,
        robot=robot.source,
    )


def page_commands(path: Path) -> list[dict[str, Any]]:
    """Decode every meshcat command embedded in an exported page."""
    html = path.read_text(encoding="utf-8")
    return [umsgpack.unpackb(base64.b64decode(b64)) for b64 in COMMAND.findall(html)]


def animation_of(commands: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The (single) set_animation command's list of per-node clips."""
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    return list(animations[0]["animations"])
