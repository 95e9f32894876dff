"""An independent check of an exported trajectory against one robot's limits, as libfranka would see it.

The file is replayed at 1 kHz: our `trajectory.json` as it stands, a ROS 2
export's JointTrajectory goals interpolated as ros2_control's
joint_trajectory_controller does (a quintic through positions, velocities and
accelerations; a cubic without accelerations; linear with positions only).
Velocity, acceleration and jerk come from finite differences of the commanded
positions, with the robot at rest before the first command and after the
last, so a start or end in motion shows as a jump; each is compared with the
robot's limit less libfranka's safety epsilon.  Nothing here reuses the
timing code: it checks what the file says.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import BadInput
from scenes.robots import CONTROL_DT, LIMIT_EPS, Robot

REST_TOL = 1e-6          # stored start/end velocity (rad/s) and acceleration (rad/s^2) that still count as rest
LIMITS = ("velocity", "acceleration", "jerk")


@dataclass
class Motion:
    """One commanded motion from rest to rest at 1 kHz."""
    label: str
    q: np.ndarray                      # (n, 7)
    v_ends: np.ndarray                 # stored velocity at the first and last sample (2, 7)
    a_ends: np.ndarray                 # and acceleration
    joint_names: list


@dataclass
class CheckReport:
    robot: str
    motions: int = 0
    samples: int = 0
    worst: dict = field(default_factory=dict)          # velocity/acceleration/jerk -> per joint, worst ratio to limit
    position_margin_rad: np.ndarray = field(default_factory=lambda: np.full(7, np.inf))   # per joint, nearest approach
    start_end: dict = field(default_factory=dict)      # largest |v|, |a| stored at a start or an end
    problems: list = field(default_factory=list)

    @property
    def min_position_margin_rad(self) -> float:
        return float(self.position_margin_rad.min())

    @property
    def ok(self) -> bool:
        return not self.problems

    def as_dict(self) -> dict:
        return {"robot": self.robot, "ok": self.ok, "motions": self.motions, "samples": self.samples,
                "worst_ratio": {k: [round(float(x), 4) for x in v] for k, v in self.worst.items()},
                "position_margin_rad": [round(float(x), 4) for x in self.position_margin_rad],
                "start_end": {k: float(f"{v:.3g}") for k, v in self.start_end.items()},
                "problems": self.problems}


# --- reading a file -----------------------------------------------------------------------------------
def load_motions(path: str | Path) -> list[Motion]:
    """The motions an exported file commands (ours or a ROS 2 export); BadInput when it is neither."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise BadInput(f"cannot read {path}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise BadInput(f"{path} is not a text file (JSON or YAML)") from None
    try:
        if path.suffix in (".yaml", ".yml"):
            import yaml
            doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))     # libyaml's: 6x faster
        else:
            doc = json.loads(text)
    except Exception as e:      # any parser error is the file's fault
        raise BadInput(f"{path} is not readable {path.suffix[1:] or 'JSON'}: {str(e).splitlines()[0]}") from None
    if not isinstance(doc, dict):
        raise BadInput(f"{path} holds no trajectory")
    try:
        if "steps" in doc:
            return [motion_of_joint_trajectory(step["goal"]["trajectory"], f"step {k + 1}")
                    for k, step in enumerate(doc["steps"]) if step.get("kind") == "follow_joint_trajectory"]
        if "points" in doc:
            return [motion_of_joint_trajectory(doc, "trajectory")]
        if "trajectory" in doc and "points" in doc["trajectory"]:
            return [motion_of_joint_trajectory(doc["trajectory"], "trajectory")]
        if "q" in doc and "t" in doc:
            return [_from_samples(doc)]
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
        raise BadInput(f"{path} is not a well-formed trajectory: {e}") from None
    raise BadInput(f"{path} is neither a trajectory.json nor a ROS 2 JointTrajectory export")


def _from_samples(doc: dict) -> Motion:
    t = np.asarray(doc["t"], float)
    q = np.asarray(doc["q"], float)
    if q.ndim != 2 or len(q) != len(t) or len(t) < 2:
        raise ValueError("t and q disagree or hold fewer than two samples")
    dt = np.diff(t)
    if np.max(np.abs(dt - CONTROL_DT)) > 1e-6:
        raise ValueError(f"samples are {np.median(dt) * 1e3:.3g} ms apart, not the 1 ms libfranka is sent")
    v = np.asarray(doc.get("v", np.zeros_like(q)), float)
    a = np.asarray(doc.get("a", np.zeros_like(q)), float)
    return Motion("samples", q, v[[0, -1]], a[[0, -1]], list(doc.get("joint_names", [])))


def _seconds(stamp) -> float:
    return float(stamp["sec"]) + float(stamp["nanosec"]) * 1e-9


def motion_of_joint_trajectory(trajectory: dict, label: str) -> Motion:
    points = trajectory["points"]
    if len(points) < 2:
        raise ValueError(f"{label}: fewer than two points")
    t = np.array([_seconds(p["time_from_start"]) for p in points])
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{label}: time_from_start does not increase")
    p = np.array([pt["positions"] for pt in points], float)
    has_v = all(len(pt.get("velocities") or []) == p.shape[1] for pt in points)
    has_a = has_v and all(len(pt.get("accelerations") or []) == p.shape[1] for pt in points)
    v = np.array([pt["velocities"] for pt in points], float) if has_v else np.zeros_like(p)
    a = np.array([pt["accelerations"] for pt in points], float) if has_a else np.zeros_like(p)
    times = np.arange(t[0], t[-1] + CONTROL_DT / 2, CONTROL_DT)
    if times[-1] < t[-1] - 1e-9:
        times = np.append(times, t[-1])
    q = _interpolate(t, p, v if has_v else None, a if has_a else None, times)
    return Motion(label, q, v[[0, -1]], a[[0, -1]], list(trajectory["joint_names"]))


