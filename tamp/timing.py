"""Time the checked paths for a real Franka: jerk-limited, sampled at its 1 kHz control rate.

A path of waypoints is cut into curves run from rest to rest.  Within a curve
the waypoints are joined by a natural cubic spline when it keeps within
ON_PATH_TOL_RAD of the checked straight segments on every joint; a corner
that would pull it further away ends the curve (an RRT path's sharp corners
become stops, a straight Cartesian move's gently curving IK samples one
smooth run), and a curve of two waypoints is exactly its segment.  Ruckig
then times the arc length s along each curve from rest to rest, jerk-limited,
with bounds on s' s'' s''' that keep every joint's velocity, acceleration and
jerk within TIMING_SHARE of the robot's limits:
q' = dq/ds s',  q'' = d2q/ds2 s'^2 + dq/ds s'',  q''' = d3q/ds3 s'^3 + 3 d2q/ds2 s' s'' + dq/ds s'''.
The gripper moves while the arm holds still.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from core.defaults import ON_PATH_TOL_RAD, TIMING_SHARE
from scenes.panda import FINGER_OPEN
from scenes.robots import CONTROL_DT, PANDA, Robot

SAMPLE_DT = CONTROL_DT      # one sample a control cycle: what libfranka is sent
GRIPPER_S = 0.4             # closing or opening, arm still
SETTLE_S = 0.15             # after each gripper move
FINGER_CLOSED = 0.0         # commanded finger position when squeezing (the object stops the pads)
_DEVIATION_SAMPLES = 12     # spline samples a knot interval, for its distance from the chord
DEVIATION_SHARE = 0.9       # of the tolerance, at those samples (the curve between them strayed up to 0.4 % further)


@dataclass
class Trajectory:
    """Samples every SAMPLE_DT of the commanded motion: arm q, v, a (rad, rad/s, rad/s^2) and each finger (m)."""
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    gripper: np.ndarray
    events: list = field(default_factory=list)    # (time, "close" | "open")
    segments: list = field(default_factory=list)  # (name, t_start, t_end)

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0


def interval(breaks: np.ndarray, x: np.ndarray) -> np.ndarray:
    """For each x, the index k of the interval [breaks[k], breaks[k + 1]) it lies in (the first or last one
    outside the breaks)."""
    return np.clip(np.searchsorted(breaks, x, side="right") - 1, 0, len(breaks) - 2)


class NaturalCubic:
    """The natural cubic spline through `points` (N, dof) at `knots` (N,): scipy's CubicSpline(bc_type="natural"),
    whose import (scipy.interpolate) costs 0.4 s of every plan, and Drake's PiecewisePolynomial evaluates 1 kHz
    samples ~7x slower.  Zero second derivative at both ends; the second derivatives M at the knots solve
    h[k-1] M[k-1] + 2 (h[k-1] + h[k]) M[k] + h[k] M[k+1] = 6 (slope[k] - slope[k-1])."""

    def __init__(self, knots: np.ndarray, points: np.ndarray):
        self.knots = np.asarray(knots, float)
        y = np.asarray(points, float)
        h = np.diff(self.knots)
        slope = np.diff(y, axis=0) / h[:, None]
        n = len(h)
        m = np.zeros_like(y)
        if n > 1:
            a = np.diag(2.0 * (h[:-1] + h[1:])) + np.diag(h[1:-1], 1) + np.diag(h[1:-1], -1)
            m[1:-1] = np.linalg.solve(a, 6.0 * np.diff(slope, axis=0))
        b = slope - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0
        c = (m[1:] - m[:-1]) / (6.0 * h[:, None])
        # per interval, q(t) = y + b t + m/2 t^2 + c t^3 and its derivatives, highest power first (Horner)
        self.coefficients = [np.stack(p, axis=1) for p in ((c, m[:-1] / 2.0, b, y[:-1]), (3.0 * c, m[:-1], b),
                                                          (6.0 * c, m[:-1]), (6.0 * c,))]

    def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        return self.derivatives(s, (order,))[0]

    def derivatives(self, s: np.ndarray, orders=(0, 1, 2)) -> list[np.ndarray]:
        """The `orders`-th derivatives at each s, the interval lookup shared."""
        k = interval(self.knots, s)
        t = (s - self.knots[k])[:, None]
        out = []
        for order in orders:
            coefficients = self.coefficients[order][k]         # (len(s), powers, dof)
            value = coefficients[:, 0].copy()
            for power in range(1, coefficients.shape[1]):
                value *= t
                value += coefficients[:, power]
            out.append(value)
        return out


class Curve:
    """One rest-to-rest run along a path: q(s) over its joint-space arc length s in [0, length]."""

    def __init__(self, points):
        self.points = np.array(points, float)
        self.knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))])
        self.length = float(self.knots[-1])
        self.spline = NaturalCubic(self.knots, self.points) if len(self.points) > 2 else None
        # a straight curve's dq/ds, constant along it
        self.direction = None if self.spline else (self.points[-1] - self.points[0]) / max(self.length, 1e-300)
        self._samples = None

    @property
    def straight(self) -> bool:
        return self.spline is None

    def at(self, s, order: int = 0) -> np.ndarray:
        """The `order`-th derivative of q with respect to s at each s (shape (len(s), dof))."""
        return self.derivatives(s, (order,))[0]

    def derivatives(self, s, orders=(0, 1, 2)) -> list[np.ndarray]:
        """`at(s, order)` for each of `orders`, evaluated together (a straight curve's constant derivatives are
        read-only views)."""
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, self.length)
        if self.spline is not None:
            return self.spline.derivatives(s, orders)
        u = self.direction
        return [self.points[0] + s[:, None] * u if order == 0 else
                np.broadcast_to(u if order == 1 else np.zeros_like(u), (len(s), len(u))) for order in orders]

    def samples(self) -> np.ndarray:
        """Arc lengths covering every knot interval finely (_DEVIATION_SAMPLES each), knots included (read-only)."""
        if self._samples is None:
            fractions = np.arange(_DEVIATION_SAMPLES) / _DEVIATION_SAMPLES
            s = (self.knots[:-1, None] + np.diff(self.knots)[:, None] * fractions).ravel()
            self._samples = np.append(s, self.length)
            self._samples.flags.writeable = False
        return self._samples

    def deviation(self) -> float:
        """Largest per-joint distance of the curve from the straight segments at the same arc length."""
        if self.spline is None:
            return 0.0
        s = self.samples()
        k = interval(self.knots, s)
        frac = (s - self.knots[k]) / np.maximum(self.knots[k + 1] - self.knots[k], 1e-300)
        chord = self.points[k] + frac[:, None] * (self.points[k + 1] - self.points[k])
        return float(np.max(np.abs(self.at(s) - chord)))

    def dense(self, step: float) -> list:
        """Configurations along the curve no more than about `step` rad apart (for a collision re-check)."""
        if self.spline is None:
            return [self.points[0], self.points[-1]]
        s = self.samples()
        q = self.at(s)
        gaps = np.max(np.abs(np.diff(q, axis=0)), axis=1)
        fine = [s[:1]]
        for a, b, gap in zip(s[:-1], s[1:], gaps):
            fine.append(np.linspace(a, b, max(1, int(np.ceil(gap / step))) + 1)[1:])
        return list(self.at(np.concatenate(fine)))


def path_curves(path, tol_rad: float = ON_PATH_TOL_RAD) -> list[Curve]:
    """The path's rest-to-rest curves: split at the sharpest corner until each spline keeps within `tol_rad`."""
    pts = [np.asarray(q, float) for q in path]
    pts = [q for k, q in enumerate(pts) if k == 0 or np.abs(q - pts[k - 1]).max() > 1e-12]
    if len(pts) < 2:
        return []
    return _split(np.array(pts), tol_rad)


