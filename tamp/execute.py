"""Lower and simulate an action sequence from a start state: the `execute` command's one function.

Each action is lowered from the objects' poses as the simulation left them
(the planner sees where things really are, as a robot with perception
would) and simulated before the next is lowered; the sequence stops at the
first action that cannot be lowered or whose simulated outcome is not the
state the task rules expect.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenes.files import atomic_write
from scenes.rules import Action, get_task
from tamp.export import trajectory_document, write_trajectory
from tamp.lower import ActionMotion, lower_action
from tamp.scene import PlanningScene, poses_for_state
from tamp.simulate import Faults, Simulation, placement_error_m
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
                "ran": bool(self.verdicts),
                "final_state": self.final_state,
                "success": self.success,
                "per_action": self.verdicts,
                "sim_time_s": round(self.sim_time_s, 3),
                "real_time_factor": round(self.sim_time_s / self.sim_wall_s, 3) if self.sim_wall_s > 0 else None,
                "placement_error_m": {"median": float(np.median(errors)), "max": float(np.max(errors))} if errors else None,
            },
            "trajectory_file": self.trajectory_file,
            "html_file": self.html_file,
            "timings": {k: round(v, 3) for k, v in self.timings.items()},
        }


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


def execute(task: str, start_state: str, actions: list[Action], out_dir: Path | None = None, *,
            html: bool = True, faults: Faults | None = None, log=None) -> Execution:
    """Lower and simulate `actions` from `start_state`; write trajectory and replay into `out_dir`."""
    log = log or (lambda text: print(text, file=sys.stderr))
    expected = check_sequence(task, start_state, actions)
    result = Execution(task, start_state, list(actions))
    t_all = time.perf_counter()
    t0 = time.perf_counter()
    scene = PlanningScene(task)
    meshcat, note = _make_meshcat() if html and out_dir is not None else (None, "")
    result.html_note = note
    sim = Simulation(task, meshcat=meshcat, faults=faults)
    sim.reset(poses_for_state(task, start_state), scene.home)
    sim.start_recording()
    sim.run(build_trajectory([], scene.home))         # let the objects settle on their supports
    result.timings["setup_s"] = time.perf_counter() - t0
    lowering_s = simulation_s = 0.0
    q_start = scene.home
    trajectories = []
    state = start_state
    for n, (action, want) in enumerate(zip(actions, expected), 1):
        t0 = time.perf_counter()
        motion: ActionMotion = lower_action(scene, sim.read().poses(), action, q_start)
        lowering_s += time.perf_counter() - t0
        result.motions.append(motion)
        if not motion.ok:
            log(f"action {n}/{len(actions)} {action}: motion failed: {motion.reason}")
            break
        t0 = time.perf_counter()
        outcome = sim.run(motion.trajectory)
        simulation_s += time.perf_counter() - t0
        result.sim_time_s += outcome.sim_time_s
        result.sim_wall_s += outcome.wall_s
        trajectories.append(motion.trajectory)
        q_start = motion.trajectory.q[-1]
        moved = next((r for r in outcome.readings if r.index == motion.object_index), None)
        ok = outcome.state == want
        reason = "" if ok else ("; ".join(outcome.problems) or f"simulated state {outcome.state}, expected {want}")
        error = placement_error_m(task, moved) if moved is not None else None
        result.verdicts.append({"action": action.as_dict(), "success": ok, "state": outcome.state,
                                "expected_state": want, "reason": reason,
                                "placement_error_m": None if error is None else round(error, 5)})
        state = outcome.state
        log(f"action {n}/{len(actions)} {action}: lowered in {motion.planning_s:.2f} s, "
            f"{outcome.sim_time_s:.1f} s simulated in {outcome.wall_s:.1f} s: {'ok' if ok else 'FAILED: ' + reason}")
        if not ok:
            break
    sim.finish_recording()
    result.final_state = state if result.verdicts else None
    result.success = len(result.verdicts) == len(actions) and all(v["success"] for v in result.verdicts)
    result.timings.update({"lowering_s": lowering_s, "simulation_s": simulation_s})
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        done = [m.action for m in result.motions if m.ok][:len(trajectories)]
        json_path, csv_path = write_trajectory(out_dir / "trajectory.json", trajectory_document(task, done, trajectories))
        result.trajectory_file, result.trajectory_csv = str(json_path), str(csv_path)
        if meshcat is not None:
            t0 = time.perf_counter()
            atomic_write(out_dir / "replay.html", meshcat.StaticHtml().encode())
            result.html_file = str(out_dir / "replay.html")
            result.timings["html_s"] = time.perf_counter() - t0
    result.timings["total_s"] = time.perf_counter() - t_all
    return result
