"""Time the checked paths within the Panda's joint velocity and acceleration limits.

A path of waypoints is timed as one run along its straight joint-space
segments, so the commanded motion lies exactly on the segments the checker
verified (no corner cutting): it speeds up on each segment within the joint
velocity and acceleration limits and slows at each waypoint to what the
corner allows — the change of joint velocity there may be no more than one
sample interval at the acceleration limit gives.  Sharp corners (an RRT
path's) thus come to a near stop; the gentle ones of a straight Cartesian
move are passed at speed.  The gripper moves while the arm holds still.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scenes.panda import FINGER_OPEN

# Franka Panda limits (datasheet): rad/s and rad/s^2; we use a share of them.
VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
ACCELERATION_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
VELOCITY_SHARE = 0.7
ACCELERATION_SHARE = 0.6
SAMPLE_DT = 0.01
GRIPPER_S = 0.4             # closing or opening, arm still
SETTLE_S = 0.15            # after each gripper move
FINGER_CLOSED = 0.0         # commanded finger position when squeezing (the object stops the pads)


@dataclass
class Trajectory:
    """Samples of the commanded motion: arm q, v (rad, rad/s) and each finger's position (m)."""
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    gripper: np.ndarray
    events: list = field(default_factory=list)    # (time, "close" | "open")
    segments: list = field(default_factory=list)  # (name, t_start, t_end)

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0


def path_profile(waypoints, v_max=None, a_max=None):
    """(duration, q(t), v(t)) of one run through `waypoints`, at rest at both ends.

    Each segment k is parameterised by sigma in [0, w_k], w_k being its time at
    full speed, so sigma_dot <= 1 keeps every joint within its velocity limit;
    the segment's acceleration limit and each corner's speed cap (the joint
    velocity jump there, sigma_dot * |u_k - u_k+1|, at most a_max * SAMPLE_DT)
    then give a forward-backward pass and per-segment trapezoids.
    """
    v_max = VELOCITY_LIMITS * VELOCITY_SHARE if v_max is None else v_max
    a_max = ACCELERATION_LIMITS * ACCELERATION_SHARE if a_max is None else a_max
    pts = [np.asarray(q, float) for q in waypoints]
    pts = [q for k, q in enumerate(pts) if k == 0 or np.abs(q - pts[k - 1]).max() > 1e-12]
    if len(pts) < 2:
        q_end = pts[0]
        return 0.0, (lambda t: q_end), (lambda t: np.zeros_like(q_end))
    d = np.diff(np.array(pts), axis=0)                        # (n, dof) segment vectors
    w = np.max(np.abs(d) / v_max, axis=1)                     # time of each segment at full speed
    u = d / w[:, None]                                        # joint velocity per unit sigma_dot
    acc = np.min(a_max / np.maximum(np.abs(u), 1e-12), axis=1)   # sigma_ddot limit per segment
    jump = np.abs(np.diff(u, axis=0))                         # (n-1, dof) velocity change per unit speed
    caps = np.min(a_max * SAMPLE_DT / np.maximum(jump, 1e-12), axis=1)
    speed = np.concatenate([[0.0], np.minimum(caps, 1.0), [0.0]])   # at the n+1 waypoints
    for k in range(len(w)):                                   # forward: what acceleration can reach
        speed[k + 1] = min(speed[k + 1], np.sqrt(speed[k] ** 2 + 2 * acc[k] * w[k]))
    for k in reversed(range(len(w))):                         # backward: what braking allows
        speed[k] = min(speed[k], np.sqrt(speed[k + 1] ** 2 + 2 * acc[k] * w[k]))
    pieces = [_trapezoid(speed[k], speed[k + 1], w[k], acc[k]) for k in range(len(w))]
    starts = np.concatenate([[0.0], np.cumsum([p[0] for p in pieces])])
    T = float(starts[-1])

    def locate(t):
        k = int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(w) - 1))
        sigma, sigma_dot = pieces[k][1](t - starts[k])
        return k, sigma, sigma_dot

    def q_of(t):
        if t >= T:
            return pts[-1].copy()
        k, sigma, _ = locate(t)
        return pts[k] + u[k] * sigma

    def v_of(t):
        if t >= T:
            return np.zeros_like(pts[-1])
        k, _, sigma_dot = locate(t)
        return u[k] * sigma_dot

    return T, q_of, v_of


