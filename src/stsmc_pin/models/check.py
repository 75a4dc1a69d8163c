"""``stsmc-pin check MODEL``: what a model file holds, and the config to run it.

It loads the file as a run would (so every problem is reported at once, as
a run would), and prints the moving joints with their types, limits and
masses, the frames, the meshes found and missing (by
:data:`~stsmc_pin.models.urdf.MESH_RULE`), the mimic joints, the warnings,
and a ``[robot]`` table to paste into a config. A model whose only problem
is unlocked mimic joints is described with them locked, and the suggested
table locks them.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

from stsmc_pin.config.schema import to_toml
from stsmc_pin.errors import ModelProblemsError, ModelWarning
from stsmc_pin.models.urdf import MESH_RULE, resolve_mesh
from stsmc_pin.robot import MJCF_SUFFIXES, RobotModel, load_model_file


def _number(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.4g}"


def load_for_check(
    path: str | os.PathLike[str],
    package_dirs: Sequence[str] | None = None,
    locked_joints: Sequence[str] = (),
    xacro_args: Mapping[str, str] | None = None,
) -> RobotModel:
    """Load ``path`` as a run would; lock unlocked mimic joints if that is all that is wrong.

    Raises:
        RobotModelError: The file does not load (every problem listed).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)  # the report states them
        try:
            return load_model_file(path, package_dirs, locked_joints, xacro_args)
        except ModelProblemsError as exc:
            suggested = exc.suggested_locked_joints
            if suggested is None or len(exc.problems) != 1:
                raise
            return load_model_file(path, package_dirs, suggested, xacro_args)


def describe(
    robot: RobotModel, path: str | os.PathLike[str], asked_locked: Sequence[str] = ()
) -> str:
    """The report ``stsmc-pin check`` prints for a loaded model.

    Args:
        robot: The model, as :func:`load_for_check` loaded it.
        path: The model file as given (for the suggested config).
        asked_locked: The joints the user asked to lock (to say which the
            report locked besides).
    """
    model = robot.model
    lines = [f"model: {robot.source.kind} {robot.source.name}"]
    files = dict(robot.source.files)
    if len(files) > 1:
        lines.append(f"files read ({len(files)}): {', '.join(sorted(files))}")
    lines.append(f"moving joints ({robot.nv}):")
    header = ("joint", "type", "lower", "upper", "effort", "velocity", "mass [kg]")
    rows = [header]
    for i, name in enumerate(robot.joint_names):
        kind = "continuous" if robot.continuous[i] else _joint_type(robot, i)
        rows.append(
            (
                name,
                kind,
                _number(robot.lower_position_limit[i]),
                _number(robot.upper_position_limit[i]),
                _number(robot.effort_limit[i]),
                _number(robot.velocity_limit[i]),
                f"{model.inertias[i + 1].mass:.4g}",
            )
        )
    widths = [max(len(r[c]) for r in rows) for c in range(len(header))]
    lines += [
        ("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True))).rstrip()
        for r in rows
    ]
    lines.append("  (limits [rad or m], effort [N m or N], velocity [rad/s or m/s]; - : none)")
    frames = [str(f.name) for f in model.frames][1:]
    lines.append(f"frames ({len(frames)}): {', '.join(frames)}")
    lines += _meshes(robot)
    if robot.mimic:
        pairs = ", ".join(f"{j} follows {leader}" for j, leader in robot.mimic.items())
        lines.append(f"mimic joints: {pairs}")
        added = [j for j in robot.source.locked_joints if j not in asked_locked]
        if added:
            lines.append(
                f"  locked here with the joints they follow: {', '.join(added)} (the model "
                "does not load with them moving; the suggested config locks them)"
            )
    for text in robot.model_warnings:
        lines.append(f"warning: {text}")
    lines += ["suggested config:", *(f"  {line}".rstrip() for line in _suggested(robot, path))]
    return "\n".join(lines) + "\n"


def _joint_type(robot: RobotModel, i: int) -> str:
    short = str(robot.model.joints[i + 1].shortname())
    return "prismatic" if "JointModelP" in short else "revolute"


def _meshes(robot: RobotModel) -> list[str]:
    if not robot.urdf_xml:
        return ["meshes: not read for this format (a replay draws a sphere per joint)"]
    from stsmc_pin.meshes import parse_xml

    root = parse_xml(robot.urdf_xml.encode("utf-8"), str(robot.urdf_path))
    found: list[str] = []
    missing: list[str] = []
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        path, _ = resolve_mesh(name, robot.urdf_path.parent, robot.package_dirs)
        (found if path is not None else missing).append(name)
    lines = [f"meshes: {len(set(found))} found, {len(set(missing))} missing"]
    if missing:
        lines.append(f"  missing: {', '.join(sorted(set(missing)))}")
        lines.append(f"  lookup: {MESH_RULE}")
        lines.append(
            "  (a run needs no mesh; a replay draws the collision shape or a sphere instead)"
        )
    return lines


def _suggested(robot: RobotModel, path: str | os.PathLike[str]) -> list[str]:
    source = robot.source
    key = "mjcf" if str(path).lower().endswith(MJCF_SUFFIXES) else "urdf"
    table: dict[str, object] = {key: str(Path(path))}
    if source.package_dirs:
        table["package_dirs"] = list(source.package_dirs)
    if source.locked_joints:
        table["locked_joints"] = list(source.locked_joints)
    if source.xacro_args:
        table["xacro_args"] = dict(source.xacro_args)
    config: dict[str, dict[str, object]] = {"robot": table}
    if all(math.isfinite(x) and x > 0 for x in robot.effort_limit):
        config["simulation"] = {"torque_limit": "urdf"}
    return to_toml(config).splitlines()