def _split(points: np.ndarray, tol_rad: float) -> list[Curve]:
    curve = Curve(points)
    if curve.straight or curve.deviation() <= DEVIATION_SHARE * tol_rad:   # sampled: keep a margin
        return [curve]
    d = np.diff(points, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    turn = 1.0 - np.sum(d[:-1] * d[1:], axis=1)            # per interior waypoint: 0 straight on, 2 reversing
    k = int(np.argmax(turn)) + 1
    return _split(points[:k + 1], tol_rad) + _split(points[k:], tol_rad)


@dataclass(frozen=True)
class MoveLimits:
    """How fast one move may go: a share of the robot's joint limits, and for a carried object caps on the TCP.

    `share`: of all three joint limits, or (velocity, acceleration, jerk) shares; `tcp_of(qs)` gives the TCP's
    positions (m), (configurations, 3), where a cap is set."""
    share: object = TIMING_SHARE
    tcp_speed_m_s: float | None = None
    tcp_accel_m_s2: float | None = None
    tcp_of: object = None


def curve_rate_limits(curve: Curve, robot: Robot, limits: MoveLimits = MoveLimits()) -> tuple[float, float, float]:
    """Bounds on s', s'', s''' that keep every joint within `share` of the robot's limits along the curve.

    A straight curve (dq/ds constant) spends the whole budget on the s terms;
    a spline splits the acceleration budget in two and the jerk budget in three.
    """
    shares = np.broadcast_to(np.asarray(limits.share, float), (3,))
    v, a, j = (f * robot.limits(kind) for f, kind in zip(shares, "vaj"))
    if curve.straight:          # dq/ds is the segment's direction all along
        d1 = np.maximum(np.abs(curve.direction), 1e-9)
        s_dot, s_ddot, s_dddot = float(np.min(v / d1)), float(np.min(a / d1)), float(np.min(j / d1))
    else:
        d1, d2, d3 = (np.maximum(np.max(np.abs(d), axis=0), 1e-9)
                      for d in curve.derivatives(curve.samples(), (1, 2, 3)))
        s_dot = float(np.min(v / d1))
        s_dot = min(s_dot, float(np.min(np.sqrt(a / 2 / d2))), float(np.min(np.cbrt(j / 3 / d3))))
        s_ddot = min(float(np.min(a / 2 / d1)), float(np.min(j / 9 / (d2 * s_dot))))
        s_dddot = float(np.min(j / 3 / d1))
    if limits.tcp_of is not None and (limits.tcp_speed_m_s or limits.tcp_accel_m_s2):
        # TCP speed |dp/ds| s', acceleration at most |dp/ds| s'' + |d2p/ds2| s'^2 (half the cap each)
        s = curve.samples()
        p = np.asarray(limits.tcp_of(curve.at(s)), float)
        dp = _gradient(p, s)
        c1 = max(float(np.sqrt(np.max(np.sum(dp * dp, axis=1)))), 1e-9)
        d2p = _gradient(dp, s)
        c2 = max(float(np.sqrt(np.max(np.sum(d2p * d2p, axis=1)))), 1e-9)
        if limits.tcp_speed_m_s:
            s_dot = min(s_dot, limits.tcp_speed_m_s / c1)
        if limits.tcp_accel_m_s2:
            s_dot = min(s_dot, float(np.sqrt(limits.tcp_accel_m_s2 / 2 / c2)))
            s_ddot = min(s_ddot, limits.tcp_accel_m_s2 / 2 / c1)
    return s_dot, s_ddot, s_dddot


def _gradient(f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """df/dx along the first axis at the samples x (increasing, at least two): numpy's gradient (second-order
    differences inside, first-order at the ends) without its generality, which costs ~40 us a call."""
    out = np.empty_like(f)
    h = np.diff(x)[:, None]
    out[0], out[-1] = (f[1] - f[0]) / h[0], (f[-1] - f[-2]) / h[-1]
    if len(x) > 2:
        hl, hr = h[:-1], h[1:]
        out[1:-1] = (hl * hl * f[2:] - hr * hr * f[:-2] + (hr * hr - hl * hl) * f[1:-1]) / (hl * hr * (hl + hr))
    return out


def profile_states(profile, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of a one-DoF Ruckig trajectory from rest at each time, evaluated
    from its seven constant-jerk phases at once (Trajectory.at_time, one call a sample, cost ~1 us each: 8 ms
    for an action's 1 kHz samples)."""
    phases = profile.profiles[0][0]
    if phases.brake.duration > 0 or phases.accel.duration > 0:
        raise ValueError("a trajectory from rest has no brake or acceleration pre-phase")
    durations = np.asarray(phases.t, float)
    begins = np.concatenate([[0.0], np.cumsum(durations)])
    p0, v0, a0 = (np.asarray(x, float) for x in (phases.p, phases.v, phases.a))
    jerk = np.asarray(phases.j, float)
    t = np.clip(times, 0.0, begins[-1])
    k = interval(begins, t)
    dt = t - begins[k]
    j = jerk[k]
    return (p0[k] + dt * (v0[k] + dt * (a0[k] / 2 + dt * j / 6)), v0[k] + dt * (a0[k] + dt * j / 2),
            a0[k] + dt * j)


_RUCKIG = threading.local()


def _ruckig():
    """This thread's one-DoF Ruckig, its input (from rest to rest, ending on a control cycle) and its output:
    made once, not once a curve (~40 us of each curve's timing)."""
    if not hasattr(_RUCKIG, "parts"):
        from ruckig import DurationDiscretization, InputParameter, Result, Ruckig
        from ruckig import Trajectory as RuckigTrajectory
        inp = InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
        inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
        inp.duration_discretization = DurationDiscretization.Discrete
        _RUCKIG.parts = Ruckig(1, SAMPLE_DT), inp, RuckigTrajectory(1), (Result.Working, Result.Finished)
    return _RUCKIG.parts


def time_curve(curve: Curve, robot: Robot = PANDA, limits: MoveLimits = MoveLimits()):
    """(q, v, a) every SAMPLE_DT from rest at the curve's start to rest at its end (both ends included)."""
    s_dot, s_ddot, s_dddot = curve_rate_limits(curve, robot, limits)
    otg, inp, profile, done = _ruckig()
    inp.target_position = [curve.length]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [s_dot], [s_ddot], [s_dddot]
    result = otg.calculate(inp, profile)
    if result not in done:
        raise RuntimeError(f"Ruckig could not time a curve of {curve.length:.3f} rad: {result}")
    n = max(1, int(round(profile.duration / SAMPLE_DT)))
    s, sd, sdd = profile_states(profile, np.arange(n + 1) * SAMPLE_DT)
    s = np.clip(s, 0.0, curve.length)
    s[0], s[-1], sd[[0, -1]], sdd[[0, -1]] = 0.0, curve.length, 0.0, 0.0
    if curve.straight:          # q'' = dq/ds s'' alone
        u = curve.direction
        q = curve.points[0] + s[:, None] * u
        q[-1] = curve.points[-1]
        return q, sd[:, None] * u, sdd[:, None] * u
    q, d1, d2 = curve.derivatives(s)
    q[0], q[-1] = curve.points[0], curve.points[-1]
    return q, d1 * sd[:, None], d2 * (sd ** 2)[:, None] + d1 * sdd[:, None]


def build_trajectory(pieces, q_start, gripper_start: float = FINGER_OPEN, robot: Robot = PANDA) -> Trajectory:
    """`pieces`: ("move", waypoints or [Curve, ...], name[, MoveLimits]) or ("gripper", "close" | "open", name)."""
    q_now, g_now = np.asarray(q_start, float), gripper_start
    zero = np.zeros_like(q_now)
    qs, vs, accs, gs, events, segments = [q_now[None]], [zero[None]], [zero[None]], [np.array([g_now])], [], []
    count = 1

    def emit(q, v, a, g):
        nonlocal count
        qs.append(q); vs.append(v); accs.append(a); gs.append(g)
        count += len(q)

    for kind, arg, name, *options in pieces:
        begin = count - 1
        if kind == "move":
            limits = options[0] if options else MoveLimits()
            curves = arg if arg and isinstance(arg[0], Curve) else path_curves(arg)
            for curve in curves:
                q, v, a = time_curve(curve, robot, limits)
                emit(q[1:], v[1:], a[1:], np.full(len(q) - 1, g_now))
            if curves:
                q_now = curves[-1].points[-1]
        elif kind == "gripper":
            target = FINGER_CLOSED if arg == "close" else FINGER_OPEN
            events.append((begin * SAMPLE_DT, arg))
            n = int(round((GRIPPER_S + SETTLE_S) / SAMPLE_DT))
            ramp = np.minimum(np.arange(1, n + 1) * SAMPLE_DT / GRIPPER_S, 1.0)
            emit(np.tile(q_now, (n, 1)), np.zeros((n, len(q_now))), np.zeros((n, len(q_now))),
                 g_now + (target - g_now) * ramp)
            g_now = target
        else:
            raise ValueError(f"unknown piece {kind!r}")
        segments.append((name, begin * SAMPLE_DT, (count - 1) * SAMPLE_DT))
    return Trajectory(np.arange(count) * SAMPLE_DT, np.concatenate(qs), np.concatenate(vs), np.concatenate(accs),
                      np.concatenate(gs), events, segments)

