"""`plan`: from a start and a goal image to a proven execution (the product's main job).

read the two images -> choose the run (asked for, or the default of the task
the images show) -> locate both in its roadmap (refusing images that look
like no known state) -> the shortest paths -> an episode in the physics
simulation (open loop: the paths in turn until one reaches the goal; closed
loop: observe after every action, replan) -> verify (the simulated end
state, and its freshly rendered image in the goal node) -> write plan.json,
trajectories, replay and storyboard.
"""
from __future__ import annotations

import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core import artefacts, defaults
from core.errors import BadInput, Refused
from learning.reading import read_images, settle, settled, sure
from learning.run import Run
from pipeline.choose_run import choose_run, default_run, load_planning_run
from pipeline.observation import Observation, read_observation
from pipeline.report import PlanReport, Timings
from core.files import atomic_write_json
from scenes.robots import DEFAULT_ROBOT, ROBOTS
from scenes.rules import Action, get_task
from tamp.episode import Disturbances, Episode, FixedSequence, StopRule, run_episode

PlanRefused = Refused       # the name callers know: an input the planner cannot use (exit 2)


@dataclass
class PlanOptions:
    task: str | None = None         # plan with this task's shipped default
    run: str | None = None          # plan with this run folder
    out: str | Path = "plan_out"
    sim: bool = True                # lower, simulate and verify (else: the roadmap's actions only)
    html: bool = True               # the meshcat replay
    seed: int = 0                   # the checks' camera factors and the injected faults
    closed_loop: bool = False
    disturbances: Disturbances = field(default_factory=Disturbances)
    max_replans: int = defaults.MAX_REPLANS
    save_repairs: bool = False      # keep the closed loop's failed edges beside the run
    robot: str = DEFAULT_ROBOT      # the arm the trajectories are timed for, named for and checked against

    def check(self) -> None:
        from core import checks
        d = self.disturbances
        checks.between(d.perturb, 0.0, 1.0, "perturb", "perturbation probability")
        checks.between(d.slip, 0.0, 1.0, "slip", "slip probability")
        checks.whole_at_least(d.perturb_max, 0, "perturb_max", "perturbation limit")
        checks.whole_at_least(self.max_replans, 0, "max_replans", "replan limit")
        checks.whole_at_least(self.seed, 0, "seed", "seed")
        if self.closed_loop and not self.sim:
            raise BadInput("the closed loop needs the simulation: it cannot run without it", "closed_loop")
        if self.task is not None and self.run is not None:
            raise BadInput("give a task or a run, not both", "run")
        if self.robot not in ROBOTS:
            raise BadInput(f"unknown robot {self.robot!r}: one of {', '.join(ROBOTS)}", "robot")


# Drake's renderers draw only on the thread that made them (their EGL context): every render of a plan runs on
# this one thread, which also frees its renderers (task -> Renderer) when it ends at exit.  Not beside the
# physics: a render or a renderer's build holds the GIL in C++ for tens of milliseconds, and the physics waits
# for it after each trajectory segment (a one-action box-stacking plan simulated in 1.6-1.75 s beside them
# against 1.06-1.15 s after them, and its whole plan took 3.2 s against 2.7 s).
_RENDERERS = threading.local()
_CAMERA = ThreadPoolExecutor(max_workers=1, thread_name_prefix="camera")


