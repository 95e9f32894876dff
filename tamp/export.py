"""Trajectories for a real robot, written atomically: the 1 kHz samples (JSON, CSV) and ROS 2 goals per action.

Conventions (also in docs/robot.md):
- joints `panda_joint1..7` or `fr3_joint1..7` (the robot the export was
  timed for) in radians, rad/s and rad/s^2, in Franka's joint order and zero
  positions (franka_description / libfranka);
- `gripper` is the commanded opening of EACH finger in metres (0.04 = open,
  8 cm between the pads; 0.0 = squeeze: the object stops the fingers and the
  hand presses with at most ~40 N);
- world frame = the robot's base frame (link0): x forward over the table,
  z up; the TCP is 0.1034 m along the hand's z axis (pad centres);
- samples every 1 ms, libfranka's control period: exactly what the
  simulation executed and what a joint position motion generator is sent.

ROS 2 (`ros2/action_NN.yaml` and `.json`, one per action): the action's
steps in order, each a goal a ROS 2 user sends as it is — a
`control_msgs/action/FollowJointTrajectory` goal's `trajectory`
(`trajectory_msgs/msg/JointTrajectory`: joint_names, points with positions,
velocities, accelerations, time_from_start as sec/nanosec) between the
gripper's `franka_msgs/action/Grasp` (width, epsilon, speed, force) and
`franka_msgs/action/Move` (width, speed) goals.  The arm is at rest at each
gripper step, so every arm goal starts and ends at rest.
"""
from __future__ import annotations

import csv
import io
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from core.defaults import GRASP_FORCE_N, ROS_SAMPLE_DT
from core.files import atomic_write
from scenes.panda import FINGER_OPEN
from scenes.robots import PANDA, Robot
from tamp.timing import SAMPLE_DT, Trajectory

FORMAT = "visual-tamp trajectory v2"
ROS_FORMAT = "visual-tamp ros2 steps v1"
GRIPPER_SPEED_M_S = 0.1         # width change per second in the gripper goals (libfranka's grasp example's speed)
GRASP_EPSILON_M = 0.01          # the Grasp goal succeeds when the pads stop within this of the named width


SAMPLE_DIGITS = {"t": 6, "q": 9, "v": 6, "a": 6, "gripper": 6}     # decimals kept of each kind of sample
CSV_LINE_END = "\r\n"          # trajectory.csv's line terminator (csv.writer's, which it has always had)


def trajectory_head(task: str, motions: list, robot: Robot = PANDA) -> dict:
    """trajectory.json but for its sample arrays: per action its time span, sample range and segments.

    `motions`: the lowered actions (tamp.lower.ActionMotion) in execution order, each starting where the
    previous one ended (so each after the first adds one sample fewer than it has)."""
    per_action, offset, first = [], 0.0, 0
    for n, motion in enumerate(motions):
        traj: Trajectory = motion.trajectory
        count = len(traj.t) - (0 if n == 0 else 1)
        per_action.append({
            "pick": motion.action.pick, "place": motion.action.place,
            "t_start": round(offset, 6), "t_end": round(offset + traj.duration, 6),
            "samples": [first, first + count],
            "segments": [{"name": name, "t_start": round(s0 + offset, 6), "t_end": round(s1 + offset, 6)}
                         for name, s0, s1 in traj.segments],
            "gripper_events": [{"t": round(te + offset, 6), "command": e} for te, e in traj.events],
            "grip_width_m": round(motion.grip_width_m, 4),
            "ros2": f"ros2/{ros_file_stem(n)}.yaml",
        })
        first += count
        offset += traj.duration
    return {
        "format": FORMAT,
        "task": task,
        "robot": robot.name,
        "robot_description": robot.description,
        "joint_names": list(robot.joint_names),
        "gripper_joint": f"{robot.name}_finger_joint1",
        "units": {"t": "s", "q": "rad", "v": "rad/s", "a": "rad/s^2",
                  "gripper": "m per finger (0.04 open, 0.0 squeeze)"},
        "frame": f"{robot.name}_link0 (x forward, z up); TCP = hand + 0.1034 m along its z",
        "sample_dt": SAMPLE_DT,
        "duration_s": round(offset, 6),
        "actions": per_action,
    }


