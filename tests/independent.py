"""The paper's arm, the BF-STA law and a closed loop, written afresh from docs/theory.md.

An oracle for the tests that shares no code with the package: it imports
nothing from ``stsmc_pin``. Every formula is the one the theory page states
(section numbers below), written the plain way: numpy over the joints,
``np.where`` for the branches, the positive root of the implicit step's
quadratic from the textbook formula refined by Newton steps (the package
uses a cancellation-free rewrite), the 2-link dynamics in closed form with
the joint effects of section 1 (damping, tanh-smoothed Coulomb friction,
armature), the actuator limits of section 5b (the request scaled into the
torque box by the largest feasible factor found from each joint's interval,
the conditioned STA integral, the held gain schedule), and a classic RK4 of
its own (or SciPy's DOP853 per control period, for the adaptive plant).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

# ------------------------------------------------------------ 1. the 2-link arm
M1, M2, R1, R2, GRAVITY = 10.0, 1.0, 1.0, 1.0, 9.8


def two_link_terms(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M(q)``, Christoffel ``C(q, v)`` and ``G(q)`` of the paper's arm, in closed form."""
    a22 = M2 * R2**2
    a12 = a22 + M2 * R1 * R2 * math.cos(q[1])
    a11 = (M1 + M2) * R1**2 + 2.0 * a12 - a22
    h = M2 * R1 * R2 * math.sin(q[1])
    M = np.array([[a11, a12], [a12, a22]])
    C = np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])
    g2 = M2 * R2 * GRAVITY * math.cos(q[0] + q[1])
    G = np.array([(M1 + M2) * R1 * GRAVITY * math.cos(q[0]) + g2, g2])
    return M, C, G


@dataclass(frozen=True)
class JointEffects:
    """Per-joint damping ``d`` [N m s/rad], Coulomb friction ``f`` [N m], armature ``I_a`` [kg m^2].

    The plant of section 1: ``(M + diag(I_a)) a + C v + G + d v + f tanh(v / v_s) = tau``.
    """

    damping: tuple[float, float] = (0.0, 0.0)
    friction: tuple[float, float] = (0.0, 0.0)
    armature: tuple[float, float] = (0.0, 0.0)
    v_s: float = 0.01


RIGID = JointEffects()


def two_link_accel(
    q0: float,
    q1: float,
    v0: float,
    v1: float,
    t0: float,
    t1: float,
    fx: JointEffects = RIGID,
) -> tuple[float, float]:
    """``a`` of the 2-link arm with joint effects ``fx``, scalars in and out (the RK4's hot path)."""
    c1, s1 = math.cos(q1), math.sin(q1)
    a22 = M2 * R2 * R2
    a12 = a22 + M2 * R1 * R2 * c1
    a11 = (M1 + M2) * R1 * R1 + 2.0 * a12 - a22 + fx.armature[0]
    a22 += fx.armature[1]
    h = M2 * R1 * R2 * s1
    g2 = M2 * R2 * GRAVITY * math.cos(q0 + q1)
    g1 = (M1 + M2) * R1 * GRAVITY * math.cos(q0) + g2
    loss0 = fx.damping[0] * v0 + fx.friction[0] * math.tanh(v0 / fx.v_s)
    loss1 = fx.damping[1] * v1 + fx.friction[1] * math.tanh(v1 / fx.v_s)
    r0 = t0 - (-h * v1 * v0 - h * (v0 + v1) * v1) - g1 - loss0
    r1 = t1 - h * v0 * v0 - g2 - loss1
    det = a11 * a22 - a12 * a12
    return (a22 * r0 - a12 * r1) / det, (a11 * r1 - a12 * r0) / det


# ------------------------------------------------------------ 2-5. the law
def sig(x: np.ndarray, a: float | np.ndarray) -> np.ndarray:
    """``|x|^a sign(x)``."""
    return np.abs(x) ** a * np.sign(x)


@dataclass
class Schedule:
    """``k = rho t + zeta`` before the switch, ``eps b / (eps - |s|)`` after (section 4)."""

    rho: np.ndarray
    zeta: np.ndarray
    b: np.ndarray
    eps: np.ndarray


