"""Task-space references: a frame's Cartesian path turned into ``q_ref``, ``v_ref``, ``a_ref``.

Two paths of a frame of the model (e.g. the UR5's ``tool0``), both in the
world frame:

- :class:`WaypointPath` (kind ``"cartesian"``): positions [m] at given
  times, with optional orientations (quaternions ``xyzw`` or ``rpy``), joined
  by clamped cubic splines: on the positions, and on the rotation vectors
  relative to the first orientation. The path is C2 and at rest at its first
  and last time, and held before and after. Without orientations the frame
  keeps its initial orientation.
- :class:`CirclePath` (kind ``"circle"``): a circle of given centre, radius
  and normal run at a constant frequency, counter-clockwise about the
  normal, starting at the point of the circle nearest to the frame's initial
  position and keeping the frame's initial orientation.

:class:`TaskSpaceReference` turns a path into a joint reference at the
control rate by differential inverse kinematics with pink, starting from the
initial configuration: at each control sample ``t_k`` one pink step (a QP
with the frame task and the joint position and velocity limits as pink
limits) moves ``q_{k-1}`` toward the pose at ``t_k``, then Gauss-Newton
steps on the frame's pose error polish it (to about 1e-12 m). A pose that
is not reached within ``tolerance`` [m and rad], or only by leaving the
joint position limits or moving faster than the joint velocity limits,
refuses the whole path before anything is simulated, naming the time and
the pose.

Smoothness: the IK samples are joined by a cubic spline in time (SciPy's
``CubicSpline``; clamped for waypoint paths, which rest at both ends), a C2
interpolant: ``q_ref`` passes through every IK sample, and ``v_ref`` and
``a_ref`` are its first and second derivatives, continuous and finite. A task
path that is C2 in time (both paths here are) gives IK samples that lie on
a smooth joint curve, so the spline's derivatives are those of that curve to
within the polish tolerance divided by ``dt^2``.

pink (``pin-pink``) and its QP solver are the optional extra ``task``:
``pip install "stsmc_pin[task]"``. The IK result of a path is kept in a small
cache, so that comparing controllers on one path solves it once.
"""

from __future__ import annotations

import json
import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any, ClassVar, Protocol

import numpy as np
import pinocchio as pin
from pydantic import Field, ValidationInfo, field_validator

from stsmc_pin.errors import MissingDependencyError, ParameterError
from stsmc_pin.fields import (
    NonNegative,
    Point,
    Positive,
    Text,
    Times,
    joint_array,
    parameter,
    point,
    rows,
)
from stsmc_pin.fields import times as check_times
from stsmc_pin.reference import REFERENCES, Reference, ReferenceContext, ReferenceParams
from stsmc_pin.robot import RobotModel
from stsmc_pin.task_space import frame_id, frame_names

#: QP solver pink uses (a qpsolvers name), installed by the ``task`` extra.
QP_SOLVER = "daqp"
#: Default largest accepted pose error of the IK, in m (position) and rad (orientation).
DEFAULT_TOLERANCE = 1e-6
#: Default control rate [Hz] at which the path is solved.
DEFAULT_RATE = 1000.0
#: Pose error [m, rad] at which the Gauss-Newton polish of a sample stops.
_POLISH_TOL = 1e-12
_POLISH_STEPS = 8
#: pink steps allowed to reach the first pose from the initial configuration.
_INITIAL_STEPS = 200
#: Damping of the Gauss-Newton least squares [m^2]: keeps a near-singular step finite.
_DAMPING = 1e-12
#: Slack on the joint velocity limits [relative]: the polish may add round-off.
_VELOCITY_SLACK = 1e-6
#: Slack on the joint position limits [rad or m].
_POSITION_SLACK = 1e-9
_CACHE_SIZE = 8
_CACHE: OrderedDict[str, np.ndarray] = OrderedDict()


def _import_pink() -> Any:
    """The ``pink`` module, or a one-line error saying how to install it."""
    try:
        import pink
        import pink.limits  # noqa: F401  (pink.limits is used through the package)
    except ImportError:
        raise MissingDependencyError(
            'task-space trajectories need pin-pink: pip install "stsmc_pin[task]"'
        ) from None
    return pink