def plan(start_path: str | Path, goal_path: str | Path, options: PlanOptions | None = None, *, log=None,
         also: tuple = (), **settings) -> PlanReport:
    """Plan (and unless `options.sim` is False, lower, simulate and verify); plan.json's report.

    `settings`: PlanOptions fields, for callers that set a few (`plan(s, g, task=..., sim=False)`).
    `also`: files in the plan folder that belong to this plan (the demo's rendered images).
    """
    options = options or PlanOptions(**settings)
    options.check()
    check_plan_output(Path(options.out), (start_path, goal_path), also)
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    timings, notes = Timings(), []
    with timings.phase("total_s"):
        with timings.phase("read_s"):
            start = read_observation(start_path, "start")
            goal = read_observation(goal_path, "goal")
            notes += start.notes + goal.notes
        with timings.phase("load_s"):           # mostly `import torch` in a fresh process (~1.8 s)
            run = choose_run(start, goal, options.task, options.run, notes)
            from pipeline.closed_loop import load_repairs
            repairs = load_repairs(run.path)
        _note_resizing(run, (start, goal), notes)
        with timings.phase("encode_s"):
            z = run.encode([start.rgb, goal.rgb])
        readings = _readings(run, z, (start, goal))
        try:
            _check_framing(run, z, (start, goal), readings)
            _settle_readings(run, readings, (start, goal))
            with timings.phase("roadmap_s"):
                found = _paths(run, z, (start, goal), repairs, readings)
        except Refused as refusal:             # the run was chosen: plan.json says why, and how sure each reading was
            _write_refusal(Path(options.out), run, readings, str(refusal), notes, also)
            raise
        report = _report(run, found, readings, start, goal, repairs, options, notes)
        log(f"{run.task}: start node {found.start_node}, goal node {found.goal_node}, {len(found.paths)} shortest "
            f"path(s) of {len(found.actions[0])} action(s); start state {report.start_state['state']} "
            f"({report.start_state['source']})")
        out = Path(options.out)
        out.mkdir(parents=True, exist_ok=True)
        artefacts.clear_artefact(out, "plan", keep=also)    # one plan's files in a plan folder
        undetermined = [role for role in ("start", "goal") if getattr(report, f"{role}_state")["state"] is None]
        if options.sim and undetermined:        # nothing to simulate from, or to check against
            report.verdict = "refused"
            report.stop_reason = (f"the {' and '.join(undetermined)} node's state is undetermined: "
                                  f"cannot set up or check a simulation")
            report.timings = dict(timings)
            write_plan(out, report, also)
            raise Refused(f"{report.stop_reason} (plan.json says so)")
        if options.sim:
            log("setting up the simulation ...")
            # Which camera took the start image (the checks look with it): before the closed loop, which
            # observes from the first action; after the open loop's execution otherwise.
            def find_view() -> str:
                with timings.phase("view_s"):
                    return _camera_view(run, start, report.start_state["state"], options.seed)
            view = find_view() if options.closed_loop else None
            with timings.phase("execute_s"):
                episode = _closed_loop(report, run, found, view, options, repairs, log) if options.closed_loop \
                    else _open_loop(report, run, found, options, log)
            view = view or find_view()
            with timings.phase("final_check_s"):
                _verify(report, run, episode, view, options, timings)
        with timings.phase("storyboard_s"):
            report.storyboard_file = _write_storyboard(run, report, start, goal, out)
    report.timings = dict(timings)
    write_plan(out, report, also)
    return report


# -- the output folder ----------------------------------------------------------------
PLAN_FILES = ("plan.json", "trajectory.json", "trajectory.csv", "replay.html", "final.png", "storyboard.png")


def check_plan_output(out: Path, inputs: tuple = (), keep: tuple = ()) -> None:
    """Before any work: `out` is new, empty or a previous plan folder (replaced), and replacing it loses no
    input (an image given as start or goal that the previous plan wrote there; `keep` names files that stay)."""
    artefacts.check_output_folder(out, "plan", replace=True, what="plan folder")
    previous = artefacts.read_manifest(out) or {"files": {}}
    for image in inputs:
        image = Path(image).resolve()
        if any(image == (out / name).resolve() for name in previous["files"] if name not in keep):
            raise BadInput(f"{image} is a file of the previous plan in {out}, which this plan replaces: copy it "
                           f"elsewhere first, or choose another --out")