def sample_texts(motion, n: int, offset_s: float) -> dict:
    """Action `n`'s part of the samples, formatted: its items of trajectory.json's arrays (JSON, no brackets)
    and its rows of trajectory.csv.  Parts formatted apart join into exactly the text of the whole (the
    numbers are most of an export's time: ~0.25 s per format for 15 s of motion)."""
    traj: Trajectory = motion.trajectory
    skip = 0 if n == 0 else 1              # each action starts where the previous ended
    arrays = {"t": traj.t[skip:] + offset_s, "q": traj.q[skip:], "v": traj.v[skip:], "a": traj.a[skip:],
              "gripper": traj.gripper[skip:]}
    # Each number is written once, as json.dumps and csv.writer both write a float (its repr), and the text
    # joined from those: the same bytes in a third of the time of formatting each format apart.
    texts = {key: _float_texts(x, SAMPLE_DIGITS[key]) for key, x in arrays.items()}
    rows = {key: _rows(texts[key], arrays[key].shape[1]) for key in ("q", "v", "a")}
    json_texts = {key: ", ".join(f"[{', '.join(row)}]" for row in rows[key]) if key in rows else ", ".join(texts[key])
                  for key in SAMPLE_DIGITS}
    action = str(n)
    lines = [",".join([t, *q, *v, *a, g, action]) for t, q, v, a, g in
             zip(texts["t"], rows["q"], rows["v"], rows["a"], texts["gripper"])]
    return {"json": json_texts, "csv": "".join(line + CSV_LINE_END for line in lines)}


def _float_texts(x: np.ndarray, digits: int) -> list[str]:
    """Every value of `x`, rounded to `digits` decimals, as Python writes the float (repr: json.dumps and
    csv.writer write it so), in row-major order."""
    return list(map(repr, np.round(x, digits).ravel().tolist()))


def _rows(texts: list[str], width: int) -> list[list[str]]:
    return [texts[k:k + width] for k in range(0, len(texts), width)]


def trajectory_texts(head: dict, parts: list) -> tuple[str, str]:
    """trajectory.json and trajectory.csv from the head and each action's sample_texts, in order."""
    arrays = ", ".join(f'"{key}": [{", ".join(p["json"][key] for p in parts if p["json"][key])}]'
                       for key in SAMPLE_DIGITS)
    document = f"{json.dumps(head)[:-1]}, {arrays}}}"       # the arrays last, as json.dumps writes a whole dict
    buffer = io.StringIO()
    names = head["joint_names"]
    csv.writer(buffer, lineterminator=CSV_LINE_END).writerow(["t", *[f"q_{j}" for j in names], *[f"v_{j}" for j in names],
                                 *[f"a_{j}" for j in names], "gripper", "action"])
    return document, buffer.getvalue() + "".join(p["csv"] for p in parts)


def ros_file_stem(index: int) -> str:
    return f"action_{index + 1:02d}"