@dataclass
class Law:
    """Every parameter of the sliding-mode STA controllers (sections 2-5), per joint.

    ``k1``/``k2`` are Schedules (BF-STA) or arrays (constant gains).
    """

    surface: str  # "terminal" or "nonsingular"
    beta: np.ndarray
    p: np.ndarray  # alpha (terminal) or gamma (non-singular)
    floor: np.ndarray  # e_min (terminal) or de_min (non-singular)
    k1: Schedule | np.ndarray
    k2: Schedule | np.ndarray
    t1: float = 0.5
    mode: str = "latch"
    delta: float = 0.01
    discretization: str = "implicit"
    delay_compensation: bool = False
    w0: np.ndarray | float = 0.0
    tau_max: np.ndarray | None = None  # section 5b; None: no limit


def paper_law(nv: int = 2, **changes: object) -> Law:
    """The paper's preset as docs/theory.md lists it (parameter set 1 on every joint)."""
    beta = np.array([17.0] + [20.0] * (nv - 1))
    law = Law(
        surface="terminal",
        beta=beta,
        p=np.full(nv, 0.9),
        floor=np.full(nv, 1e-6),
        k1=Schedule(*(np.full(nv, x) for x in (7000.0, 1.0, 600.0, 0.1))),
        k2=Schedule(*(np.full(nv, x) for x in (500.0, 5.0, 100.0, 0.1))),
    )
    for name, value in changes.items():
        setattr(law, name, value)
    return law


def surface(law: Law, e: np.ndarray, de: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``s`` and the terms of ``a = a_d + a_eq + b_in u`` (section 2)."""
    if law.surface == "terminal":
        alpha = law.p
        s = de + law.beta * sig(e, alpha)
        a_eq = -law.beta * alpha * np.maximum(np.abs(e), law.floor) ** (alpha - 1.0) * de
        return s, a_eq, np.ones_like(s)
    gamma = law.p
    s = e + sig(de, gamma) / law.beta
    a_eq = -(law.beta / gamma) * sig(de, 2.0 - gamma)
    b_in = (law.beta / gamma) * np.maximum(np.abs(de), law.floor) ** (1.0 - gamma)
    return s, a_eq, b_in


@dataclass
class GainState:
    """Per-joint switch flags and clamp counts of a schedule."""

    nv: int
    switched: np.ndarray = field(init=False)
    clamp_hit: np.ndarray = field(init=False)
    clamp_count: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.switched = np.zeros(self.nv, dtype=bool)
        self.clamp_hit = np.zeros(self.nv, dtype=bool)
        self.clamp_count = np.zeros(self.nv, dtype=np.int64)


def gains(law: Law, state: GainState, t: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``k1, k2`` at ``(t, s)``; updates the switch flags and the clamp counts (section 4)."""
    if not isinstance(law.k1, Schedule) or not isinstance(law.k2, Schedule):
        return np.broadcast_to(law.k1, s.shape).copy(), np.broadcast_to(law.k2, s.shape).copy()
    a = np.abs(s)
    eps_sw = np.minimum(law.k1.eps, law.k2.eps)
    if law.mode == "latch":
        now = (t >= law.t1) & (a < eps_sw)
    elif law.mode == "time":
        now = np.full(s.shape, t >= law.t1)
    else:  # event
        now = a <= eps_sw / 2
    state.switched = state.switched | now
    out = []
    for sched in (law.k1, law.k2):
        ramp = sched.rho * t + sched.zeta
        clamped = np.minimum(a, (1.0 - law.delta) * sched.eps)
        barrier = sched.eps * sched.b / (sched.eps - clamped)
        out.append(np.where(state.switched, barrier, ramp))
    state.clamp_hit = state.switched & (a > (1.0 - law.delta) * eps_sw)
    state.clamp_count += state.clamp_hit
    return out[0], out[1]


def explicit_step(s, w, h, k1, k2):
    """Forward Euler (section 5): ``(u, w_next)``."""
    return -k1 * sig(s, 0.5) + w, w - h * k2 * np.sign(s)


def implicit_step(s, w, h, k1, k2, d=0.0):
    """Backward Euler (section 5), solved as the theory page states: ``(s+, u, w_next, sigma)``.

    ``x = sqrt|s+|`` is the positive root of ``x^2 + h k1 x + h^2 k2 - |z| = 0``,
    taken from the textbook formula and polished by Newton steps.
    """
    s, w, k1, k2, d = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (s, w, k1, k2, d)))
    z = s + h * (w + d)
    thr = h * h * k2
    inner = np.abs(z) <= thr
    c = np.abs(z) - thr
    p = h * k1
    x = np.where(inner, 0.0, (-p + np.sqrt(p * p + 4.0 * np.maximum(c, 0.0))) / 2.0)
    for _ in range(3):
        f = x * x + p * x - c
        x = np.where(inner, 0.0, np.maximum(x - f / np.maximum(2.0 * x + p, 1e-300), 0.0))
    s_next = np.sign(z) * x * x
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma = np.where(inner, np.where(thr > 0, z / thr, 0.0), np.sign(z))
    w_next = w - h * k2 * sigma
    u = -k1 * np.sign(z) * x + w_next
    return s_next, u, w_next, sigma


