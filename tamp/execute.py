"""One simulated execution stepped an action at a time (`Executor`), and the `execute` command's one function.

Each action is lowered from the objects' poses as the simulation left them
(the planner sees where things really are, as a robot with perception
would) and simulated before the next is lowered.  The loop over actions is
`tamp.episode.run_episode`'s: `execute` runs the open loop, which stops at
the first action that cannot be lowered or whose simulated outcome is not
the state the task rules expect.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.defaults import SLIP_OPEN_AFTER_S
from core import artefacts
from core.files import atomic_write
from scenes.robots import DEFAULT_ROBOT, get_robot
from scenes.rules import Action, get_task
from tamp.episode import FixedSequence, run_episode
from tamp.export import BackgroundExport
from tamp.lower import ActionMotion, lower_action
from tamp.scene import PlanningScene, cell_pose, poses_for_state
from tamp.asleep import sleeping_objects
from tamp.simulate import SLEEP_MARGIN_M, Faults, Simulation, placement_error_m
from tamp.timing import build_trajectory


@dataclass
class Execution:
    """What `execute` returns: per action the lowering and the simulated verdict."""
    task: str
    start_state: str
    actions: list
    motions: list = field(default_factory=list)
    verdicts: list = field(default_factory=list)     # dicts, one per simulated action
    final_state: str | None = None
    success: bool = False
    timings: dict = field(default_factory=dict)
    trajectory_file: str | None = None
    trajectory_csv: str | None = None
    ros_files: list = field(default_factory=list)     # relative to the output folder
    robot: str = DEFAULT_ROBOT
    html_file: str | None = None
    html_note: str = ""
    sim_time_s: float = 0.0
    sim_wall_s: float = 0.0

    def as_dict(self) -> dict:
        """DESIGN.md's keys from `actions` on, plus `start_state`."""
        motion = []
        for m in self.motions:
            motion.append({"ok": m.ok, "duration_s": round(m.duration_s, 3), "planning_s": round(m.planning_s, 3),
                           "grasp": m.grasp, "reason": m.reason,
                           "segments": [{"name": s[0], "method": s[1], "waypoints": 0 if s[2] is None else len(s[2])}
                                        for s in m.segments]})
        errors = [v["placement_error_m"] for v in self.verdicts if v.get("placement_error_m") is not None]
        return {
            "start_state": self.start_state,
            "actions": [a.as_dict() for a in self.actions],
            "motion": motion,
            "simulation": {
                "ran": bool(self.verdicts) or not self.actions,
                "final_state": self.final_state,
                "success": self.success,
                "per_action": self.verdicts,
                "sim_time_s": round(self.sim_time_s, 3),
                "real_time_factor": round(self.sim_time_s / self.sim_wall_s, 3) if self.sim_wall_s > 0 else None,
                "placement_error_m": {"median": float(np.median(errors)), "max": float(np.max(errors))} if errors else None,
            },
            "robot": self.robot,
            "trajectory_file": self.trajectory_file,
            "ros2_files": list(self.ros_files),
            "html_file": self.html_file,
            "timings": {k: round(v, 3) for k, v in self.timings.items()},
        }


_SCENES: dict = {}


def planning_scene(task: str, robot: str = DEFAULT_ROBOT) -> PlanningScene:
    """One planning model per task, robot and process (its objects are set per query)."""
    if (task, robot) not in _SCENES:
        _SCENES[task, robot] = PlanningScene(task, get_robot(robot))
    return _SCENES[task, robot]


def check_sequence(task: str, start_state: str, actions: list[Action]) -> list[str]:
    """The expected state after each action; raises BadState naming the rule an action breaks."""
    from scenes.rules import BadState
    rules = get_task(task)
    rules.check_state(start_state)
    states, state = [], start_state
    for n, action in enumerate(actions, 1):
        problem = rules.why_illegal(state, action)
        if problem:
            raise BadState(f"action {n} ({action}) is illegal in state {state}: {problem}")
        state = rules.apply(state, action)
        states.append(state)
    return states