def _duration(seconds: float) -> dict:
    """builtin_interfaces/Duration."""
    ns = int(round(seconds * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def joint_trajectory(robot: Robot, q, v, a, dt: float) -> dict:
    """trajectory_msgs/msg/JointTrajectory through every `step`-th sample and the last (time from 0)."""
    step = max(1, int(round(dt / SAMPLE_DT)))
    keep = list(range(0, len(q), step))
    if keep[-1] != len(q) - 1:
        keep.append(len(q) - 1)
    positions, velocities = np.round(q[keep], 9).tolist(), np.round(v[keep], 6).tolist()
    accelerations = np.round(a[keep], 6).tolist()
    points = [{"positions": positions[i], "velocities": velocities[i], "accelerations": accelerations[i],
               "effort": [], "time_from_start": _duration(k * SAMPLE_DT)} for i, k in enumerate(keep)]
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "joint_names": list(robot.joint_names), "points": points}


def ros_steps(motion, robot: Robot = PANDA, dt: float = ROS_SAMPLE_DT) -> dict:
    """One action as the goals a ROS 2 user sends in order: arm trajectories between gripper goals."""
    traj: Trajectory = motion.trajectory
    steps, run, width = [], [], FINGER_OPEN * 2

    def flush():
        if not run:
            return
        i0, i1 = int(round(run[0][1] / SAMPLE_DT)), int(round(run[-1][2] / SAMPLE_DT))
        steps.append({"kind": "follow_joint_trajectory", "segments": [name for name, _, _ in run],
                      "goal": {"trajectory": joint_trajectory(robot, traj.q[i0:i1 + 1], traj.v[i0:i1 + 1],
                                                              traj.a[i0:i1 + 1], dt)}})
        run.clear()

    commands = dict((round(te, 6), e) for te, e in traj.events)
    for name, t0, t1 in traj.segments:
        command = commands.get(round(t0, 6)) if name in ("close", "open") else None
        if command is None:
            run.append((name, t0, t1))
            continue
        flush()
        if command == "close":
            width = motion.grip_width_m
            steps.append({"kind": "grasp", "segments": [name],
                          "goal": {"width": round(width, 4), "epsilon": {"inner": GRASP_EPSILON_M,
                                                                         "outer": GRASP_EPSILON_M},
                                   "speed": GRIPPER_SPEED_M_S, "force": GRASP_FORCE_N}})
        else:
            steps.append({"kind": "move", "segments": [name],
                          "goal": {"width": FINGER_OPEN * 2, "speed": GRIPPER_SPEED_M_S}})
    flush()
    return {"format": ROS_FORMAT, "robot": robot.name, "robot_description": robot.description,
            "action": {"pick": motion.action.pick, "place": motion.action.place},
            "point_spacing_s": dt, "steps": steps}


def ros_texts(motion, n: int, robot: Robot = PANDA) -> dict:
    """Action `n`'s ROS 2 steps as YAML and JSON, keyed by the file names they are written to."""
    doc = ros_steps(motion, robot)
    stem = f"ros2/{ros_file_stem(n)}"
    return {f"{stem}.yaml": yaml_text(doc), f"{stem}.json": json.dumps(doc)}


def action_texts(motion, n: int, offset_s: float, robot: Robot = PANDA) -> dict:
    """Everything the export writes for action `n` (starting `offset_s` into the sequence): one pure call, so
    that a worker process can format it while the next action is simulated."""
    return {"samples": sample_texts(motion, n, offset_s), "ros": ros_texts(motion, n, robot)}


def write_export(folder: Path, task: str, motions: list, robot: Robot = PANDA, texts: list | None = None):
    """FOLDER/trajectory.json and .csv, and FOLDER/ros2/action_NN.yaml and .json for each motion (each file
    written to a temporary file and renamed); `texts`: the motions' action_texts when formatted already.
    Returns (json path, csv path, the ROS 2 files' names relative to `folder`)."""
    folder = Path(folder)
    if texts is None:
        texts, offset = [], 0.0
        for n, motion in enumerate(motions):
            texts.append(action_texts(motion, n, offset, robot))
            offset += motion.trajectory.duration
    document, rows = trajectory_texts(trajectory_head(task, motions, robot), [t["samples"] for t in texts])
    json_path, csv_path = folder / "trajectory.json", folder / "trajectory.csv"
    atomic_write(json_path, document.encode())
    atomic_write(csv_path, rows.encode())
    (folder / "ros2").mkdir(parents=True, exist_ok=True)
    for old in (folder / "ros2").glob("action_*.*"):      # an earlier try's, in this folder of ours
        old.unlink()
    names = []
    for text in texts:
        for name, content in text["ros"].items():
            atomic_write(folder / name, content.encode())
            names.append(name)
    return json_path, csv_path, names


class BackgroundExport:
    """Each action's export formatted in a forked worker process while the next is simulated, written by
    `write` at the end.  The physics releases the GIL but formatting numbers holds it: on a thread beside the
    physics it slowed the physics by as much as it saved.  Where fork is missing, or should the worker fail,
    the files are formatted at the end as before: the same bytes either way."""

    def __init__(self, robot: Robot = PANDA):
        from core.workers import one_worker
        self.robot = robot
        self._pool = one_worker("fork")
        self._added: list = []           # (motion, future)
        self._offset = 0.0

    def add(self, motion) -> None:
        """Start formatting `motion`, the next action of the sequence."""
        future = None
        if self._pool is not None:
            future = self._pool.submit(action_texts, motion, len(self._added), self._offset, self.robot)
        self._added.append((motion, future))
        self._offset += motion.trajectory.duration

    def write(self, folder: Path, task: str, motions: list):
        """write_export of `motions` (those added, in order), with what the worker formatted."""
        texts = None
        if [m for m, _ in self._added] == list(motions) and all(f is not None for _, f in self._added):
            try:
                texts = [f.result() for _, f in self._added]
            except Exception:           # a dead worker: texts stays None, and they are formatted here
                pass
        self.close()
        return write_export(folder, task, motions, self.robot, texts)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


def yaml_text(doc) -> str:
    """`doc` (dicts, lists, str, int, float, bool, None) as block YAML with flow lists of scalars.

    PyYAML's dumpers represent every scalar in Python, even libyaml's: ~0.4 s for one action's 2500 points
    of 22 numbers, a tenth of a `plan`.  This writes the same document ~4x faster (96 ms against 390 ms for
    2500 points, on a loaded machine); `yaml.safe_load` reads it back equal (tests/test_trajectory.py)."""
    return "\n".join(_yaml_lines(doc, "")) + "\n"


def _yaml_lines(value, pad: str) -> list[str]:
    if isinstance(value, dict):
        if not value:
            return [pad + "{}"]
        lines = []
        for key, item in value.items():
            head = f"{pad}{_yaml_key(str(key))}:"
            if _flows(item):
                lines.append(f"{head} {_yaml_flow(item)}")
            else:
                lines.append(head)
                lines += _yaml_lines(item, pad + "  ")
        return lines
    if isinstance(value, list) and not _flows(value):
        lines = []
        for item in value:
            inner = [f"{pad}- {_yaml_flow(item)}"] if _flows(item) else _yaml_lines(item, pad + "  ")
            lines.append(pad + "- " + inner[0][len(pad) + 2:])
            lines += inner[1:]
        return lines
    return [pad + _yaml_flow(value)]


def _flows(value) -> bool:
    """Written on one line: a scalar, an empty collection, or a list of scalars."""
    if isinstance(value, dict):
        return not value
    if isinstance(value, list):
        return all(not isinstance(x, (dict, list)) for x in value)
    return True


def _yaml_flow(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_scalars(value)) + "]"
    return "{}" if isinstance(value, dict) else _yaml_scalar(value)


def _yaml_scalars(values: list) -> list[str]:
    """`_yaml_scalar` of each, with a fast path for a list of Python floats (a trajectory point): a float's repr
    is already its YAML scalar when it has a point; the rest (1e-06, inf, nan) take `_yaml_scalar`."""
    if all(type(x) is float for x in values):
        return [text if "." in text else _yaml_scalar(x) for text, x in zip(map(repr, values), values)]
    return [_yaml_scalar(x) for x in values]


_YAML_WORDS = {"y", "yes", "n", "no", "true", "false", "on", "off", "null", "~"}   # YAML 1.1 reads these as bool/null


@lru_cache(maxsize=256)
def _yaml_key(key: str) -> str:
    plain = key.replace("_", "a").isalnum() and key.isascii() and not key[0].isdigit() and key.lower() not in _YAML_WORDS
    return key if plain else json.dumps(key)


def _yaml_scalar(x) -> str:
    if x is None:
        return "null"
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        text = repr(float(x))
        if text in ("inf", "-inf", "nan"):
            return {"inf": ".inf", "-inf": "-.inf", "nan": ".nan"}[text]
        mantissa, e, exponent = text.partition("e")
        # YAML 1.1 (PyYAML, ROS 2's launch files) reads "1e-06" as a string: its floats need a point
        return mantissa + ("" if "." in mantissa else ".0") + e + exponent
    if isinstance(x, str):
        return json.dumps(x)        # a JSON string is a YAML double-quoted scalar
    raise TypeError(f"no YAML scalar for {type(x).__name__}")