def _interpolate(t, p, v, a, times) -> np.ndarray:
    """Positions at `times`: per interval the quintic (p, v, a given), cubic (p, v) or line the controller uses."""
    k = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
    h = (t[k + 1] - t[k])[:, None]
    x = ((times - t[k])[:, None]) / h
    p0, p1 = p[k], p[k + 1]
    if v is None:
        return p0 + x * (p1 - p0)
    v0, v1 = v[k] * h, v[k + 1] * h
    if a is None:
        return ((2 * x**3 - 3 * x**2 + 1) * p0 + (x**3 - 2 * x**2 + x) * v0 + (-2 * x**3 + 3 * x**2) * p1
                + (x**3 - x**2) * v1)
    a0, a1 = a[k] * h * h, a[k + 1] * h * h
    h0 = 1 - 10 * x**3 + 15 * x**4 - 6 * x**5
    h1 = x - 6 * x**3 + 8 * x**4 - 3 * x**5
    h2 = 0.5 * x**2 - 1.5 * x**3 + 1.5 * x**4 - 0.5 * x**5
    h3 = 0.5 * x**3 - x**4 + 0.5 * x**5
    h4 = -4 * x**3 + 7 * x**4 - 3 * x**5
    h5 = 10 * x**3 - 15 * x**4 + 6 * x**5
    return h0 * p0 + h1 * v0 + h2 * a0 + h3 * a1 + h4 * v1 + h5 * p1


# --- checking ------------------------------------------------------------------------------------------
def derivatives(q: np.ndarray, dt: float = CONTROL_DT):
    """Velocity, acceleration and jerk by finite differences, the robot resting before and after."""
    pad = np.vstack([np.repeat(q[:1], 3, axis=0), q, np.repeat(q[-1:], 3, axis=0)])
    v = np.diff(pad, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    return v, a, j


def check_motions(motions: list[Motion], robot: Robot) -> CheckReport:
    report = CheckReport(robot.name, motions=len(motions))
    q_min, q_max = np.array(robot.q_min), np.array(robot.q_max)
    limit = {"velocity": robot.limits("v"), "acceleration": robot.limits("a"), "jerk": robot.limits("j")}
    worst = {name: np.zeros(7) for name in LIMITS}
    ends_v = ends_a = 0.0
    for m in motions:
        if m.q.shape[1] != 7:
            report.problems.append(f"{m.label}: {m.q.shape[1]} joints, not 7")
            continue
        if m.joint_names and list(m.joint_names) != list(robot.joint_names):
            report.problems.append(f"{m.label}: joints {m.joint_names[0]}.. are not the {robot.name}'s "
                                   f"({robot.joint_names[0]}..)")
        report.samples += len(m.q)
        margin = np.minimum(m.q - q_min, q_max - m.q).min(axis=0)
        report.position_margin_rad = np.minimum(report.position_margin_rad, margin)
        for j in np.flatnonzero(margin <= LIMIT_EPS):
            report.problems.append(f"{m.label}: joint {j + 1} comes within {LIMIT_EPS} rad of its position limit")
        for name, values in zip(LIMITS, derivatives(m.q)):
            peak = np.abs(values).max(axis=0)
            worst[name] = np.maximum(worst[name], peak / limit[name])
            for j in np.flatnonzero(peak >= limit[name] - LIMIT_EPS):
                report.problems.append(f"{m.label}: joint {j + 1} {name} {peak[j]:.4g} breaks its limit "
                                       f"{limit[name][j]:.4g} less {LIMIT_EPS}")
        ends_v = max(ends_v, float(np.abs(m.v_ends).max()))
        ends_a = max(ends_a, float(np.abs(m.a_ends).max()))
    if ends_v > REST_TOL or ends_a > REST_TOL:
        report.problems.append(f"a motion starts or ends moving (|v| {ends_v:.3g} rad/s, |a| {ends_a:.3g} rad/s^2)")
    report.worst = worst
    report.start_end = {"velocity_rad_s": ends_v, "acceleration_rad_s2": ends_a}
    if not motions:
        report.problems.append("the file commands no arm motion")
    return report


def check_file(path: str | Path, robot: Robot) -> CheckReport:
    return check_motions(load_motions(path), robot)


def report_table(report: CheckReport) -> str:
    """Markdown: per joint, its nearest approach to a position limit and its worst ratio to each other limit."""
    lines = ["| limit | " + " | ".join(f"joint {j}" for j in range(1, 8)) + " |", "|---" * 8 + "|"]
    lines.append("| position margin (rad) | " + " | ".join(f"{x:.3f}" for x in report.position_margin_rad) + " |")
    for name in LIMITS:
        lines.append(f"| {name} / limit | " + " | ".join(f"{x:.3f}" for x in report.worst.get(name, np.zeros(7)))
                     + " |")
    return "\n".join(lines)
