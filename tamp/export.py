"""Trajectories for a real robot: one JSON (documented below) and one CSV, written atomically.

Conventions (also in the README):
- joints `panda_joint1..7` in radians, velocities in rad/s, as in Franka's
  own joint order and zero positions (franka_description / libfranka);
- `gripper` is the commanded opening of EACH finger in metres (0.04 = open,
  8 cm between the pads; 0.0 = squeeze: the object stops the fingers and the
  hand presses with at most ~40 N);
- world frame = the Panda's base frame (panda_link0): x forward over the
  table, z up; the TCP is 0.1034 m along panda_hand's z axis (pad centres);
- samples every `sample_dt` seconds; between samples the arm moves on the
  straight joint-space line (the timing makes every segment straight), so
  linear or cubic interpolation both stay on the checked path.
"""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from core.files import atomic_write
from scenes.panda import ARM_JOINTS, FINGER_JOINTS
from tamp.timing import SAMPLE_DT, Trajectory

FORMAT = "visual-tamp trajectory v1"


def trajectory_document(task: str, actions: list, trajectories: list[Trajectory]) -> dict:
    """The whole sequence's samples plus, per action, its time span, sample range and segments."""
    per_action, offset, first = [], 0.0, 0
    t, q, v, g = [], [], [], []
    for n, (action, traj) in enumerate(zip(actions, trajectories)):
        skip = 0 if n == 0 else 1          # each action starts where the previous ended
        count = len(traj.t) - skip
        t.append(traj.t[skip:] + offset); q.append(traj.q[skip:]); v.append(traj.v[skip:])
        g.append(traj.gripper[skip:])
        per_action.append({
            "pick": action.pick, "place": action.place,
            "t_start": round(offset, 6), "t_end": round(offset + traj.duration, 6),
            "samples": [first, first + count],
            "segments": [{"name": name, "t_start": round(a + offset, 6), "t_end": round(b + offset, 6)}
                         for name, a, b in traj.segments],
            "gripper_events": [{"t": round(te + offset, 6), "command": e} for te, e in traj.events],
        })
        first += count
        offset += traj.duration
    cat = (lambda parts, width: np.concatenate(parts) if parts else np.zeros((0, width)))
    return {
        "format": FORMAT,
        "task": task,
        "robot": "franka_panda",
        "joint_names": list(ARM_JOINTS),
        "gripper_joint": FINGER_JOINTS[0],
        "units": {"t": "s", "q": "rad", "v": "rad/s", "gripper": "m per finger (0.04 open, 0.0 squeeze)"},
        "frame": "panda_link0 (x forward, z up); TCP = panda_hand + 0.1034 m along its z",
        "sample_dt": SAMPLE_DT,
        "duration_s": round(offset, 6),
        "actions": per_action,
        "t": np.round(cat(t, 1).ravel(), 6).tolist() if t else [],
        "q": np.round(cat(q, 7), 6).tolist(),
        "v": np.round(cat(v, 7), 6).tolist(),
        "gripper": np.round(cat(g, 1).ravel(), 6).tolist() if g else [],
    }


def write_trajectory(path: Path, document: dict) -> tuple[Path, Path]:
    """`path` (JSON) and the same samples as CSV beside it (one row a sample, the action's index)."""
    path = Path(path)
    atomic_write(path, json.dumps(document).encode())
    action_of = np.zeros(len(document["t"]), int)
    for k, a in enumerate(document["actions"]):
        action_of[a["samples"][0]:a["samples"][1]] = k
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["t", *[f"q_{j}" for j in document["joint_names"]], *[f"v_{j}" for j in document["joint_names"]],
                     "gripper", "action"])
    for i, t in enumerate(document["t"]):
        writer.writerow([t, *document["q"][i], *document["v"][i], document["gripper"][i], int(action_of[i])])
    csv_path = path.with_suffix(".csv")
    atomic_write(csv_path, buffer.getvalue().encode())
    return path, csv_path
