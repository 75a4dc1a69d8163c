"""Replay a run in meshcat: a self-contained HTML page, or live in the browser.

The scene is the robot's own visual geometry (primitives and meshes from its
URDF, via Pinocchio's meshcat converter), rebuilt from the robot source the
result records, so a replay needs only the ``run.npz``. The logged ``q(t)`` is
resampled at ``fps`` frames per second of playback and recorded as one
meshcat animation (a position and quaternion track per visual geometry).

The reference is shown in task space: a line for the reference path of the
end effector (of the frame a task-space reference moves, e.g. ``tool0``:
its desired Cartesian path), a line for the path it actually took, and a translucent marker
that moves along the reference with the animation. A ghost copy of the robot
would show joint errors too, but it hides inside the real robot whenever the
tracking is good, it doubles the animation data (and the page size), and the
gap between the marker and the real tool tip reads directly as the tracking
error at every instant, while the two paths show where along the run the
error occurred.

Two outputs share the same scene builder:

* :func:`export_html` records the meshcat commands in-process (no server, no
  socket) and writes one page that embeds the viewer code, meshes and
  animation: it loads no network or file resource and plays from ``file://``.
  The commands are stored compactly (:func:`render_page`): every large value
  once, the whole zlib-compressed.
* :func:`play_live` starts its own meshcat server in a thread of this process,
  bound to 127.0.0.1 only (the stock server binds its web port on every
  interface), or talks to an existing server at ``zmq_url``. Every request has
  a timeout, so a server that does not answer raises instead of hanging.
"""

from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import re
import sys
import threading
import time
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TextIO

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
import zmq
from meshcat.servers.tree import SceneTree, find_node, walk
from pinocchio.visualize import MeshcatVisualizer

from stsmc_pin.errors import ParameterError, ReplayError, one_line
from stsmc_pin.interrupts import interrupt_on_signals
from stsmc_pin.meshes import image_references, parse_xml
from stsmc_pin.result import Result, write_text_atomic
from stsmc_pin.robot import RobotModel
from stsmc_pin.task_space import reference_frame

#: Root of everything this module draws in the meshcat scene tree.
ROOT = "stsmc_pin"
#: Default seconds to wait for a meshcat server's reply.
DEFAULT_TIMEOUT = 5.0
#: Loopback address every server started here binds to.
LOOPBACK = "127.0.0.1"
#: Highest accepted playback frame rate [1/s]: beyond screens' refresh rates
#: frames only grow the page.
MAX_FPS = 240.0
#: Most animation frames of one replay: an hour of playback at 30 fps. Each
#: frame costs memory and page size for every visual geometry, so a run with
#: stretched times or a tiny ``time_scale`` is refused instead of filling memory.
MAX_FRAMES = 108_000

_REFERENCE_COLOR = 0x1B9E3A  # green: reference path and marker
_ACTUAL_COLOR = 0xE07B00  # orange: path the end effector took
_VIEWER_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
#: Size from which a value of the page's commands is stored once [bytes].
SHARED_BYTES = 4096
#: zlib level of the page's scene data.
PAGE_COMPRESSION = 1
#: msgpack extension type of a float32 array in meshcat's viewer.
_FLOAT32_EXT = 0x17


# ---------------------------------------------------------------- resampling
def frame_times(t: np.ndarray, fps: float, time_scale: float = 1.0) -> np.ndarray:
    """Sample times [s] of the animation frames for a run logged at times ``t``.

    Frames are ``1 / fps`` seconds of playback apart; playback runs
    ``time_scale`` times faster than the simulation (2 plays a 10 s run in 5 s,
    0.5 in slow motion), so consecutive frames are ``time_scale / fps``
    simulated seconds apart. The first frame is at ``t[0]``; the last is the
    last one not after ``t[-1]``.

    Args:
        t: Logged sample times [s], increasing, shape (N,).
        fps: Frames per second of playback [1/s], in (0, MAX_FPS].
        time_scale: Playback speed relative to real time, > 0.

    Raises:
        ParameterError: ``fps`` not in (0, MAX_FPS], ``time_scale`` not
            positive and finite, ``t`` empty or not finite, or more than
            :data:`MAX_FRAMES` frames.
    """
    fps = _positive(fps, "fps")
    if fps > MAX_FPS:
        raise ParameterError(f"fps: at most {MAX_FPS:g} frames per second, got {fps:g}")
    time_scale = _positive(time_scale, "time_scale")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ParameterError(f"t: expected a non-empty 1-D array of times, got shape {t.shape}")
    if not (math.isfinite(t[0]) and math.isfinite(t[-1]) and t[-1] >= t[0]):
        raise ParameterError(f"t: expected finite increasing times, from {t[0]:g} to {t[-1]:g} s")
    step = time_scale / fps
    # The small tolerance keeps a final sample that lands on the grid up to rounding.
    span = float(t[-1] - t[0]) / step + 1e-9  # frames after the first
    if not span < MAX_FRAMES:  # also refuses an overflow to inf
        raise ParameterError(
            f"time_scale: {float(t[-1] - t[0]):g} s at {fps:g} fps and time scale "
            f"{time_scale:g} make {span + 1:.3g} frames, more than the {MAX_FRAMES} a replay "
            "holds; raise --time-scale or lower --fps"
        )
    return t[0] + step * np.arange(math.floor(span) + 1)