# --------------------------------------------------------------- the paths
class TaskPath(Protocol):
    """A time-parametrised pose of a frame in the world frame.

    Attributes:
        t_start: Time before which the path is at rest [s] (its first pose held).
        t_end: Time after which the path is at rest [s] (its last pose held).
        at_rest_at_ends: Whether the path starts and ends at rest.
    """

    t_start: float
    t_end: float
    at_rest_at_ends: bool

    def poses(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m], shape (N, 3), and rotation matrices, shape (N, 3, 3), at times ``t`` [s]."""
        ...

    def describe(self) -> dict[str, Any]:
        """The path's parameters, plain data."""
        ...


_XYZ = "x, y, z [m] in the world frame"
#: The rows of a task-space path: key to (width, what a row holds).
_ROWS = {
    "positions": (3, _XYZ),
    "orientations": (4, "quaternion x, y, z, w"),
    "rpy": (3, "roll, pitch, yaw [rad]"),
}


def _rows(value: object, name: str, n: int | None = None) -> np.ndarray:
    """``value`` as ``n`` finite rows (any number when None) of the ``name`` key's width."""
    width, what = _ROWS[name]
    return np.array(parameter(name, rows, value, width, what, n), dtype=float)


def _point(value: object, name: str) -> np.ndarray:
    """``value`` as three finite numbers (x, y, z)."""
    return np.array(parameter(name, point, value), dtype=float)


def _times(value: object) -> np.ndarray:
    """Waypoint times [s]: at least 2, finite, >= 0, strictly increasing."""
    return np.array(parameter("times", check_times, value), dtype=float)


def _unwrapped_rotvecs(rotations: np.ndarray) -> np.ndarray:
    """Rotation vectors of ``R_0^T R_i``, each chosen nearest to the previous one.

    A rotation vector is defined up to whole turns about its axis; picking
    the nearest keeps the spline from turning the long way past 180 degrees.
    """
    from scipy.spatial.transform import Rotation

    rel = np.einsum("ji,njk->nik", rotations[0], rotations)
    vecs = Rotation.from_matrix(rel).as_rotvec()
    for i in range(1, len(vecs)):
        angle = float(np.linalg.norm(vecs[i]))
        if angle < 1e-12:
            continue
        axis = vecs[i] / angle
        options = [(angle + 2.0 * math.pi * m) * axis for m in (-2, -1, 0, 1, 2)]
        vecs[i] = min(options, key=lambda v: float(np.linalg.norm(v - vecs[i - 1])))
    return vecs