def scale_into_box(
    M0: np.ndarray, nle0: np.ndarray, a: np.ndarray, tau_max: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Section 5b, step 3: ``(a_sat, tau_sat, lam)`` for a request ``a`` whose torque leaves the box.

    ``tau(lam) = nle0 + lam M0 a`` is within the bounds on an interval of
    ``lam`` per joint; ``lam`` is the largest number in [0, 1] that every
    joint's interval holds. When there is none (holding still is outside the
    box and no point of the segment is in it), ``nle0`` is clipped and
    ``a_sat`` is the acceleration that torque gives.
    """
    slope = M0 @ a  # d tau / d lam
    with np.errstate(divide="ignore", invalid="ignore"):
        ends = np.stack([(-tau_max - nle0) / slope, (tau_max - nle0) / slope])
    flat = slope == 0.0  # constant torque: all of [0, 1] or nothing
    inside = np.abs(nle0) <= tau_max
    lo = np.where(flat, np.where(inside, 0.0, np.inf), ends.min(axis=0))
    hi = np.where(flat, np.where(inside, 1.0, -np.inf), ends.max(axis=0))
    low, lam = max(0.0, float(lo.max())), min(1.0, float(hi.min()))
    if lam < low:
        tau_sat = np.clip(nle0, -tau_max, tau_max)
        return np.linalg.solve(M0, tau_sat - nle0), tau_sat, 0.0
    return lam * a, nle0 + lam * slope, lam


def conditioned_integral(w: np.ndarray, u_sat: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Section 5b, step 4: ``w + clip(u_sat - w, -step, step)``."""
    return w + np.clip(u_sat - w, -step, step)