def _positive(value: float, name: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a positive finite number, got {value!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ParameterError(f"{name}: expected a positive finite number, got {value}")
    return value


def _resample(result: Result, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of ``q`` and ``q_ref`` at ``times``, shape (F, nv) each."""
    q = np.column_stack([np.interp(times, result.t, result.q[:, j]) for j in range(result.nv)])
    q_ref = np.column_stack(
        [np.interp(times, result.t, result.q_ref[:, j]) for j in range(result.nv)]
    )
    return q, q_ref


def _finite_prefix(result: Result) -> int:
    """Number of leading samples whose ``q`` and ``q_ref`` are finite (a diverged run may end in NaN)."""
    ok = np.all(np.isfinite(result.q), axis=1) & np.all(np.isfinite(result.q_ref), axis=1)
    if ok.all():
        return int(ok.size)
    return int(np.argmin(ok))


# --------------------------------------------------------------- the scene
def tool_point(robot: RobotModel, visual_model: pin.GeometryModel) -> tuple[int, pin.SE3]:
    """The end-effector point drawn for the reference: joint id and placement in it.

    The tip of the last link: among the frames and visual geometries attached
    to the model's last joint, the one farthest from that joint's origin
    (the 2-link arm's tip mass, the UR5's ``tool0``).
    """
    model = robot.model
    joint = model.njoints - 1
    candidates = [f.placement for f in model.frames if f.parentJoint == joint]
    candidates += [g.placement for g in visual_model.geometryObjects if g.parentJoint == joint]
    best = max(candidates, key=lambda m: float(np.linalg.norm(m.translation)), default=None)
    return joint, pin.SE3.Identity() if best is None else best


def tracked_point(
    robot: RobotModel, visual_model: pin.GeometryModel, result: Result
) -> tuple[int, pin.SE3]:
    """The point whose reference path is drawn: joint id and placement in it.

    The frame of a task-space reference (``result.meta["reference"]["frame"]``,
    e.g. ``tool0``): its desired path is then the Cartesian path, since
    ``q_ref`` puts the frame on it. Otherwise :func:`tool_point`.
    """
    frame = reference_frame(result.meta)
    if frame is not None and robot.model.existFrame(frame):
        placement = robot.model.frames[robot.model.getFrameId(frame)]
        return int(placement.parentJoint), placement.placement
    return tool_point(robot, visual_model)


def _camera_position(points: np.ndarray) -> np.ndarray:
    """Camera position [m] looking at the base (origin) so every point is in view.

    It looks along the direction in which the robot moves least (the normal
    of a planar arm's plane), tilted up a little, from a distance that fits
    the points in the viewer's 75 degree field of view.
    """
    radius = max(float(np.max(np.linalg.norm(points, axis=1))), 0.2)
    default = np.array([0.5, -1.0, 0.4])
    centred = points - points.mean(axis=0)
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    normal = vt[-1] if singular[0] > 1e-6 else default
    if float(normal @ default) < 0.0:
        normal = -normal
    direction = normal + np.array([0.25, 0.0, 0.35])
    direction /= np.linalg.norm(direction)
    return 1.9 * radius * direction


class CompactAnimation:
    """A meshcat ``set_animation`` command whose tracks are float32 arrays.

    meshcat's own :class:`meshcat.animation.Animation` writes every keyframe
    as a ``{"time": ..., "value": [...]}`` map of float64 numbers (about
    125 bytes per geometry and frame); three.js reads a track just as well
    from its ``times`` and ``values`` arrays, which msgpack carries as
    typed arrays: 36 bytes per geometry and frame with the frame times,
    float32 (0.1 um at 1 m, far below what the view resolves). One clip per node, one frame per
    time unit, played at ``fps``.

    Args:
        clips: Per animated node, its meshcat path and its tracks
            ``(".position" | ".quaternion", three.js type, values (F, 3 or 4))``.
        fps: Frames per second of playback [1/s].
    """

    def __init__(
        self, clips: list[tuple[str, list[tuple[str, str, np.ndarray]]]], fps: float
    ) -> None:
        self.clips = clips
        self.fps = float(fps)

    def lower(self) -> dict[str, Any]:
        """The command as meshcat's ``SetAnimation`` lowers it, with typed-array tracks."""
        animations = []
        for path, tracks in self.clips:
            lowered = []
            for name, kind, values in tracks:
                times = np.arange(values.shape[0], dtype=np.float32)
                lowered.append(
                    {
                        "name": name,
                        "type": kind,
                        "times": umsgpack.Ext(_FLOAT32_EXT, times.tobytes()),
                        "values": umsgpack.Ext(
                            _FLOAT32_EXT, np.ascontiguousarray(values, dtype=np.float32).tobytes()
                        ),
                    }
                )
            animations.append(
                {"path": path, "clip": {"fps": self.fps, "name": "default", "tracks": lowered}}
            )
        return {
            "type": "set_animation",
            "animations": animations,
            "options": {"play": True, "repetitions": 1},
            "path": "",
        }


def build_scene(
    vis: meshcat.Visualizer,
    result: Result,
    *,
    fps: float = 30.0,
    time_scale: float = 1.0,
    show_reference: bool = True,
) -> int:
    """Draw the run's robot, reference and animation into a meshcat visualizer.

    Args:
        vis: Any meshcat visualizer (recording window or server connection).
        result: The run to replay; its robot is rebuilt from ``result.robot``.
        fps: Frames per second of playback [1/s].
        time_scale: Playback speed relative to real time.
        show_reference: Draw the end effector's reference and actual paths
            and a marker moving along the reference.

    Returns:
        Number of animation frames.

    Raises:
        ParameterError: Bad ``fps``/``time_scale``.
        ReplayError: The result's joints do not match the rebuilt robot, or no
            finite sample.
        RobotModelError: The robot cannot be rebuilt.
    """
    robot = _replay_robot(result)
    n_ok = _finite_prefix(result)
    if n_ok == 0:
        raise ReplayError("result: no sample with finite q and q_ref to replay")
    times = frame_times(result.t[:n_ok], fps, time_scale)
    q, q_ref = _resample(result, times)
    viz = _load_robot(vis, robot, q[0])
    visual_model = viz.visual_model
    joint, tip = tracked_point(robot, visual_model, result)
    names = [
        viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in visual_model.geometryObjects
    ]
    positions, quaternions, tip_actual, tip_ref = _frames(viz, joint, tip, q, q_ref)
    clips = [
        (vis[ROOT][name].path.lower(), [(".position", "vector3", positions[i]),
                                        (".quaternion", "quaternion", quaternions[i])])
        for i, name in enumerate(names)
    ]  # fmt: skip
    if show_reference:
        _draw_reference(vis[ROOT]["reference"], tip_ref, tip_actual)
        clips.append(
            (vis[ROOT]["reference/marker"].path.lower(), [(".position", "vector3", tip_ref)])
        )
    points = [np.zeros((1, 3)), positions.reshape(-1, 3), tip_actual, tip_ref]
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", _to_three(_camera_position(np.vstack(points)))
    )
    vis.window.send(CompactAnimation(clips, fps))
    return len(times)


def _replay_robot(result: Result) -> RobotModel:
    """The run's robot rebuilt from ``result.robot``, checked against the logged joints."""
    robot = RobotModel.from_source(result.robot)
    if robot.joint_names != list(result.joint_names):
        raise ReplayError(
            f"result joints {list(result.joint_names)} do not match the rebuilt robot's "
            f"{robot.joint_names} (robot source {result.robot.to_dict()})"
        )
    return robot


def _load_robot(vis: meshcat.Visualizer, robot: RobotModel, q0: np.ndarray) -> MeshcatVisualizer:
    """Pinocchio's meshcat view of ``robot`` under :data:`ROOT`, shown at ``q0``."""
    visual_model = robot.visual_model()
    viz = MeshcatVisualizer(
        robot.model, None, visual_model, data=robot.data, visual_data=visual_model.createData()
    )
    viz.initViewer(viewer=vis[ROOT])
    # Pinocchio converts URDF primitives and meshes (textures as data URLs).
    viz.loadViewerModel(rootNodeName="robot")
    # The initial transform carries each mesh's scale, which the animation's
    # position/quaternion tracks leave untouched.
    viz.display(q0)
    return viz


def _frames(
    viz: MeshcatVisualizer, joint: int, tip: pin.SE3, q: np.ndarray, q_ref: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per frame: each geometry's position and quaternion (x, y, z, w), the tip's actual
    and reference positions [m]; shapes (n_geometries, n_frames, 3 or 4), (n_frames, 3)."""
    model, data = viz.model, viz.data
    visual_model, visual_data = viz.visual_model, viz.visual_data
    n_frames, n_geometries = len(q), len(visual_model.geometryObjects)
    positions = np.empty((n_geometries, n_frames, 3))
    quaternions = np.empty((n_geometries, n_frames, 4))
    tip_actual = np.empty((n_frames, 3))
    tip_ref = np.empty((n_frames, 3))
    for k in range(n_frames):
        pin.forwardKinematics(model, data, q[k])
        pin.updateGeometryPlacements(model, data, visual_model, visual_data)
        for i, placement in enumerate(visual_data.oMg):
            positions[i, k] = placement.translation
            quaternions[i, k] = pin.Quaternion(placement.rotation).coeffs()
        tip_actual[k] = (data.oMi[joint] * tip).translation
        pin.forwardKinematics(model, data, q_ref[k])
        tip_ref[k] = (data.oMi[joint] * tip).translation
    return positions, quaternions, tip_actual, tip_ref


def _to_three(p: np.ndarray) -> list[float]:
    """Meshcat's camera lives in a y-up frame: world (x, y, z) is (x, z, -y) there."""
    return [float(p[0]), float(p[2]), float(-p[1])]


def _draw_reference(vis: meshcat.Visualizer, tip_ref: np.ndarray, tip_actual: np.ndarray) -> None:
    """Reference path (green), actual path (orange), and the reference marker."""
    vis["path"].set_object(
        mg.Line(
            mg.PointsGeometry(tip_ref.T.astype(np.float32)),
            mg.LineBasicMaterial(color=_REFERENCE_COLOR),
        )
    )
    vis["actual_path"].set_object(
        mg.Line(
            mg.PointsGeometry(tip_actual.T.astype(np.float32)),
            mg.LineBasicMaterial(color=_ACTUAL_COLOR),
        )
    )
    # The marker scales with the arm so it is visible on a 0.5 m and a 2 m robot.
    reach = float(np.max(np.linalg.norm(np.vstack([tip_ref, tip_actual]), axis=1)))
    radius = max(0.02, 0.03 * reach)
    vis["marker"].set_object(
        mg.Sphere(radius),
        mg.MeshLambertMaterial(color=_REFERENCE_COLOR, opacity=0.45, transparent=True),
    )
    start = np.eye(4)
    start[:3, 3] = tip_ref[0]
    vis["marker"].set_transform(start)


def check_self_contained(data: dict[str, Any]) -> None:
    """Refuse a meshcat command whose mesh would make the viewer fetch a resource.

    A COLLADA mesh names its textures; the viewer looks each name up in the
    mesh's embedded ``resources`` and fetches it (relative to the page, or
    from its URL) when it is not there. Every texture must therefore be
    embedded as a ``data:`` URL. :mod:`stsmc_pin.meshes` has already refused
    URLs and files outside the robot's folders when the robot was loaded;
    this check holds for whatever reaches the page.

    Raises:
        ReplayError: A texture not embedded, or a resource that is not a
            ``data:`` URL.
    """
    if data.get("type") != "set_object":
        return
    obj = data.get("object", {}).get("object", {})
    if obj.get("type") != "_meshfile_object":
        return
    resources = obj.get("resources") or {}
    node = data.get("path", "")
    for name, value in resources.items():
        if not (isinstance(value, str) and (value == "" or value.startswith("data:"))):
            raise ReplayError(f"mesh {node}: resource {name!r} is not embedded as a data: URL")
    if obj.get("format") != "dae":
        return
    text = str(obj.get("data", ""))
    # With DOCTYPEs refused, an element's name is in the text as it is: a
    # document without an init_from element names no image.
    if "init_from" in text:
        for ref in image_references(parse_xml(text.encode("utf-8"), f"mesh {node}")):
            if ref not in resources:
                raise ReplayError(
                    f"mesh {node}: texture {ref!r} is not embedded; the page would fetch it"
                )


# ----------------------------------------------------------- static page
class RecordingWindow:
    """A meshcat window that keeps the scene in memory instead of sending it.

    It has the two methods :class:`meshcat.Visualizer` needs of a window,
    ``send`` and ``get_scene``, and keeps the latest state of every node the
    way meshcat's server does, so the page replays exactly the final scene.
    """

    def __init__(self, title: str = "stsmc-pin replay") -> None:
        self.tree = SceneTree()
        self.title = title

    def send(self, command: Any) -> None:
        """Record one meshcat command (an object with ``lower()``).

        Raises:
            ReplayError: A command type other than ``delete``,
                ``set_object``, ``set_transform``, ``set_property`` and
                ``set_animation`` (the ones a static page can replay), or a
                mesh that would make the page fetch a resource
                (:func:`check_self_contained`).
        """
        data = command.lower()
        check_self_contained(data)
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        if kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        else:
            raise ReplayError(f"meshcat command type '{kind}' cannot be recorded")

    def commands(self) -> Iterator[bytes]:
        """The recorded msgpack commands, in the order the page replays them."""
        for node in walk(self.tree):
            if node.object is not None:
                yield node.object
            yield from node.properties
            if node.transform is not None:
                yield node.transform
            if node.animation is not None:
                yield node.animation

    def get_scene(self) -> str:
        """The self-contained HTML page of the recorded scene."""
        return render_page(self.commands(), title=self.title)


def pack_commands(
    commands: Iterator[bytes], *, shared_from: int = SHARED_BYTES
) -> tuple[bytes, list[tuple[int, int]], list[list[int]]]:
    """The page's scene data: unique byte segments, and each command as a list of them.

    A command's large strings and binaries (a mesh file's text, a texture's
    data URL, a typed array), from ``shared_from`` bytes on, become segments
    of their own, stored once however many commands hold them (a mesh shared
    by several links, the same texture in several meshes); the bytes around
    them are segments too. Concatenating a command's segments gives back its
    msgpack bytes exactly.

    Args:
        commands: msgpack-encoded meshcat commands, in replay order.
        shared_from: Size from which a value is stored once [bytes].

    Returns:
        ``(data, segments, parts)``: the segments' bytes one after the other,
        each segment's ``(offset, length)`` in it, and per command the indices
        of its segments in order.
    """
    chunks: list[bytes] = []
    segments: list[tuple[int, int]] = []
    known: dict[bytes, int] = {}
    size = 0

    def segment(piece: bytes, share: bool) -> int:
        nonlocal size
        if share and piece in known:
            return known[piece]
        chunks.append(piece)
        segments.append((size, len(piece)))
        size += len(piece)
        if share:
            known[piece] = len(segments) - 1
        return len(segments) - 1

    parts: list[list[int]] = []
    for packed in commands:
        indices = []
        start = 0
        for value in _large_values(umsgpack.unpackb(packed), shared_from):
            at = _find(packed, value, start)
            if at < 0:  # not verbatim in the packing (cannot happen for str, bytes, ext)
                continue
            if at > start:
                indices.append(segment(packed[start:at], False))
            indices.append(segment(value, True))
            start = at + len(value)
        if start < len(packed) or not indices:
            indices.append(segment(packed[start:], False))
        parts.append(indices)
    return b"".join(chunks), segments, parts


def _find(packed: bytes, value: bytes, start: int) -> int:
    """``packed.find(value, start)``, searching for a short head of ``value`` and comparing the rest.

    A value follows its msgpack header, so its head is found at once; a whole
    megabyte needle would cost a search table of its own.
    """
    head = value[:64]
    at = packed.find(head, start)
    while at >= 0 and not packed.startswith(value, at):
        at = packed.find(head, at + 1)
    return at


def _large_values(obj: Any, threshold: int) -> Iterator[bytes]:
    """The bytes of every str, bytes or ext value of at least ``threshold`` bytes, in packing order."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            yield from _large_values(key, threshold)
            yield from _large_values(value, threshold)
    elif isinstance(obj, list | tuple):
        for value in obj:
            yield from _large_values(value, threshold)
    else:
        raw = (
            obj.encode("utf-8")
            if isinstance(obj, str)
            else obj.data
            if isinstance(obj, umsgpack.Ext)
            else obj
            if isinstance(obj, bytes)
            else None
        )
        if raw is not None and len(raw) >= threshold:
            yield raw


def render_page(commands: Iterator[bytes], *, title: str, legend: str = "") -> str:
    """One HTML page: meshcat's viewer code and the commands, all inline.

    The commands' bytes are stored once per distinct large value
    (:func:`pack_commands`), zlib-compressed (level 1: most of the gain of
    higher levels at a tenth of their time) and base64-encoded in the page;
    the page inflates them with the browser's ``DecompressionStream`` and
    hands the commands to the viewer one after the other, in order (meshcat's
    own page fetches ``data:`` URLs, whose promises may resolve out of order).
    """
    viewer_js = _VIEWER_JS.read_text(encoding="utf-8").replace("</script", "<\\/script")
    data, segments, parts = pack_commands(commands)
    payload = base64.b64encode(zlib.compress(data, PAGE_COMPRESSION)).decode("ascii")
    index = json.dumps({"segments": segments, "commands": parts}, separators=(",", ":"))
    title = _escape(title)
    legend_html = f'<div id="legend">{legend}</div>' if legend else ""
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#legend {{ position: absolute; left: 8px; top: 8px; padding: 6px 8px;
  font: 13px sans-serif; color: #222; background: rgba(255, 255, 255, 0.8); }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{legend_html}
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var SCENE_INDEX = {index};
var SCENE_DATA = "{payload}";
(function () {{
  var s = atob(SCENE_DATA), packed = new Uint8Array(s.length);
  for (var i = 0; i < s.length; i++) packed[i] = s.charCodeAt(i);
  var inflated = new Blob([packed]).stream().pipeThrough(new DecompressionStream("deflate"));
  new Response(inflated).arrayBuffer().then(function (buffer) {{
    var data = new Uint8Array(buffer), segments = SCENE_INDEX.segments;
    SCENE_INDEX.commands.forEach(function (parts) {{
      var length = 0;
      parts.forEach(function (k) {{ length += segments[k][1]; }});
      var bytes = new Uint8Array(length), at = 0;
      parts.forEach(function (k) {{
        bytes.set(data.subarray(segments[k][0], segments[k][0] + segments[k][1]), at);
        at += segments[k][1];
      }});
      viewer.handle_command_bytearray(bytes);
    }});
  }});
}})();
</script>
</body>
</html>
"""


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _legend(result: Result, show_reference: bool) -> str:
    name = result.robot.name or "2-link arm"
    parts = [f"<b>{_escape(Path(name).name)}</b> &middot; {_escape(result.status)}"]
    if result.message:
        parts.append(_escape(result.message))
    if show_reference:
        frame = reference_frame(result.meta)
        what = "tool" if frame is None else _escape(frame)
        parts.append(
            f'<span style="color:#1b9e3a">&#9679; reference {what} path and marker</span> '
            f'&middot; <span style="color:#e07b00">&#9679; actual {what} path</span>'
        )
    return "<br>".join(parts)


def export_html(
    result: Result,
    path: str | os.PathLike[str],
    *,
    fps: float = 30.0,
    time_scale: float = 1.0,
    show_reference: bool = True,
) -> Path:
    """Write a self-contained replay page that plays offline from a file.

    Args:
        result: The run to replay.
        path: Output ``.html`` file, written atomically.
        fps: Frames per second of playback [1/s]; the page grows by about
            36 bytes per visual geometry per frame before compression.
        time_scale: Playback speed relative to real time.
        show_reference: Draw the end effector's reference and actual paths.

    Returns:
        The path written.

    Raises:
        ParameterError, ReplayError, RobotModelError: As :func:`build_scene`.
    """
    window = RecordingWindow()
    build_scene(
        meshcat.Visualizer(window=window),
        result,
        fps=fps,
        time_scale=time_scale,
        show_reference=show_reference,
    )
    page = render_page(
        window.commands(),
        title=f"stsmc-pin replay: {Path(result.robot.name).name or 'two_link'}",
        legend=_legend(result, show_reference),
    )
    return write_text_atomic(path, page)


# -------------------------------------------------------------- live mode

#: ``tcp://HOST:PORT`` (a host name or an IPv4 address) or ``ipc://PATH``.
_ZMQ_URL = re.compile(
    r"tcp://(?P<host>[A-Za-z0-9.-]+):(?P<port>[0-9]{1,5})|ipc://(?P<path>[^\x00-\x1f]+)"
)
#: An http(s) address of printable characters, as a meshcat server reports its page.
_WEB_URL = re.compile(r"https?://[\x21-\x7e]{1,2000}")


def check_zmq_url(zmq_url: str) -> str:
    """``zmq_url`` if it is an address a client can connect to.

    Raises:
        ParameterError: Not ``tcp://HOST:PORT`` (port 1 to 65535; no ``*``,
            which only a server binds) or ``ipc://PATH``.
    """
    match = _ZMQ_URL.fullmatch(zmq_url) if isinstance(zmq_url, str) else None
    if match is None or (match["port"] is not None and not 0 < int(match["port"]) < 65536):
        raise ParameterError(
            f"zmq_url: expected tcp://HOST:PORT (port 1-65535) or ipc://PATH, got "
            f"{one_line(str(zmq_url))!r}"
        )
    return zmq_url


def _shown(data: bytes) -> str:
    """Bytes from a server, decoded and escaped for one line of a message."""
    return one_line(data.decode("utf-8", errors="backslashreplace"))


def _web_url(reply: bytes, zmq_url: str) -> str:
    """The page address a server reported, checked before it is printed.

    Raises:
        ReplayError: Not an http(s) URL of printable ASCII (non-UTF-8 bytes,
            escape sequences, spaces).
    """
    text = reply.decode("ascii", errors="replace")
    if _WEB_URL.fullmatch(text) is None:
        raise ReplayError(
            f"meshcat server at {zmq_url} answered with {_shown(reply[:200])!r}, "
            "not the http:// address of its page"
        )
    return text


class ZmqWindow:
    """A meshcat window over ZeroMQ whose every request times out.

    meshcat's own window waits forever for a reply; this one raises
    :class:`ReplayError` after ``timeout`` seconds instead.

    Args:
        zmq_url: The server's ZeroMQ address, ``tcp://HOST:PORT`` or
            ``ipc://PATH``.
        timeout: Longest wait for each reply, > 0 [s].

    Attributes:
        zmq_url: The server's ZeroMQ address.
        timeout: Longest wait for each reply [s].
        web_url: The viewer page the server reports.

    Raises:
        ParameterError: ``zmq_url`` with another scheme, or a ``timeout``
            that is not positive and finite.
        ReplayError: The server does not answer the request for its page
            address within ``timeout`` (the socket is then closed).
    """

    def __init__(self, zmq_url: str, timeout: float = DEFAULT_TIMEOUT) -> None:
        self.zmq_url = check_zmq_url(zmq_url)
        self.timeout = _positive(timeout, "timeout")
        self.socket: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.REQ)
        self.socket.setsockopt(zmq.LINGER, 0)
        try:
            self.socket.connect(self.zmq_url)
        except zmq.ZMQError as exc:
            self.close()
            raise ParameterError(
                f"zmq_url: cannot connect to {one_line(zmq_url)!r} ({exc})"
            ) from None
        self.web_url = _web_url(self._request([b"url"]), self.zmq_url)

    def _request(self, frames: list[bytes]) -> bytes:
        try:
            self.socket.send_multipart(frames)
            answered = self.socket.poll(int(self.timeout * 1000), zmq.POLLIN)
        except zmq.ZMQError as exc:
            self.close()
            raise ReplayError(f"meshcat server at {self.zmq_url}: {exc}") from None
        if not answered:
            self.close()
            raise ReplayError(
                f"meshcat server at {self.zmq_url} did not answer within {self.timeout:g} s "
                "(is it running? start one with `stsmc-pin replay RUN --live`)"
            )
        return bytes(self.socket.recv())

    def send(self, command: Any) -> None:
        """Send one meshcat command and wait for its acknowledgement.

        Raises:
            ReplayError: No reply within :attr:`timeout` (the socket is then
                closed), or a reply other than ``ok``.
        """
        data = command.lower()
        check_self_contained(data)
        reply = self._request(
            [data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)]
        )
        if reply != b"ok":
            raise ReplayError(
                f"meshcat server at {self.zmq_url} refused a command: {_shown(reply[:200])}"
            )

    def get_scene(self) -> str:
        """The server's static page of its current scene.

        Raises:
            ReplayError: No reply within :attr:`timeout` (the socket is then
                closed).
        """
        reply = self._request([b"get_scene"])
        try:
            return reply.decode("utf-8")
        except UnicodeDecodeError:
            raise ReplayError(
                f"meshcat server at {self.zmq_url} sent a scene that is not UTF-8 text"
            ) from None

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self.socket.close(linger=0)


class LoopbackServer:
    """meshcat's ZeroMQ-to-WebSocket server in a thread, bound to 127.0.0.1 only.

    It reuses meshcat's server classes; only the web server's ``listen`` is
    given the loopback address. Running in a thread of this process (not a
    subprocess) means nothing can outlive the process, whatever ends it.

    Attributes:
        zmq_url: Where clients send commands (``tcp://127.0.0.1:PORT``).
        web_url: The viewer page (``http://127.0.0.1:PORT/static/``).
    """

    def __init__(self) -> None:
        self.zmq_url = ""
        self.web_url = ""
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._loop: Any = None
        self._thread = threading.Thread(target=self._run, name="meshcat-loopback", daemon=True)

    def start(self, timeout: float = DEFAULT_TIMEOUT) -> LoopbackServer:
        """Start the server thread and wait until both sockets are bound.

        Raises:
            ReplayError: The server failed or did not start within ``timeout``.
        """
        self._thread.start()
        if not self._ready.wait(timeout):
            raise ReplayError(f"meshcat server did not start within {timeout:g} s")
        if self._error is not None:
            raise ReplayError(f"meshcat server failed to start: {self._error}") from self._error
        return self

    def _run(self) -> None:
        import tornado.web
        from meshcat.servers import zmqserver

        class LoopbackApp(tornado.web.Application):
            server: Any = None

            def listen(self, port: int, address: str | None = None, **kwargs: Any) -> Any:
                # Whatever the caller asks, serve on the loopback interface only.
                self.server = super().listen(port, address=LOOPBACK, **kwargs)
                return self.server

        class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
            def __init__(self, **kwargs: Any) -> None:
                # An own context (meshcat shares one per class): terminating it
                # waits until the listening socket is really closed.
                self.context = zmq.Context()
                super().__init__(**kwargs)

            def make_app(self) -> tornado.web.Application:
                return LoopbackApp(
                    [
                        (
                            r"/static/(.*)",
                            _host_checked(zmqserver.StaticFileHandlerNoCache, self),
                            {"path": zmqserver.VIEWER_ROOT, "default_filename": "index.html"},
                        ),
                        (
                            r"/",
                            _host_checked(zmqserver.WebSocketHandler, self),
                            {"bridge": self},
                        ),
                    ]
                )

        asyncio.set_event_loop(asyncio.new_event_loop())
        try:
            bridge = LoopbackBridge(host=LOOPBACK)
        except BaseException as exc:  # reported to start() in the caller's thread
            self._error = exc
            self._ready.set()
            return
        self._loop = bridge.ioloop
        self.zmq_url, self.web_url = bridge.zmq_url, bridge.web_url
        self._ready.set()
        try:
            bridge.run()
        finally:
            if bridge.app.server is not None:
                bridge.app.server.stop()
            for ws in list(bridge.websocket_pool):
                ws.close()
            bridge.zmq_stream.close()
            bridge.zmq_socket.close(linger=0)
            bridge.context.term()
            bridge.ioloop.close(all_fds=True)

    def stop(self, timeout: float = DEFAULT_TIMEOUT) -> None:
        """Stop the server and wait until its sockets are closed (idempotent)."""
        if self._loop is not None and self._thread.is_alive():
            self._loop.add_callback(self._loop.stop)
            self._thread.join(timeout)

    def __enter__(self) -> LoopbackServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def allowed_hosts(port: int) -> frozenset[str]:
    """``Host`` header values the live viewer answers: its loopback address and port.

    A web page from elsewhere that rebinds its own DNS name to 127.0.0.1 sends
    its own name as ``Host``; refusing every other value keeps it from reading
    the scene over the WebSocket (DNS rebinding).
    """
    return frozenset({f"{LOOPBACK}:{port}", f"localhost:{port}"})


def _host_checked(handler: type, bridge: Any) -> type:
    """A subclass of a tornado handler that answers 403 unless ``Host`` is the viewer's own."""
    import tornado.web

    class HostChecked(handler):
        def prepare(self) -> Any:
            if self.request.host not in allowed_hosts(int(bridge.fileserver_port)):
                raise tornado.web.HTTPError(403, "Host header not allowed")
            return super().prepare()

    HostChecked.__name__ = f"HostChecked{handler.__name__}"
    return HostChecked


def play_live(
    result: Result,
    *,
    fps: float = 30.0,
    time_scale: float = 1.0,
    show_reference: bool = True,
    zmq_url: str | None = None,
    timeout: float = DEFAULT_TIMEOUT,
    serve_for: float | None = None,
    out: TextIO | None = None,
) -> str:
    """Play a run in a live meshcat viewer; print the URL to open.

    Without ``zmq_url`` a server is started on 127.0.0.1 and kept until
    ``serve_for`` seconds have passed (``None``: until Ctrl-C or SIGTERM);
    it is shut down on every way out. With ``zmq_url`` the scene is sent to
    that server, which keeps it, and the call returns at once.

    Args:
        result: The run to replay.
        fps: Frames per second of playback [1/s].
        time_scale: Playback speed relative to real time.
        show_reference: Draw the end effector's reference and actual paths.
        zmq_url: An existing meshcat server (``tcp://127.0.0.1:6000``).
        timeout: Seconds to wait for each server reply [s].
        serve_for: Seconds to keep an own server up after sending [s].
        out: Where the URL is printed (default: standard output).

    Returns:
        The viewer's web URL.

    Raises:
        ReplayError: The server did not answer within ``timeout``.
        ParameterError: Bad ``fps``, ``time_scale``, ``timeout`` or ``zmq_url``.
    """
    stream = sys.stdout if out is None else out
    timeout = _positive(timeout, "timeout")
    if serve_for is not None and not (math.isfinite(serve_for) and serve_for >= 0.0):
        raise ParameterError(f"serve_for: expected None or seconds >= 0, got {serve_for}")
    frame_times(result.t[:1], fps, time_scale)  # validate before starting anything
    server = LoopbackServer() if zmq_url is None else None
    window: ZmqWindow | None = None
    with interrupt_on_signals():
        try:
            if server is not None:
                server.start(timeout)
                zmq_url = server.zmq_url
            assert zmq_url is not None
            window = ZmqWindow(zmq_url, timeout)
            vis = meshcat.Visualizer(window=window)
            vis[ROOT].delete()
            n = build_scene(
                vis, result, fps=fps, time_scale=time_scale, show_reference=show_reference
            )
            print(f"meshcat viewer: {window.web_url} ({n} frames)", file=stream, flush=True)
            if server is not None:
                print("Ctrl-C to stop the viewer's server.", file=stream, flush=True)
                deadline = math.inf if serve_for is None else time.monotonic() + serve_for
                while time.monotonic() < deadline:
                    time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))
            return window.web_url
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (interrupts.Terminated)
            return window.web_url if window is not None else ""
        finally:
            if window is not None:
                window.close()
            if server is not None:
                server.stop()