def write_plan(out: Path, report: PlanReport, also: tuple = ()) -> None:
    """plan.json, then the manifest over the plan's files: the folder holds one whole plan."""
    for key in ("trajectory_file", "html_file", "storyboard_file"):      # names inside the plan folder
        value = getattr(report, key)
        if value is not None and Path(value).parent.resolve() == out.resolve():
            setattr(report, key, Path(value).name)
    _save_plan_json(out, report.as_dict(), also)


def _save_plan_json(out: Path, doc: dict, also: tuple) -> None:
    atomic_write_json(out / "plan.json", doc)
    artefacts.write_manifest(out, "plan", list(PLAN_FILES) + list(doc.get("ros2_files") or []) + list(also))


# -- locate and search ----------------------------------------------------------------
def _note_resizing(run: Run, observations, notes: list) -> None:
    size = run.config["hyperparameters"]["image_size"]
    for obs, role in zip(observations, ("start", "goal")):
        if obs.rgb.shape[0] != defaults.IMAGE_PX:
            notes.append(f"{role} image {obs.rgb.shape[0]}x{obs.rgb.shape[0]} resized to the model's {size}x{size} input")


def _check_framing(run: Run, z: np.ndarray, observations, readings: dict) -> None:
    """A non-square frame is read by the one rule (docs/formats.md): centre-cropped to a square, which is the
    training images' framing when the camera keeps their vertical field of view.  It is also read squashed
    whole, as a frame stretched from a square would be.  Where the two readings show different states, the
    crop stands only if it fits its node clearly better (distance over radius at most FRAMING_FIT_RATIO of the
    squashed reading's) or the occupancy head backs it; otherwise the tool cannot tell which framing the
    camera used, and refuses."""
    for zk, obs, (role, reading) in zip(z, observations, readings.items()):
        if obs.squashed is None:
            continue
        cropped, d_crop = run.roadmap.nearest(zk)
        squashed, d_squash = run.roadmap.nearest(run.encode([obs.squashed])[0])
        fit_crop, fit_squash = d_crop / run.roadmap.radius[cropped], d_squash / run.roadmap.radius[squashed]
        if cropped != squashed and fit_crop > defaults.FRAMING_FIT_RATIO * fit_squash \
                and not _cells_back_the_crop(run, reading, obs.squashed, squashed):
            raise Refused(f"{role} image {obs.path} is not square, and read centre-cropped or squashed whole it "
                          f"shows different states (nodes {cropped} and {squashed}) that fit about as well: the "
                          f"camera's framing is unclear; give a frame with the training images' vertical field "
                          f"of view, or a square image framed as they are")


def _cells_back_the_crop(run: Run, crop: dict, squashed_rgb: np.ndarray, squashed: int) -> bool:
    """The occupancy head reads the crop (its reading: nearest node and cells) surely as its node's state, and
    the squashed frame not as its own node's: the crop stands (val seeds 410000, 60 states a task at 640x480
    and 1280x720: every wide frame then read right, 356 of 360 before; no stretched frame read wrong, as
    before)."""
    from learning.occupancy import read_cells
    if run.occupancy is None:
        return False
    believed = [n["believed_state"] for n in run.nodes]
    cells, confidence = read_cells(run.occupancy, [squashed_rgb])
    squashed_reading = {"cells": cells[0], "cell_confidence": float(confidence[0])}
    return bool(sure(crop) and crop["cells"] == believed[crop["node"]]
                and not (sure(squashed_reading) and cells[0] == believed[squashed]))


def _readings(run: Run, z: np.ndarray, observations) -> dict:
    return dict(zip(("start", "goal"), read_images(run, z, [o.rgb for o in observations])))