class PlainController:
    """The sampled sliding-mode STA controller of sections 3-5b, in plain numpy.

    After :meth:`step`, ``limited`` says whether the torque was limited (5b
    step 2), ``infeasible`` whether no point from holding still to the
    request was in the box,
    and ``held`` whether the gains were held at this sample (5b step 5).
    """

    def __init__(self, law: Law, nv: int, h: float) -> None:
        self.law, self.nv, self.h = law, nv, h
        self.reset()

    def reset(self) -> None:
        nv = self.nv
        self.gain_state = GainState(nv)
        self.w = np.broadcast_to(np.asarray(self.law.w0, dtype=float), (nv,)).copy()
        self.u = np.zeros(nv)  # u_(k-1) at the start of a step
        self.u_prev = np.zeros(nv)  # u_(k-2)
        self.s_prev: np.ndarray | None = None
        self.s = self.k1 = self.k2 = np.zeros(nv)
        self.t0: float | None = None  # the schedule runs on t - t0 - h n_held
        self.n_held = 0
        self.limited = self.infeasible = self.held = False

    def step(self, t, q, v, q_ref, v_ref, a_ref, M0, nle0) -> np.ndarray:
        """``tau = M0 (a_ref + a_eq + b_in u) + nle0`` (section 3) at sample time ``t``."""
        law, h = self.law, self.h
        s, a_eq, b_in = surface(law, q - q_ref, v - v_ref)
        u_last, u_before = self.u, self.u_prev
        d = np.zeros(self.nv)
        if law.discretization == "implicit-dc" and self.s_prev is not None:
            applied = u_before if law.delay_compensation else u_last
            d = (s - self.s_prev) / h - applied
        s0 = s
        if law.delay_compensation:
            s0 = s + h * u_last + (h * d if law.discretization == "implicit-dc" else 0.0)
        if self.t0 is None:
            self.t0 = t
        self.held = self.limited  # the torque was limited at the last sample
        if self.held:
            k1, k2 = self.k1, self.k2
            self.n_held += 1
            self.gain_state.clamp_hit = np.zeros(self.nv, dtype=bool)  # not evaluated
        else:
            k1, k2 = gains(law, self.gain_state, t - self.t0 - h * self.n_held, s0)
        if law.discretization == "explicit":
            u, w = explicit_step(s0, self.w, h, k1, k2)
        else:
            _, u, w, _ = implicit_step(s0, self.w, h, k1, k2, d)
        a = a_ref + a_eq + b_in * u
        tau = M0 @ a + nle0
        tau_max = law.tau_max
        self.limited = tau_max is not None and bool(np.any(np.abs(tau) > tau_max))
        self.infeasible = False
        if self.limited:
            assert tau_max is not None
            a_sat, tau, lam = scale_into_box(M0, nle0, a, tau_max)
            self.infeasible = lam == 0.0 and bool(np.any(np.abs(nle0) > tau_max))
            u = u + (a_sat - a) / b_in  # the rate the limited torque gives
            w = conditioned_integral(self.w, u, h * k2)
        self.u_prev, self.u, self.w = u_last, u, w
        self.s_prev, self.s, self.k1, self.k2 = s, s, k1, k2
        return tau