class WaypointPath:
    """Poses at given times joined by clamped cubic splines, at rest at both ends.

    Args:
        times: Waypoint times [s], at least 2, finite, >= 0, strictly increasing.
        positions: Frame positions in the world frame [m], one row of 3 per time.
        rotations: Orientations, shape (len(times), 3, 3), or None: every
            waypoint keeps ``initial_rotation``.
        initial_rotation: The frame's orientation at the initial
            configuration, used when ``rotations`` is None.
        record: Extra plain data for :meth:`describe` (how the orientations
            were given).

    Raises:
        ParameterError: Too few waypoints, bad times, or rows of the wrong shape.
    """

    at_rest_at_ends = True

    def __init__(
        self,
        times: Sequence[float] | np.ndarray,
        positions: Sequence[Sequence[float]] | np.ndarray,
        rotations: np.ndarray | None = None,
        initial_rotation: np.ndarray | None = None,
        record: dict[str, Any] | None = None,
    ) -> None:
        from scipy.interpolate import CubicSpline  # SciPy loads slowly; only paths need it

        t = _times(times)
        p = _rows(positions, "positions", t.shape[0])
        if rotations is None:
            base = np.eye(3) if initial_rotation is None else np.asarray(initial_rotation)
            rotations = np.broadcast_to(base, (t.shape[0], 3, 3)).copy()
        self.times = t
        self.positions = p
        self.rotations = np.asarray(rotations, dtype=float)
        self.t_start = float(t[0])
        self.t_end = float(t[-1])
        self._record = dict(record or {})
        self._p = CubicSpline(t, p, axis=0, bc_type="clamped")
        self._r = CubicSpline(t, _unwrapped_rotvecs(self.rotations), axis=0, bc_type="clamped")

    def poses(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] and rotation matrices at times ``t`` [s], held outside the waypoints."""
        from scipy.spatial.transform import Rotation

        tc = np.clip(np.asarray(t, dtype=float), self.times[0], self.times[-1])
        rel = Rotation.from_rotvec(self._r(tc)).as_matrix()
        return self._p(tc), np.einsum("ij,njk->nik", self.rotations[0], rel)

    def describe(self) -> dict[str, Any]:
        """Times and positions, plus the orientations as given."""
        return {"times": self.times.tolist(), "positions": self.positions.tolist(), **self._record}


class CirclePath:
    """A circle run at constant speed, keeping one orientation.

    ``p(t) = center + radius (cos(2 pi f t) u + sin(2 pi f t) (n x u))``,
    ``u`` the unit vector from the centre toward the projection of
    ``start`` onto the circle's plane (any direction in the plane if it
    projects onto the centre).

    Args:
        center: Centre of the circle in the world frame [m].
        radius: Radius [m], > 0.
        normal: Normal of the circle's plane (any length > 0); the frame
            turns counter-clockwise about it.
        frequency: Turns per second [Hz], >= 0.
        start: The frame's initial position [m]: the circle starts at its
            point nearest to it.
        rotation: The orientation kept all along (the frame's initial one).
        duration: End of the path [s]: it is at rest (held) after.

    Raises:
        ParameterError: A bad centre, radius, normal, frequency or duration.
    """

    at_rest_at_ends = False
    t_start = 0.0

    def __init__(
        self,
        center: Sequence[float] | np.ndarray,
        radius: float,
        normal: Sequence[float] | np.ndarray,
        frequency: float,
        start: np.ndarray,
        rotation: np.ndarray,
        duration: float,
    ) -> None:
        self.center = _point(center, "center")
        n = _point(normal, "normal")
        if not float(np.linalg.norm(n)) > 0.0:
            raise ParameterError(f"normal: expected a non-zero vector, got {n.tolist()}")
        self.normal = n / np.linalg.norm(n)
        if isinstance(radius, bool) or not (isinstance(radius, int | float) and radius > 0.0):
            raise ParameterError(f"radius: expected a number > 0 [m], got {radius!r}")
        if isinstance(frequency, bool) or not (
            isinstance(frequency, int | float) and math.isfinite(frequency) and frequency >= 0.0
        ):
            raise ParameterError(
                f"frequency: expected a finite number >= 0 [Hz], got {frequency!r}"
            )
        if not (math.isfinite(radius) and math.isfinite(duration) and duration > 0.0):
            raise ParameterError(
                f"radius, duration: expected finite values, duration > 0, got {radius}, {duration}"
            )
        self.radius = float(radius)
        self.frequency = float(frequency)
        self.t_end = float(duration)
        offset = np.asarray(start, dtype=float) - self.center
        in_plane = offset - float(offset @ self.normal) * self.normal
        if np.linalg.norm(in_plane) <= 1e-12 * max(1.0, self.radius):
            # The start is on the axis: every point is nearest; take one, reproducibly.
            axis = np.eye(3)[int(np.argmin(np.abs(self.normal)))]
            in_plane = np.cross(self.normal, axis)
        self.u = in_plane / np.linalg.norm(in_plane)
        self.w = np.cross(self.normal, self.u)
        self.rotation = np.asarray(rotation, dtype=float)

    def poses(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] and rotation matrices at times ``t`` [s] (held after ``t_end``)."""
        tc = np.clip(np.asarray(t, dtype=float), 0.0, self.t_end)
        angle = 2.0 * math.pi * self.frequency * tc
        p = self.center + self.radius * (
            np.cos(angle)[:, None] * self.u + np.sin(angle)[:, None] * self.w
        )
        return p, np.broadcast_to(self.rotation, (tc.shape[0], 3, 3)).copy()

    def describe(self) -> dict[str, Any]:
        """Centre, radius, normal (as unit vector), frequency and duration."""
        return {
            "center": self.center.tolist(),
            "radius": self.radius,
            "normal": self.normal.tolist(),
            "frequency": self.frequency,
            "duration": self.t_end,
        }


def _orientations(
    orientations: object, rpy: object, n: int
) -> tuple[np.ndarray | None, dict[str, Any]]:
    """Rotation matrices from quaternion rows (xyzw) or rpy rows [rad], and their record."""
    if orientations is not None and rpy is not None:
        raise ParameterError("orientations, rpy: give one of them, not both")
    if orientations is not None:
        quat = _rows(orientations, "orientations", n)
        norms = np.linalg.norm(quat, axis=1)
        if np.any(norms < 1e-9):
            i = int(np.argmin(norms))
            raise ParameterError(f"orientations[{i}]: a zero quaternion is no orientation")
        quat = quat / norms[:, None]
        rot = np.array([pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix() for q in quat])
        return rot, {"orientations": quat.tolist()}
    if rpy is not None:
        angles = _rows(rpy, "rpy", n)
        rot = np.array([pin.rpy.rpyToMatrix(*row) for row in angles])
        return rot, {"rpy": angles.tolist()}
    return None, {}


# ------------------------------------------------------------------- the IK
def _pose_text(p: np.ndarray, rot: np.ndarray) -> str:
    rpy = pin.rpy.matrixToRpy(rot)
    return (
        f"position [{', '.join(f'{x:.6g}' for x in p)}] m, "
        f"rpy [{', '.join(f'{x:.6g}' for x in rpy)}] rad"
    )


class _Solver:
    """One pink step plus a Gauss-Newton polish per sample, for one frame of one model."""

    def __init__(self, robot: RobotModel, frame: str, dt: float, tolerance: float) -> None:
        pink = _import_pink()
        # pink stores its limits on the model object: give it a private copy.
        self.model = robot.model.copy()
        self.data = self.model.createData()
        self.fid = frame_id(self.model, frame)
        self.frame = frame
        self.dt = dt
        self.tolerance = tolerance
        self.names = robot.joint_names
        self.pink = pink
        self.task = pink.FrameTask(frame, position_cost=1.0, orientation_cost=1.0)
        self.limits = [
            pink.limits.ConfigurationLimit(self.model),
            pink.limits.VelocityLimit(self.model),
        ]
        self.lower = np.array(self.model.lowerPositionLimit)
        self.upper = np.array(self.model.upperPositionLimit)
        self.bounded = self.upper > self.lower
        velocity = np.array(self.model.velocityLimit)
        self.v_limit = np.where(velocity > 1e-10, velocity, np.inf)

    def pose(self, q: np.ndarray) -> pin.SE3:
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.fid)

    def errors(self, q: np.ndarray, target: pin.SE3) -> tuple[float, float]:
        """Position [m] and orientation [rad] distances of the frame at ``q`` to ``target``."""
        placement = self.pose(q)
        dp = float(np.linalg.norm(placement.translation - target.translation))
        dr = float(np.linalg.norm(pin.log3(placement.rotation.T @ target.rotation)))
        return dp, dr

    def pink_step(self, t: float, q: np.ndarray, target: pin.SE3, dt: float) -> np.ndarray:
        self.task.set_target(target)
        configuration = self.pink.Configuration(self.model, self.data, q, copy_data=False)
        try:
            v = self.pink.solve_ik(
                configuration,
                [self.task],
                dt,
                solver=QP_SOLVER,
                limits=self.limits,
                safety_break=False,
            )
        except self.pink.PinkError as exc:
            raise self.refuse(t, target, f"pink found no IK step ({type(exc).__name__})") from None
        return pin.integrate(self.model, q, v * dt)

    def polish(self, q: np.ndarray, target: pin.SE3) -> np.ndarray:
        for _ in range(_POLISH_STEPS):
            err = pin.log6(self.pose(q).actInv(target)).vector
            if float(np.max(np.abs(err))) < _POLISH_TOL:
                break
            jac = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL)
            step = jac.T @ np.linalg.solve(jac @ jac.T + _DAMPING * np.eye(6), err)
            q = pin.integrate(self.model, q, step)
        return q

    def refuse(self, t: float, target: pin.SE3, why: str) -> ParameterError:
        return ParameterError(
            f"unreachable pose at t = {t:.6g} s: frame '{self.frame}' to "
            f"{_pose_text(target.translation, target.rotation)}, {why}"
        )

    def check(self, t: float, q: np.ndarray, q_prev: np.ndarray | None, target: pin.SE3) -> None:
        """Refuse a sample off the pose by more than the tolerance or outside the limits."""
        dp, dr = self.errors(q, target)
        if not (dp <= self.tolerance and dr <= self.tolerance):
            raise self.refuse(
                t,
                target,
                f"the IK stops {dp:.3g} m and {dr:.3g} rad away (tolerance {self.tolerance:g}; "
                "a joint limit, a singular configuration or out of reach)",
            )
        out = self.bounded & (
            (q < self.lower - _POSITION_SLACK) | (q > self.upper + _POSITION_SLACK)
        )
        if np.any(out):
            j = int(np.flatnonzero(out)[0])
            raise self.refuse(
                t,
                target,
                f"joint '{self.names[j]}' would be at {q[j]:.6g}, outside its limits "
                f"[{self.lower[j]:.6g}, {self.upper[j]:.6g}]",
            )
        if q_prev is not None:
            speed = np.abs(q - q_prev) / self.dt
            fast = speed > self.v_limit * (1.0 + _VELOCITY_SLACK)
            if np.any(fast):
                j = int(np.flatnonzero(fast)[0])
                raise self.refuse(
                    t,
                    target,
                    f"joint '{self.names[j]}' would move at {speed[j]:.4g}, above its "
                    f"velocity limit {self.v_limit[j]:.4g} (rad/s or m/s)",
                )

    def solve(
        self, times: np.ndarray, p: np.ndarray, rot: np.ndarray, q0: np.ndarray
    ) -> np.ndarray:
        """Joint configurations putting the frame on the poses ``(p, rot)`` at ``times``."""
        qs = np.empty((times.shape[0], self.model.nq))
        q = q0.copy()
        # The first pose is reached from the initial configuration (no motion limit
        # applies to where a reference starts: the velocity limit gets 1 s).
        target = pin.SE3(rot[0], p[0])
        for _ in range(_INITIAL_STEPS):
            dp, dr = self.errors(q, target)
            if dp < 1e-9 and dr < 1e-9:
                break
            q = self.pink_step(float(times[0]), q, target, 1.0)
        q = self.polish(q, target)
        self.check(float(times[0]), q, None, target)
        qs[0] = q
        for k in range(1, times.shape[0]):
            target = pin.SE3(rot[k], p[k])
            q = self.polish(self.pink_step(float(times[k]), q, target, self.dt), target)
            self.check(float(times[k]), q, qs[k - 1], target)
            qs[k] = q
        return qs