def _trapezoid(v0: float, v1: float, length: float, a: float):
    """(duration, f(t) -> (sigma, sigma_dot)) from speed v0 to v1 over `length`, cruising at most at 1."""
    peak = min(1.0, np.sqrt(max((2 * a * length + v0 * v0 + v1 * v1) / 2, max(v0, v1) ** 2)))
    t_up, t_down = (peak - v0) / a, (peak - v1) / a
    d_up, d_down = (peak * peak - v0 * v0) / (2 * a), (peak * peak - v1 * v1) / (2 * a)
    t_cruise = max(length - d_up - d_down, 0.0) / peak if peak > 0 else 0.0
    T = t_up + t_cruise + t_down

    def f(t):
        t = min(max(t, 0.0), T)
        if t < t_up:
            return v0 * t + 0.5 * a * t * t, v0 + a * t
        if t < t_up + t_cruise:
            return d_up + peak * (t - t_up), peak
        r = T - t
        return length - (v1 * r + 0.5 * a * r * r), v1 + a * r

    return T, f


def build_trajectory(pieces, q_start, gripper_start: float = FINGER_OPEN) -> Trajectory:
    """`pieces`: ("move", [q0, q1, ...], name) or ("gripper", "close" | "open", name), in order."""
    t_now, q_now, g_now = 0.0, np.asarray(q_start, float), gripper_start
    ts, qs, vs, gs, events, segments = [0.0], [q_now], [np.zeros_like(q_now)], [g_now], [], []

    def emit(t, q, v, g):
        ts.append(t); qs.append(q); vs.append(v); gs.append(g)

    for kind, arg, name in pieces:
        t_begin = t_now
        if kind == "move":
            T, q_of, v_of = path_profile(arg)
            if T > 0.0:
                n = max(1, int(np.ceil(T / SAMPLE_DT)))
                for k in range(1, n + 1):
                    t = T * k / n
                    emit(t_now + t, q_of(t), v_of(t), g_now)
                t_now += T
                q_now = np.asarray(arg[-1], float)
        elif kind == "gripper":
            target = FINGER_CLOSED if arg == "close" else FINGER_OPEN
            events.append((t_now, arg))
            n = int(np.ceil((GRIPPER_S + SETTLE_S) / SAMPLE_DT))
            for k in range(1, n + 1):
                t = (GRIPPER_S + SETTLE_S) * k / n
                ramp = min(t / GRIPPER_S, 1.0)
                emit(t_now + t, q_now, np.zeros_like(q_now), g_now + (target - g_now) * ramp)
            t_now += GRIPPER_S + SETTLE_S
            g_now = target
        else:
            raise ValueError(f"unknown piece {kind!r}")
        segments.append((name, t_begin, t_now))
    return Trajectory(np.array(ts), np.array(qs), np.array(vs), np.array(gs), events, segments)


def concatenate(trajectories: list[Trajectory]) -> Trajectory:
    """One trajectory after another (each starts where the previous one ended)."""
    t, q, v, g, events, segments, offset = [], [], [], [], [], [], 0.0
    for n, traj in enumerate(trajectories):
        skip = 0 if n == 0 else 1        # the first sample repeats the previous end
        t.append(traj.t[skip:] + offset); q.append(traj.q[skip:]); v.append(traj.v[skip:])
        g.append(traj.gripper[skip:])
        events += [(et + offset, e) for et, e in traj.events]
        segments += [(name, a + offset, b + offset) for name, a, b in traj.segments]
        offset += traj.duration
    return Trajectory(np.concatenate(t), np.concatenate(q), np.concatenate(v), np.concatenate(g), events, segments)