# ------------------------------------------------------------ 6. the paper's case
def paper_reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``q_d = [sin(pi t), cos(pi t)]`` and its two derivatives."""
    c, s = math.cos(math.pi * t), math.sin(math.pi * t)
    w = math.pi
    return np.array([s, c]), w * np.array([c, -s]), -(w * w) * np.array([s, c])


Disturbance = Callable[[float], tuple[float, float]]


def paper_disturbance(t: float) -> tuple[float, float]:
    """``[sin(20 / (pi t)), cos(20 / (pi t))]`` [N m], the argument held for ``t < 1 ms``."""
    arg = 20.0 / (math.pi * max(t, 1e-3))
    return math.sin(arg), math.cos(arg)


def sine_disturbance(amplitude: float, frequency: float) -> Disturbance:
    """``amplitude sin(2 pi frequency t)`` on every joint [N m]."""

    def tau_d(t: float) -> tuple[float, float]:
        x = amplitude * math.sin(2.0 * math.pi * frequency * t)
        return x, x

    return tau_d


def paper_closed_loop(
    law: Law,
    duration: float = 5.0,
    rate: float = 1000.0,
    substeps: int = 10,
    effects: JointEffects = RIGID,
    disturbance: Disturbance = paper_disturbance,
    integrator: str = "rk4",
) -> dict[str, np.ndarray]:
    """The paper's case: the plain controller on the closed-form arm, the torque held.

    The controller's model is the rigid arm; the plant has the joint
    ``effects`` and clips its torque to ``law.tau_max`` (section 6). The
    plant is integrated with ``substeps`` classic RK4 steps per period
    (``integrator = "rk4"``), or by SciPy's DOP853 at a 1e-12 tolerance per
    period (``"dop853"``).

    Returns the logs ``t, q, v, tau, s, k1, k2`` at the control samples, as
    the package's ``Result`` holds them, and ``limited``, ``infeasible``,
    ``held`` (bool per sample).
    """
    dt = 1.0 / rate
    hp = dt / substeps
    n = int(round(duration / dt)) + 1
    ctrl = PlainController(law, 2, dt)
    q, v = [0.0, 0.0], [0.0, 0.0]
    log = {k: np.zeros((n, 2)) for k in ("q", "v", "tau", "s", "k1", "k2")}
    flags = {k: np.zeros(n, dtype=bool) for k in ("limited", "infeasible", "held")}
    for k in range(n):
        t = k * dt
        qa, va = np.array(q), np.array(v)
        M, C, G = two_link_terms(qa, va)
        tau = ctrl.step(t, qa, va, *paper_reference(t), M, C @ va + G)
        if law.tau_max is not None:
            tau = np.clip(tau, -law.tau_max, law.tau_max)
        for name, value in (("q", qa), ("v", va), ("tau", tau), ("s", ctrl.s)):
            log[name][k] = value
        log["k1"][k], log["k2"][k] = ctrl.k1, ctrl.k2
        for name in flags:
            flags[name][k] = getattr(ctrl, name)
        if k == n - 1:
            break
        if integrator == "dop853":
            q, v = _dop853_period(q, v, t, dt, tau, effects, disturbance)
        else:
            q, v = _rk4_period(q, v, t, hp, substeps, tau, effects, disturbance)
    log["t"] = np.arange(n) * dt
    return {**log, **flags}


def _rk4_period(q, v, t, hp, substeps, tau, fx, disturbance):
    """``substeps`` classic RK4 steps of ``hp`` with ``tau`` held, the disturbance at the stages."""
    t0, t1 = float(tau[0]), float(tau[1])
    (q0, q1), (v0, v1) = q, v
    for j in range(substeps):
        ts = t + j * hp
        d0 = disturbance(ts)
        dm = disturbance(ts + 0.5 * hp)
        d1 = disturbance(ts + hp)
        a1 = two_link_accel(q0, q1, v0, v1, t0 + d0[0], t1 + d0[1], fx)
        b = 0.5 * hp
        a2 = two_link_accel(
            q0 + b * v0, q1 + b * v1, v0 + b * a1[0], v1 + b * a1[1], t0 + dm[0], t1 + dm[1], fx
        )
        qb0, qb1 = q0 + b * (v0 + b * a1[0]), q1 + b * (v1 + b * a1[1])
        vb0, vb1 = v0 + b * a2[0], v1 + b * a2[1]
        a3 = two_link_accel(qb0, qb1, vb0, vb1, t0 + dm[0], t1 + dm[1], fx)
        qc0, qc1 = q0 + hp * vb0, q1 + hp * vb1
        vc0, vc1 = v0 + hp * a3[0], v1 + hp * a3[1]
        a4 = two_link_accel(qc0, qc1, vc0, vc1, t0 + d1[0], t1 + d1[1], fx)
        # x' = [v, a]: the stage velocities are the stage states' v.
        q0 += hp / 6.0 * (v0 + 2.0 * (v0 + b * a1[0]) + 2.0 * vb0 + vc0)
        q1 += hp / 6.0 * (v1 + 2.0 * (v1 + b * a1[1]) + 2.0 * vb1 + vc1)
        v0 += hp / 6.0 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
        v1 += hp / 6.0 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
    return [q0, q1], [v0, v1]


def _dop853_period(q, v, t, dt, tau, fx, disturbance):
    """One control period with ``tau`` held, by SciPy's DOP853 at a 1e-12 tolerance."""
    t0, t1 = float(tau[0]), float(tau[1])

    def rhs(ts: float, x: np.ndarray) -> list[float]:
        d = disturbance(ts)
        a = two_link_accel(x[0], x[1], x[2], x[3], t0 + d[0], t1 + d[1], fx)
        return [x[2], x[3], a[0], a[1]]

    sol = solve_ivp(rhs, (t, t + dt), [*q, *v], method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success, sol.message
    x = sol.y[:, -1]
    return [float(x[0]), float(x[1])], [float(x[2]), float(x[3])]