def _cache_key(robot: RobotModel, frame: str, record: dict[str, Any], extra: list[Any]) -> str:
    return json.dumps(
        [robot.source.to_dict(), robot.joint_names, frame, record, extra], sort_keys=True
    )


# ------------------------------------------------------------ the reference
class TaskSpaceReference:
    """A joint reference that moves a frame along a task path (see the module docstring).

    Args:
        robot: The controller's robot model (its kinematics and joint limits).
        kind: The kind recorded by :meth:`describe` (``"cartesian"``, ``"circle"``).
        frame: The frame that follows the path.
        path: The task path (:class:`WaypointPath` or :class:`CirclePath`).
        q0: Initial configuration [rad or m], where the IK starts.
        rate: Control rate [Hz]: the path is solved every ``1 / rate`` s.
        tolerance: Largest accepted pose error [m and rad].

    Attributes:
        nv: Number of joints.
        frame: The frame's name.
        path: The task path.
        t: The IK sample times [s], shape (N,).
        q: The IK samples [rad or m], shape (N, nv): forward kinematics of
            row k puts the frame on the path's pose at ``t[k]``.

    Raises:
        ParameterError: Unknown frame (the message lists the frames), bad
            rate or tolerance, or an unreachable pose (its time and pose).
        MissingDependencyError: pink is not installed.
    """

    def __init__(
        self,
        robot: RobotModel,
        kind: str,
        frame: str,
        path: TaskPath,
        q0: np.ndarray,
        rate: float,
        tolerance: float,
    ) -> None:
        from scipy.interpolate import CubicSpline

        _import_pink()  # even when the cache holds the path: the same error either way
        self.nv = robot.nv
        self.frame = frame
        self.path = path
        record = {"kind": kind, "frame": frame, **path.describe()}
        record.update({"q0": q0.tolist(), "rate": rate, "tolerance": tolerance})
        self._record = record
        dt = 1.0 / rate
        # The control grid over the path's motion; before and after, the reference holds.
        k0 = int(math.floor(path.t_start * rate + 1e-9))
        k1 = max(int(math.ceil(path.t_end * rate - 1e-9)), k0 + 1)
        t = np.arange(k0, k1 + 1) * dt
        key = _cache_key(robot, frame, record, [q0.tolist(), rate, tolerance, int(t.shape[0])])
        qs = _CACHE.get(key)
        if qs is None:
            p, rot = path.poses(t)
            qs = _Solver(robot, frame, dt, tolerance).solve(t, p, rot, q0)
            qs.setflags(write=False)
            _CACHE[key] = qs
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.popitem(last=False)
        else:
            _CACHE.move_to_end(key)
        self.t = t
        self.q = qs
        self._dt = dt
        self._k0 = k0
        self._spline = CubicSpline(
            t, qs, axis=0, bc_type="clamped" if path.at_rest_at_ends else "not-a-knot"
        )
        self._vq = self._spline(t, 1)
        self._aq = self._spline(t, 2)
        self._q_out = np.empty(self.nv)
        self._v_out = np.empty(self.nv)
        self._a_out = np.empty(self.nv)

    def sample_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference at times ``t`` [s], shape (N,); new arrays of shape (N, nv).

        On the IK's time grid the values are the IK samples and the spline's
        derivatives there; between samples, the spline. Before the first and
        after the last sample the reference holds, at rest.
        """
        t = np.asarray(t, dtype=float)
        x = t / self._dt
        k = np.rint(x).astype(np.int64) - self._k0
        last = self.t.shape[0] - 1
        on_grid = (np.abs(x - np.rint(x)) < 1e-6) & (k >= 0) & (k <= last)
        idx = np.clip(k, 0, last)
        q = self.q[idx].copy()
        v = self._vq[idx].copy()
        a = self._aq[idx].copy()
        inside = ~on_grid & (t > self.t[0]) & (t < self.t[-1])
        if np.any(inside):
            q[inside] = self._spline(t[inside])
            v[inside] = self._spline(t[inside], 1)
            a[inside] = self._spline(t[inside], 2)
        outside = ~on_grid & ~inside
        if np.any(outside):
            q[outside] = self.q[np.where(t[outside] <= self.t[0], 0, last)]
            v[outside] = 0.0
            a[outside] = 0.0
        return q, v, a

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference at time ``t`` [s]; see :meth:`stsmc_pin.reference.Reference.sample`."""
        q, v, a = self.sample_many(np.array([t]))
        self._q_out[:] = q[0]
        self._v_out[:] = v[0]
        self._a_out[:] = a[0]
        return self._q_out, self._v_out, self._a_out

    def describe(self) -> dict[str, Any]:
        """Plain-data record: ``kind``, ``frame``, the path's parameters, ``q0``, ``rate``, ``tolerance``."""
        return dict(self._record)


