"""Time the checked paths within the Panda's joint velocity and acceleration limits.

Each straight joint-space segment gets a synchronised trapezoidal profile and
the arm stops at every waypoint, so the executed motion lies exactly on the
segments the checker verified (no corner cutting).  The gripper moves while
the arm holds still.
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


def segment_profile(qa, qb, v_max=None, a_max=None):
    """(duration, s(t), sdot(t)) of a synchronised trapezoid from qa to qb (s from 0 to 1)."""
    v_max = VELOCITY_LIMITS * VELOCITY_SHARE if v_max is None else v_max
    a_max = ACCELERATION_LIMITS * ACCELERATION_SHARE if a_max is None else a_max
    d = np.abs(np.subtract(qb, qa))
    moving = d > 1e-12
    if not moving.any():
        return 0.0, (lambda t: 1.0), (lambda t: 0.0)
    sd = float(np.min(v_max[moving] / d[moving]))      # peak ds/dt
    sdd = float(np.min(a_max[moving] / d[moving]))     # ds/dt^2
    if sd * sd / sdd >= 1.0:                             # never reaches cruise: triangle
        sd = np.sqrt(sdd)
        ta, T = sd / sdd, 2 * sd / sdd
    else:
        ta = sd / sdd
        T = 1.0 / sd + ta

    def s(t):
        t = min(max(t, 0.0), T)
        if t < ta:
            return 0.5 * sdd * t * t
        if t > T - ta:
            return 1.0 - 0.5 * sdd * (T - t) ** 2
        return 0.5 * sdd * ta * ta + sd * (t - ta)

    def s_dot(t):
        t = min(max(t, 0.0), T)
        return sdd * t if t < ta else (sdd * (T - t) if t > T - ta else sd)

    return T, s, s_dot


def build_trajectory(pieces, q_start, gripper_start: float = FINGER_OPEN) -> Trajectory:
    """`pieces`: ("move", [q0, q1, ...], name) or ("gripper", "close" | "open", name), in order."""
    t_now, q_now, g_now = 0.0, np.asarray(q_start, float), gripper_start
    ts, qs, vs, gs, events, segments = [0.0], [q_now], [np.zeros_like(q_now)], [g_now], [], []

    def emit(t, q, v, g):
        ts.append(t); qs.append(q); vs.append(v); gs.append(g)

    for kind, arg, name in pieces:
        t_begin = t_now
        if kind == "move":
            for qa, qb in zip(arg[:-1], arg[1:]):
                qa, qb = np.asarray(qa, float), np.asarray(qb, float)
                T, s, s_dot = segment_profile(qa, qb)
                if T <= 0.0:
                    continue
                n = max(1, int(np.ceil(T / SAMPLE_DT)))
                for k in range(1, n + 1):
                    t = T * k / n
                    emit(t_now + t, qa + (qb - qa) * s(t), (qb - qa) * s_dot(t), g_now)
                t_now += T
                q_now = qb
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