def _settle_readings(run: Run, readings: dict, observations) -> None:
    """An image about as near two nodes could show either state, and one whose cells contradict its node
    cannot be trusted: refuse rather than guess (a wrong plan is worse than none).  Each reading says how it
    was settled (`read_by`); one settled as another node takes that node."""
    believed = [n["believed_state"] for n in run.nodes]
    for (role, reading), obs in zip(readings.items(), observations):
        verdict = settle(reading, believed)
        cells = (f"; its cells read {reading['cells']} (confidence {reading['cell_confidence']:.2f})"
                 if "cells" in reading else "")
        if verdict == "margin":
            raise Refused(f"{role} image {obs.path} reads almost as well as two states (margin {reading['margin']:.2f} "
                          f"< {defaults.MIN_READING_MARGIN}){cells}: the tool cannot tell which it shows")
        if verdict == "cells":
            raise Refused(f"{role} image {obs.path} reads as node {reading['node']} ({believed[reading['node']]})"
                          f"{cells}: the two readings disagree, and the tool cannot tell which state it shows")
        reading.update(settled(reading, verdict, believed))


def _write_refusal(out: Path, run: Run, readings: dict, why: str, notes: list, also: tuple) -> None:
    from pipeline.closed_loop import confidence
    out.mkdir(parents=True, exist_ok=True)
    artefacts.clear_artefact(out, "plan", keep=also)
    doc = {"task": run.task, "run": str(run.path), "verdict": "refused", "stop_reason": why,
           "actions": [], "confidence": confidence(run.roadmap, [], readings, {}), "notes": notes}
    doc["confidence"]["score"] = 0.0
    _save_plan_json(out, doc, also)


def _paths(run: Run, z: np.ndarray, observations, repairs, readings: dict):
    """The roadmap's shortest paths between the two images' nodes, avoiding edges that failed before."""
    from learning.roadmap import Refusal
    found = run.roadmap.plan(z[0], z[1], avoid=repairs, nodes=(readings["start"]["node"], readings["goal"]["node"]),
                             reach=(readings["start"].get("reach", 1.0), readings["goal"].get("reach", 1.0)))
    if isinstance(found, Refusal):
        path = observations[0 if found.which == "start" else 1].path
        raise Refused(f"{found.which} image {path} looks like no known state of {run.task}: it is "
                      f"{found.distance:.3g} from the nearest roadmap node, beyond that node's radius "
                      f"{found.radius:.3g}")
    if found is None:
        raise Refused(f"the goal is not reachable in the {run.task} roadmap from the start's node "
                      f"(the nodes lie in different components)")
    return found


def _report(run: Run, found, readings: dict, start: Observation, goal: Observation, repairs, options: PlanOptions,
            notes: list) -> PlanReport:
    from pipeline.closed_loop import confidence
    believed = [n["believed_state"] for n in run.nodes]
    states = {role: {"state": believed[node], "source": f"believed ({role} node)" if believed[node] is not None
                     else f"undetermined ({role} node {node}: the action records do not settle its state)"}
              for role, node in (("start", found.start_node), ("goal", found.goal_node))}
    return PlanReport(
        task=run.task, run=str(run.path), start_node=found.start_node, goal_node=found.goal_node,
        start_state=states["start"], goal_state=states["goal"], paths_found=len(found.paths),
        nodes=found.paths[0], states=[believed[k] for k in found.paths[0]],
        actions=[Action(*a).as_dict() for a in found.actions[0]], support=found.support[0],
        confidence=confidence(run.roadmap, found.paths[0], readings, repairs),
        closed_loop=options.closed_loop, robot=options.robot, notes=notes)


# -- the episode ----------------------------------------------------------------------
def _executor(run: Run, start_state: str, options: PlanOptions, log):
    from tamp.execute import Executor
    return Executor(run.task, start_state, Path(options.out), html=options.html, log=log, robot=options.robot)