def _initial_pose(robot: RobotModel, frame: str, q0: np.ndarray) -> pin.SE3:
    model = robot.model
    data = model.createData()
    fid = frame_id(model, frame)
    pin.forwardKinematics(model, data, q0)
    return pin.updateFramePlacement(model, data, fid).copy()


def _common(
    robot: RobotModel, frame: object, q0: object, rate: object, tolerance: object
) -> tuple[str, np.ndarray, float, float]:
    if not isinstance(frame, str):
        raise ParameterError(f"frame: expected the name of a frame of the model, got {frame!r}")
    frame_id(robot.model, frame)
    q_init = robot.home() if q0 is None else joint_array(q0, robot.nv, "q0")
    for name, value in (("rate", rate), ("tolerance", tolerance)):
        if isinstance(value, bool) or not (
            isinstance(value, int | float) and math.isfinite(value) and value > 0.0
        ):
            raise ParameterError(f"{name}: expected a finite number > 0, got {value!r}")
    return frame, q_init, float(rate), float(tolerance)  # type: ignore[arg-type]


def cartesian_reference(
    robot: RobotModel,
    frame: str,
    times: Sequence[float] | np.ndarray,
    positions: Sequence[Sequence[float]] | np.ndarray,
    orientations: Sequence[Sequence[float]] | np.ndarray | None = None,
    rpy: Sequence[Sequence[float]] | np.ndarray | None = None,
    q0: Sequence[float] | np.ndarray | None = None,
    rate: float = DEFAULT_RATE,
    tolerance: float = DEFAULT_TOLERANCE,
) -> TaskSpaceReference:
    """Joint reference moving ``frame`` through Cartesian waypoints (kind ``"cartesian"``).

    Args:
        robot: The controller's robot model.
        frame: A frame of the model, e.g. ``"tool0"`` on the UR5.
        times: Waypoint times [s], at least 2, >= 0, strictly increasing.
        positions: Frame positions in the world frame [m], one ``[x, y, z]`` per time.
        orientations: Optional orientations, one quaternion ``[x, y, z, w]``
            per time (normalised here).
        rpy: Optional orientations instead, one ``[roll, pitch, yaw]`` [rad]
            per time (``R = Rz(yaw) Ry(pitch) Rx(roll)``, as URDF).
        q0: Initial configuration [rad or m] (default ``robot.home()``).
        rate: Control rate [Hz].
        tolerance: Largest accepted pose error [m and rad].

    Without ``orientations`` or ``rpy`` the frame keeps its orientation at ``q0``.

    Raises:
        ParameterError: As :class:`TaskSpaceReference`, or bad waypoints.
        MissingDependencyError: pink is not installed.
    """
    frame, q_init, rate, tolerance = _common(robot, frame, q0, rate, tolerance)
    rotations, given = _orientations(orientations, rpy, _times(times).shape[0])
    start = _initial_pose(robot, frame, q_init)
    path = WaypointPath(times, positions, rotations, start.rotation, given)
    return TaskSpaceReference(robot, "cartesian", frame, path, q_init, rate, tolerance)