def _make_meshcat():
    """A Meshcat server on a free local port, or (None, why)."""
    try:
        from pydrake.geometry import Meshcat, MeshcatParams
        params = MeshcatParams()
        meshcat = Meshcat(params)
        meshcat.SetCameraPose([1.6, -1.2, 1.0], [0.5, 0.0, 0.15])   # over the table, from the front right
        return meshcat, ""
    except Exception as error:      # no free port, no loopback: still simulate, just without a replay
        return None, f"no meshcat replay: {error}"


class Executor:
    """One simulated execution, stepped one action at a time (open or closed loop).

    Each action is lowered from the objects' poses as the simulation left
    them and then simulated; `perturb` and a per-step slip inject the faults
    a real lab has (someone moves an object, a grasp loses it).
    """

    def __init__(self, task: str, start_state: str, out_dir: Path | None = None, *, html: bool = True,
                 faults: Faults | None = None, log=None, robot: str = DEFAULT_ROBOT):
        self.log = log or (lambda text: print(text, file=sys.stderr))
        self.task = task
        self.rules = get_task(task)
        self.rules.check_state(start_state)
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.result = Execution(task, start_state, [], robot=robot)
        self._t_all = time.perf_counter()
        t0 = time.perf_counter()
        # Forked first, before this process starts the checker's and meshcat's threads.
        self.export = BackgroundExport(get_robot(robot)) if self.out_dir is not None else None
        self.scene = planning_scene(task, robot)
        self.meshcat, self.result.html_note = _make_meshcat() if html and out_dir is not None else (None, "")
        self.faults = faults or Faults()
        self.sim = Simulation(task, meshcat=self.meshcat, faults=self.faults)
        self.sim.reset(poses_for_state(task, start_state), self.scene.home)
        self.sim.start_recording()
        self.sim.run(build_trajectory([], self.scene.home))     # let the objects settle on their supports
        self.result.timings.update({"setup_s": time.perf_counter() - t0, "lowering_s": 0.0, "simulation_s": 0.0})
        self.q_start = self.scene.home
        self.executed: list = []             # the motions simulated, in order (what the export holds)
        self.state: str | None = start_state

    def step(self, action: Action, slip: bool = False, home: bool = True) -> dict:
        """Lower and simulate one action; the verdict dict: success when the simulated state is what the
        task rules make of the state before it.

        `home=False`: the arm stays at the retreat pose, for an open-loop next action (no camera look between)."""
        r = self.result
        want = None
        if self.state is not None and self.rules.is_legal(self.state, action):
            want = self.rules.apply(self.state, action)
        r.actions.append(action)
        t0 = time.perf_counter()
        poses = self.sim.read().poses()
        motion: ActionMotion = lower_action(self.scene, poses, action, self.q_start, home)
        r.timings["lowering_s"] += time.perf_counter() - t0
        r.motions.append(motion)
        n = len(r.actions)
        if not motion.ok:
            self.log(f"action {n} {action}: motion failed: {motion.reason}")
            return {"action": action.as_dict(), "success": False, "state": self.state, "expected_state": want,
                    "reason": f"motion: {motion.reason}", "placement_error_m": None, "lowered": False}
        if self.export is not None:
            self.export.add(motion)             # its files are formatted while it is simulated
        t0 = time.perf_counter()
        saved = self.faults.open_early_s
        if slip:
            self.faults.open_early_s = SLIP_OPEN_AFTER_S
        try:
            outcome = self.sim.run(motion.trajectory, sleeping_objects(self.scene, motion, poses, SLEEP_MARGIN_M))
        finally:
            self.faults.open_early_s = saved
        r.timings["simulation_s"] += time.perf_counter() - t0
        r.sim_time_s += outcome.sim_time_s
        r.sim_wall_s += outcome.wall_s
        self.executed.append(motion)
        self.q_start = motion.trajectory.q[-1]
        moved = next((x for x in outcome.readings if x.index == motion.object_index), None)
        ok = want is not None and outcome.state == want
        reason = "" if ok else ("; ".join(outcome.problems) or f"simulated state {outcome.state}, expected {want}")
        error = placement_error_m(self.task, moved) if moved is not None else None
        verdict = {"action": action.as_dict(), "success": ok, "state": outcome.state, "expected_state": want,
                   "reason": reason, "placement_error_m": None if error is None else round(error, 5),
                   "lowered": True, "slipped": slip}
        r.verdicts.append(verdict)
        self.state = outcome.state
        self.log(f"action {n} {action}: lowered in {motion.planning_s:.2f} s, {outcome.sim_time_s:.1f} s "
                 f"simulated in {outcome.wall_s:.1f} s: {'ok' if ok else 'FAILED: ' + reason}")
        return verdict

    def perturb(self, rng) -> dict | None:
        """Someone moves one object to a random free cell that keeps the state valid (in the world only)."""
        state = self.sim.read().state
        if state is None:
            return None
        moves = []
        for a in (k for k, c in enumerate(state) if c == "1"):
            for b in (k for k, c in enumerate(state) if c == "0"):
                new = state[:a] + "0" + state[a + 1:]
                new = new[:b] + "1" + new[b + 1:]
                if self.rules.is_state(new):
                    moves.append((a, b, new))
        if not moves:
            return None
        a, b, new = moves[int(rng.integers(len(moves)))]
        reading = next(x for x in self.sim.read().readings if x.cell == a)
        self.sim.move_object(reading.index, cell_pose(self.task, b, reading.index, reading.yaw))
        self.sim.run(build_trajectory([], self.q_start))        # the object settles where it was put
        self.state = self.sim.read().state
        self.log(f"perturbation: someone moved the object in cell {a} to cell {b} (state {self.state})")
        return {"from": a, "to": b, "state": self.state}

    def finish(self) -> Execution:
        """Stop the recording, write trajectory and replay, and close the books."""
        r = self.result
        self.sim.finish_recording()
        r.final_state = self.state          # the start state when no action ran
        r.success = len(r.verdicts) == len(r.actions) and all(v["success"] for v in r.verdicts)
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            json_path, csv_path, r.ros_files = self.export.write(self.out_dir, self.task, self.executed)
            r.trajectory_file, r.trajectory_csv = str(json_path), str(csv_path)
            r.timings["export_s"] = time.perf_counter() - t0
            if self.meshcat is not None:
                t0 = time.perf_counter()
                atomic_write(self.out_dir / "replay.html", self.meshcat.StaticHtml().encode())
                r.html_file = str(self.out_dir / "replay.html")
                r.timings["html_s"] = time.perf_counter() - t0
        r.timings["total_s"] = time.perf_counter() - self._t_all
        return r


def execute(task: str, start_state: str, actions: list[Action], out_dir: Path | None = None, *,
            html: bool = True, faults: Faults | None = None, log=None, robot: str = DEFAULT_ROBOT) -> Execution:
    """Lower and simulate `actions` from `start_state` (open loop: stop at the first failure).

    `out_dir` (new, empty, or a previous execution's folder, whose files are replaced) gets the
    trajectory, the replay and a manifest of them.
    """
    check_sequence(task, start_state, actions)
    if out_dir is not None:
        out_dir = Path(out_dir)
        artefacts.check_output_folder(out_dir, "execution", replace=True, what="output folder")
        out_dir.mkdir(parents=True, exist_ok=True)
        artefacts.clear_artefact(out_dir, "execution")
    executor = Executor(task, start_state, out_dir, html=html, faults=faults, log=log, robot=robot)
    result = run_episode(executor, FixedSequence(actions)).execution
    result.actions = list(actions)
    if out_dir is not None:
        artefacts.write_manifest(out_dir, "execution", list(EXECUTION_FILES) + result.ros_files)
    return result


EXECUTION_FILES = ("trajectory.json", "trajectory.csv", "replay.html")