def _open_loop(report: PlanReport, run: Run, found, options: PlanOptions, log) -> Episode | None:
    """The paths in turn until one reaches the goal (a fault-free run only: with faults one episode)."""
    from tamp.execute import check_sequence
    from scenes.rules import BadState
    start_state, goal_state = report.start_state["state"], report.goal_state["state"]
    tries = 1 if options.disturbances.active else defaults.MAX_PATHS_TRIED
    believed = [n["believed_state"] for n in run.nodes]
    episode = None
    for k, (nodes, actions) in enumerate(zip(found.paths[:tries], found.actions[:tries])):
        acts = [Action(*a) for a in actions]
        tried = {"nodes": nodes, "actions": [a.as_dict() for a in acts]}
        try:
            check_sequence(run.task, start_state, acts)
        except BadState as illegal:
            report.paths_tried.append({**tried, "ok": False, "why": f"by the task rules: {illegal}"})
            log(f"path {k + 1}: refused by the task rules: {illegal}")
            continue
        episode = run_episode(_executor(run, start_state, options, log), FixedSequence(acts),
                              rng=np.random.default_rng(options.seed), disturbances=options.disturbances,
                              stop=StopRule(at_failure=True))
        reached = episode.execution.final_state == goal_state
        why = "" if reached else (episode.stop_reason or f"ended in {episode.execution.final_state}, "
                                                         f"not the goal {goal_state}")
        report.paths_tried.append({**tried, "ok": reached, "why": why})
        report.nodes, report.states, report.support = nodes, [believed[n] for n in nodes], found.support[k]
        report.executed_nodes = list(nodes)
        if reached:
            break
        log(f"path {k + 1} failed: {why}")
    return episode


def _closed_loop(report: PlanReport, run: Run, found, view: str, options: PlanOptions, repairs,
                 log) -> Episode:
    """Act, observe with a fresh camera image, replan when off the plan; the failed edges kept as repairs."""
    from pipeline.closed_loop import RoadmapPolicy, save_repairs
    rng = np.random.default_rng(options.seed)
    policy = RoadmapPolicy(run.roadmap, found.start_node, found.goal_node, repairs, options.max_replans, log)
    episode = run_episode(_executor(run, report.start_state["state"], options, log), policy, rng=rng,
                          disturbances=options.disturbances,
                          stop=StopRule(at_failure=False, max_steps=policy.step_budget(defaults.CLOSED_LOOP_STEPS)),
                          observe=lambda state: run.locate(_render(run, state, view, int(rng.integers(1 << 30)))))
    report.replans, report.observed_nodes = policy.replans, policy.observed_nodes
    report.executed_nodes = [n for n in policy.observed_nodes if n is not None]
    if options.save_repairs:
        report.repairs_file = str(save_repairs(run.path, policy.failures))
    return episode


# -- verify ---------------------------------------------------------------------------
def _verify(report: PlanReport, run: Run, episode: Episode | None, view: str, options: PlanOptions,
            timings: Timings) -> None:
    """Copy the episode into the report; success: the simulated end state is the goal node's believed state
    and a fresh camera image of it lands in the goal node."""
    if episode is None:                 # every path was refused by the task rules
        report.verdict = "failed"
        report.stop_reason = "no path is legal from the start state"
        return
    executed = episode.execution
    d = executed.as_dict()
    goal_state = report.goal_state["state"]
    reached = executed.final_state == goal_state
    report.actions, report.motion = d["actions"], d["motion"]
    report.trajectory_file, report.html_file = d["trajectory_file"], d["html_file"]
    report.robot, report.ros2_files = d["robot"], d["ros2_files"]
    report.steps = [s.as_dict() for s in episode.steps]
    report.perturbations = episode.perturbations
    report.stop_reason = episode.stop_reason or ("" if reached else f"ended in {executed.final_state}, "
                                                                    f"not the goal {goal_state}")
    for key, value in d["timings"].items():
        timings[f"execute_{key}"] = value
    if executed.final_state is not None:
        report.final_observation = _final_check(run, executed.final_state, view, options.seed, Path(options.out),
                                                report.goal_node)
    in_goal = bool(report.final_observation and report.final_observation["in_goal_node"])
    report.simulation = {**d["simulation"], "reached_goal_state": reached, "success": reached and in_goal}
    if reached and not in_goal:
        report.stop_reason = "the simulated end state is the goal node's, but its camera image lands in another node"
    report.verdict = "success" if report.simulation["success"] else "failed"


