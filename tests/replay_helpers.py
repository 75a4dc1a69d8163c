"""Shared helpers of the replay tests: synthetic runs and reading an exported page."""

from __future__ import annotations

import base64
import json
import re
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import umsgpack

from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel

#: The page's scene as stsmc_pin.replay writes it: an index of byte segments
#: (per command, the segments it is made of) and the segments, zlib-compressed
#: and base64-encoded.
SCENE_INDEX = re.compile(r"var SCENE_INDEX = (\{.*?\});")
SCENE_DATA = re.compile(r'var SCENE_DATA = "([A-Za-z0-9+/=]*)";')
#: msgpack extension type of a float32 array (meshcat's viewer decodes it as one).
FLOAT32_EXT = 0x17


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


def page_command_bytes(path: Path) -> list[bytes]:
    """The msgpack bytes of every meshcat command embedded in an exported page, in order."""
    html = path.read_text(encoding="utf-8")
    (index_text,) = SCENE_INDEX.findall(html)
    (payload,) = SCENE_DATA.findall(html)
    index = json.loads(index_text)
    data = zlib.decompress(base64.b64decode(payload))
    segments = index["segments"]
    return [
        b"".join(data[segments[k][0] : segments[k][0] + segments[k][1]] for k in parts)
        for parts in index["commands"]
    ]


def page_commands(path: Path) -> list[dict[str, Any]]:
    """Decode every meshcat command embedded in an exported page (float32 arrays as numpy)."""
    handlers = {FLOAT32_EXT: lambda ext: np.frombuffer(ext.data, dtype=np.float32)}
    return [umsgpack.unpackb(c, ext_handlers=handlers) for c in page_command_bytes(path)]


def animation_of(commands: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The (single) set_animation command's list of per-node clips.

    Each track also gets the ``keys`` three.js builds from its ``times`` and
    ``values`` arrays: ``{"time": frame, "value": [...]}`` per frame.
    """
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    clips = list(animations[0]["animations"])
    for clip in clips:
        for track in clip["clip"]["tracks"]:
            times = np.asarray(track["times"], dtype=float)
            values = np.asarray(track["values"], dtype=float).reshape(len(times), -1)
            track["keys"] = [
                {"time": float(t), "value": v.tolist()} for t, v in zip(times, values, strict=True)
            ]
    return clips