def circle_reference(
    robot: RobotModel,
    frame: str,
    center: Sequence[float] | np.ndarray,
    radius: float,
    normal: Sequence[float] | np.ndarray = (0.0, 0.0, 1.0),
    frequency: float = 0.5,
    duration: float = 5.0,
    q0: Sequence[float] | np.ndarray | None = None,
    rate: float = DEFAULT_RATE,
    tolerance: float = DEFAULT_TOLERANCE,
) -> TaskSpaceReference:
    """Joint reference moving ``frame`` around a circle (kind ``"circle"``).

    Args:
        robot: The controller's robot model.
        frame: A frame of the model, e.g. ``"panda_hand"``.
        center: Centre in the world frame [m].
        radius: Radius [m], > 0.
        normal: Normal of the circle's plane; the frame turns counter-clockwise about it.
        frequency: Turns per second [Hz], >= 0.
        duration: How long the path is solved for [s] (the run's duration);
            the reference holds its last sample after.
        q0: Initial configuration [rad or m] (default ``robot.home()``).
        rate: Control rate [Hz].
        tolerance: Largest accepted pose error [m and rad].

    The circle starts at its point nearest to the frame's position at
    ``q0`` and keeps the frame's orientation at ``q0``.

    Raises:
        ParameterError: As :class:`TaskSpaceReference`, or a bad circle.
        MissingDependencyError: pink is not installed.
    """
    frame, q_init, rate, tolerance = _common(robot, frame, q0, rate, tolerance)
    start = _initial_pose(robot, frame, q_init)
    if isinstance(duration, bool) or not isinstance(duration, int | float):
        raise ParameterError(f"duration: expected a number > 0 [s], got {duration!r}")
    path = CirclePath(
        center, radius, normal, frequency, start.translation, start.rotation, float(duration)
    )
    return TaskSpaceReference(robot, "circle", frame, path, q_init, rate, tolerance)