VIEW_PROBES = 3             # renders a view of the start node's state, to tell which camera took the start image


def _camera_view(run: Run, start: Observation, state: str, seed: int) -> str:
    """Which of the task's cameras took the start image, from its pixels: the view whose renders of the
    start node's believed state (fresh factors) look most like it.  The checks then look with it."""
    return _CAMERA.submit(_camera_view_here, run, start, state, seed).result()


def _camera_view_here(run: Run, start: Observation, state: str, seed: int) -> str:
    from learning.nodes import signature, signature_distances
    _renderer(run.task)         # made here, where the final check renders too, even with only one view
    views = get_task(run.task).views
    if len(views) == 1:
        return views[0]
    target = signature(start.rgb)[None, :]
    def distance(view):
        probes = [signature(_render_here(run, state, view, seed + 104729 * k)) for k in range(VIEW_PROBES)]
        return float(signature_distances(np.stack(probes), target).min())
    return min(views, key=distance)


def _render(run: Run, state: str, view: str, seed: int) -> np.ndarray:
    """`state` as the camera would see it now: seeded fresh factors, the run's distractors."""
    return _CAMERA.submit(_render_here, run, state, view, seed).result()


# plan's renders (the view probes, the final check, the closed loop's camera) light the scene with one rig, fresh
# factors otherwise: a renderer a rig, and building all four took ~0.35 s of every simulated plan (one, ~0.08 s).
CHECK_LIGHT_RIG = 0


def _render_here(run: Run, state: str, view: str, seed: int) -> np.ndarray:
    from scenes.observe import render_seeded
    return render_seeded(_renderer(run.task), state, view, seed, run.distractors, rig=CHECK_LIGHT_RIG)[0]


def _renderer(task: str):
    from scenes.observe import Renderer
    made = _RENDERERS.__dict__
    return made.get(task) or made.setdefault(task, Renderer(task, light_rig_count=CHECK_LIGHT_RIG + 1))


def _final_check(run: Run, state: str, view: str, seed: int, out: Path, goal_node: int) -> dict:
    """Render the simulated end state as the camera would see it (fresh factors), encode, find its node."""
    from scenes.images import write_png
    rgb = _render(run, state, view, seed + 7919)
    path = out / "final.png"
    write_png(path, rgb)
    node, dist = run.locate(rgb)
    return {"image": str(path), "view": view, "node": node, "in_goal_node": node is not None and node == goal_node,
            "distance": round(float(dist), 5)}


# -- write ----------------------------------------------------------------------------
def _write_storyboard(run: Run, report: PlanReport, start: Observation, goal: Observation, out: Path) -> str:
    from pipeline.storyboard import storyboard
    from scenes.images import read_rgb
    panels = [(start.rgb, f"start\n{report.start_state['state']}")]
    for k in report.executed_nodes or report.nodes:
        panels.append((read_rgb(run.path / run.nodes[k]["image"]), f"node {k}\n{run.nodes[k]['believed_state']}"))
    arrows = ["start"] + [f"{a['pick']}->{a['place']}" for a in report.actions]
    final = report.final_observation
    if final:
        panels.append((read_rgb(final["image"]), f"simulated end\n{report.simulation['final_state']}"))
        arrows.append("sim")
    panels.append((goal.rgb, f"goal\n{report.goal_state['state']}"))
    arrows.append("in goal node" if final and final.get("in_goal_node") else "=? goal")
    path = out / "storyboard.png"
    storyboard(panels, arrows, path)
    return str(path)


__all__ = ["plan", "PlanOptions", "PlanReport", "PlanRefused", "default_run", "load_planning_run"]