# ------------------------------------------------------------- the kinds


class _TaskParams(ReferenceParams):
    """Keys shared by the task-space kinds; solved from ``initial_q`` at the control rate."""

    default_blend: ClassVar[float] = 0.0
    needs_robot: ClassVar[bool] = True

    frame: Text | None = Field(None, description="a frame of the model, e.g. tool0 (required)")
    tolerance: Positive = Field(
        DEFAULT_TOLERANCE, description="[m and rad] largest accepted pose error"
    )

    def _robot(self, ctx: ReferenceContext) -> RobotModel:
        if ctx.robot is None:
            raise ParameterError(
                f"reference '{self.kind}': needs the robot (make_reference('{self.kind}', robot, ...)), "
                "not its number of joints"
            )
        if self.frame is None:
            raise ParameterError(
                f"frame: required for kind '{self.kind}'; frames: {', '.join(frame_names(ctx.robot.model))}"
            )
        return ctx.robot

    def _run(self, ctx: ReferenceContext) -> dict[str, Any]:
        run: dict[str, Any] = {"q0": ctx.q0}
        if ctx.rate is not None:
            run["rate"] = ctx.rate
        return run


@REFERENCES.register("cartesian")
class CartesianParams(_TaskParams):
    """:func:`cartesian_reference`: the frame through Cartesian waypoints, at rest at the ends."""

    times: Times = Field(description="[s], at least 2, increasing")
    positions: list[list[float]] = Field(description=f"[m], one [{_XYZ}] per time")
    orientations: list[list[float]] | None = Field(
        None, description="one quaternion [x, y, z, w] per time (default: the initial one)"
    )
    rpy: list[list[float]] | None = Field(
        None, description="[rad] one [roll, pitch, yaw] per time, instead of orientations"
    )

    @field_validator("positions", "orientations", "rpy", mode="before")
    @classmethod
    def _check_rows(cls, value: object, info: ValidationInfo) -> list[list[float]]:
        n = len(info.data["times"]) if "times" in info.data else None
        width, what = _ROWS[str(info.field_name)]
        return rows(value, width, what, n)

    def build(self, ctx: ReferenceContext) -> Reference:
        robot = self._robot(ctx)
        return cartesian_reference(
            robot,
            str(self.frame),
            self.times,
            self.positions,
            self.orientations,
            self.rpy,
            tolerance=self.tolerance,
            **self._run(ctx),
        )


@REFERENCES.register("circle")
class CircleParams(_TaskParams):
    """:func:`circle_reference`: the frame around a circle from its nearest point."""

    center: Point = Field(description="[m] in the world frame")
    radius: Positive = Field(description="[m]")
    normal: Point = Field([0.0, 0.0, 1.0], description="normal of the circle's plane")
    frequency: NonNegative = Field(0.5, description="[Hz] turns per second")

    def build(self, ctx: ReferenceContext) -> Reference:
        robot = self._robot(ctx)
        run = self._run(ctx)
        if ctx.duration is not None:
            run["duration"] = ctx.duration
        return circle_reference(
            robot,
            str(self.frame),
            self.center,
            self.radius,
            self.normal,
            self.frequency,
            tolerance=self.tolerance,
            **run,
        )
