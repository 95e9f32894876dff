"""`plan`: from a start and a goal image to a proven execution (the product's main job).

1. read both images; pick the run (`--run`, the shipped default of `--task`,
   or the default whose roadmap the images fit best);
2. encode them, take their roadmap nodes, refuse images that look like no
   known state (the roadmap's refusal radius);
3. all shortest paths -> actions; lower and simulate them (tamp) from the
   true start state when the start PNG carries it, else from the start
   node's believed state; try the paths in order until one succeeds;
4. render the final simulated state with fresh camera factors, encode it
   and check it lands in the goal node;
5. write plan.json, the trajectories, the meshcat replay and a storyboard.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.observation import BadImage, Observation, model_input, read_observation
from scenes.files import atomic_write_json
from scenes.rules import Action, get_task

DEFAULTS_DIR = Path(__file__).resolve().parents[1] / "models"
MAX_PATHS_TRIED = 5
DATASET_IMAGE_PX = 256


class PlanRefused(ValueError):
    """An input the planner cannot use (exit 2): far from every node, other task, unreachable goal."""


@dataclass
class LoadedRun:
    path: Path
    task: str
    model: object
    config: dict
    roadmap: object
    nodes: list             # nodes.json entries (believed state, image)
    appearance: np.ndarray | None = None    # signatures of training images (learning.nodes), to recognise the task
    appearance_reach: float | None = None
    distractors: int = 0                    # as in its training data: what the camera checks render

    def locate(self, rgb: np.ndarray) -> tuple[int | None, float]:
        """The roadmap node an image lands in (None beyond the nearest node's radius) and its distance."""
        node, dist = self.roadmap.nearest(self.encode([Observation("camera", rgb)])[0])
        return (node if node >= 0 and dist <= self.roadmap.radius[node] else None), dist

    def encode(self, observations: list[Observation]) -> np.ndarray:
        from learning.train import encode
        size = self.config["hyperparameters"]["image_size"]
        return encode(self.model, np.stack([model_input(o, size) for o in observations]))


def default_run(task: str) -> Path:
    return DEFAULTS_DIR / task


_RUNS: dict = {}          # path -> (config.json mtime, LoadedRun): a process plans many times from one run
_RENDERERS: dict = {}


def load_planning_run(path: str | Path) -> LoadedRun:
    path = Path(path)
    try:
        stamp = (path / "config.json").stat().st_mtime_ns
    except OSError:
        stamp = None
    cached = _RUNS.get(str(path.resolve()))
    if cached is not None and stamp is not None and cached[0] == stamp:
        return cached[1]
    loaded = _load_planning_run(path)
    _RUNS[str(path.resolve())] = (stamp, loaded)
    return loaded


def _load_planning_run(path: Path) -> LoadedRun:
    from learning.nodes import load_nodes
    from learning.roadmap import Roadmap
    from learning.run import BadRun, load_run
    path = Path(path)
    model, config = load_run(path)
    if not (path / "roadmap.json").exists():
        raise BadRun(f"run {path} has no roadmap (roadmap.json); train it again")
    nodes = load_nodes(path)
    roadmap = Roadmap.load(path)
    if len(nodes) != roadmap.n_nodes:
        raise BadRun(f"run {path} has no nodes.json matching its roadmap (train writes it)")
    import json
    from learning.nodes import load_appearance
    meta = json.loads((path / "meta.json").read_text()) if (path / "meta.json").exists() else {}
    return LoadedRun(path, config["task"], model, config, roadmap, nodes, load_appearance(path),
                     distractors=int(meta.get("distractors", 0) or 0))


def _fit(run: LoadedRun, z: np.ndarray) -> float:
    """How well an encoding fits the roadmap: distance to the nearest node over that node's radius."""
    node, dist = run.roadmap.nearest(z)
    return dist / float(run.roadmap.radius[node]) if node >= 0 else float("inf")


def _defaults() -> list[Path]:
    return [f for f in sorted(DEFAULTS_DIR.iterdir()) if (f / "config.json").exists()] if DEFAULTS_DIR.exists() else []


BLANK_STD = 4.0             # grey levels: an image this flat shows no scene
APPEARANCE_MARGIN = 1.15    # a scene is "known" within 1.15x the farthest training image's nearest neighbour


def _appearance_reach(run: LoadedRun) -> float:
    """How far from its nearest neighbour a training image of this run can lie (leave one out, max)."""
    if run.appearance_reach is None:
        from learning.nodes import signature_distances
        d = signature_distances(run.appearance, run.appearance)
        np.fill_diagonal(d, np.inf)
        run.appearance_reach = float(d.min(1).max())
    return run.appearance_reach


def recognise_task(obs: Observation, runs: list[LoadedRun]) -> str | None:
    """The task whose training images the observation's layout is nearest to (signatures, pixels).

    A roadmap's radius alone lets some pictures through (an encoder maps every
    image somewhere); the scenes themselves differ plainly.  Raises PlanRefused
    for a flat (blank) image or one farther from every task's images than
    their own spread (noise, another world).
    """
    import cv2
    from learning.nodes import signature, signature_distances
    grey = cv2.cvtColor(np.ascontiguousarray(obs.rgb), cv2.COLOR_RGB2GRAY)
    if float(grey.std()) < BLANK_STD:
        raise PlanRefused(f"image {obs.path} is blank (uniform): it shows no scene")
    sig = signature(obs.rgb)
    best, best_d, best_ratio = None, float("inf"), float("inf")
    for run in runs:
        if run.appearance is None:
            continue
        d = float(signature_distances(run.appearance, sig[None, :]).min())
        if d < best_d:      # the nearest training image decides the task; its own spread decides "known"
            best, best_d = run.task, d
            best_ratio = d / (_appearance_reach(run) * APPEARANCE_MARGIN)
    if best is not None and best_ratio > 1.0:
        raise PlanRefused(f"image {obs.path} looks like none of the scenes the models know "
                          f"(no training image of any task is as far from it)")
    return best


def _recognise(obs: Observation, role: str, runs: list[LoadedRun]) -> str | None:
    """recognise_task, its refusal naming the image's role ("start"/"goal")."""
    try:
        return recognise_task(obs, runs)
    except PlanRefused as refusal:
        raise PlanRefused(f"{role} {refusal}") from None


def _other_task_check(loaded: LoadedRun, start: Observation, goal: Observation) -> None:
    """Refuse an image that looks like another task's scene more than like this run's."""
    runs = [loaded] + [r for r in (load_planning_run(f) for f in _defaults()) if r.task != loaded.task]
    if len(runs) < 2 or loaded.appearance is None:
        return
    for obs, role in ((start, "start"), (goal, "goal")):
        seen = _recognise(obs, role, runs)
        if seen is not None and seen != loaded.task:
            raise PlanRefused(f"{role} image {obs.path} looks like a {seen} scene, not {loaded.task}")


def choose_run(start: Observation, goal: Observation, task: str | None, run: str | None, notes: list) -> LoadedRun:
    if run is not None:
        loaded = load_planning_run(run)
        if task is not None and task != loaded.task:
            raise PlanRefused(f"--run {run} is a {loaded.task} model, not {task}")
        _other_task_check(loaded, start, goal)
        return loaded
    if task is not None:
        get_task(task)
        if not (default_run(task) / "config.json").exists():
            raise PlanRefused(f"no shipped default run for {task} (models/{task}); give --run RUN")
        loaded = load_planning_run(default_run(task))
        _other_task_check(loaded, start, goal)
        return loaded
    runs = [load_planning_run(folder) for folder in _defaults()]
    if runs and all(r.appearance is not None for r in runs):
        seen = [_recognise(start, "start", runs), _recognise(goal, "goal", runs)]
        if seen[0] != seen[1]:
            raise PlanRefused(f"start and goal show different tasks ({seen[0]} and {seen[1]})")
        chosen = next(r for r in runs if r.task == seen[0])
        notes.append(f"recognised task {chosen.task}: using the shipped default run {chosen.path.name}")
        return chosen
    candidates = []
    for loaded in runs:
        z = loaded.encode([start, goal])
        candidates.append((_fit(loaded, z[0]), _fit(loaded, z[1]), loaded))
    if not candidates:
        raise PlanRefused("no shipped default runs found (models/); give --run RUN")
    by_start = min(candidates, key=lambda c: c[0])
    by_goal = min(candidates, key=lambda c: c[1])
    if by_start[0] > 1 and by_goal[1] > 1:
        raise PlanRefused("neither image looks like a state of any task the shipped models know")
    if by_start[2].task != by_goal[2].task and by_start[0] <= 1 and by_goal[1] <= 1:
        raise PlanRefused(f"start and goal show different tasks ({by_start[2].task} and {by_goal[2].task})")
    chosen = by_start[2] if by_start[0] <= by_goal[1] else by_goal[2]
    notes.append(f"recognised task {chosen.task}: using the shipped default run {chosen.path.name}")
    return chosen


def _state_of(obs: Observation, task: str) -> str | None:
    """The true state `render` wrote into a PNG of this task, if any (simulation set-up only)."""
    if obs.text.get("task") == task and get_task(task).is_state(obs.text.get("state", "")):
        return obs.text["state"]
    return None


def _check_actions(task: str, state: str, actions: list[Action]) -> str:
    """The rule the first illegal action breaks (tamp.execute.check_sequence's words), or ""."""
    from scenes.rules import BadState
    from tamp.execute import check_sequence
    try:
        check_sequence(task, state, actions)
    except BadState as illegal:
        return str(illegal)
    return ""


def plan(start_path: str, goal_path: str, *, task: str | None = None, run: str | None = None,
         out: str | Path = "plan_out", sim: bool = True, html: bool = True, seed: int = 0, log=None,
         closed_loop: bool = False, perturb: float = 0.0, perturb_max: int = 1, slip: float = 0.0,
         max_replans: int = 5, save_repairs: bool = False) -> dict:
    """Plan (and unless `sim` is False, lower, simulate and verify); returns plan.json's content.

    `closed_loop`: re-observe after every action and replan when off the plan (see
    pipeline/closed_loop.py); `perturb` / `slip`: fault injection, seeded by `seed`.
    """
    import sys
    log = log or (lambda text: print(text, file=sys.stderr))
    for name, value in (("perturb", perturb), ("slip", slip)):
        if not 0.0 <= value <= 1.0:
            raise PlanRefused(f"--{name} must be a probability in [0, 1], not {value}")
    if closed_loop and not sim:
        raise PlanRefused("--closed-loop needs the simulation: it cannot be combined with --no-sim")
    if perturb_max < 0 or max_replans < 0:
        raise PlanRefused("--perturb-max and --max-replans must be 0 or more")
    timings, notes = {}, []
    t_all = time.perf_counter()
    t0 = time.perf_counter()
    start = read_observation(start_path, "start")
    goal = read_observation(goal_path, "goal")
    notes += start.notes + goal.notes
    timings["read_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    loaded = choose_run(start, goal, task, run, notes)
    task = loaded.task
    size = loaded.config["hyperparameters"]["image_size"]
    for obs, role in ((start, "start"), (goal, "goal")):
        if obs.rgb.shape[0] != DATASET_IMAGE_PX:
            notes.append(f"{role} image {obs.rgb.shape[0]}x{obs.rgb.shape[0]} resized to the model's {size}x{size} input")
    timings["load_s"] = time.perf_counter() - t0         # mostly `import torch` in a fresh process (~1.8 s)
    t0 = time.perf_counter()
    z = loaded.encode([start, goal])
    timings["encode_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = loaded.roadmap.plan(z[0], z[1])
    timings["roadmap_s"] = time.perf_counter() - t0
    from learning.roadmap import Refusal
    if isinstance(result, Refusal):
        path = start.path if result.which == "start" else goal.path
        raise PlanRefused(f"{result.which} image {path} looks like no known state of {task}: it is "
                          f"{result.distance:.3g} from the nearest roadmap node, beyond that node's radius "
                          f"{result.radius:.3g}")
    if result is None:
        raise PlanRefused(f"the goal is not reachable in the {task} roadmap from the start's node "
                          f"(the nodes lie in different components)")
    from pipeline.closed_loop import confidence, load_repairs, paths_avoiding
    repairs = load_repairs(loaded.path)
    if repairs:     # edges that failed in earlier executions are avoided where the roadmap allows
        result.paths = paths_avoiding(loaded.roadmap, result.start_node, result.goal_node, repairs)
        result.actions = [[loaded.roadmap.edges[(u, v)]["action"] for u, v in zip(p, p[1:])] for p in result.paths]
        result.support = [[loaded.roadmap.edges[(u, v)]["support"] for u, v in zip(p, p[1:])] for p in result.paths]
    observations = {}
    for key, zk in (("start", z[0]), ("goal", z[1])):
        node_k, dist_k = loaded.roadmap.nearest(zk)
        observations[key] = {"node": node_k, "distance": dist_k, "radius": float(loaded.roadmap.radius[node_k])}
    believed = [n["believed_state"] for n in loaded.nodes]
    true_start, true_goal = _state_of(start, task), _state_of(goal, task)
    start_state = true_start or believed[result.start_node]
    goal_state = true_goal or believed[result.goal_node]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "task": task, "run": str(loaded.path), "start_node": result.start_node, "goal_node": result.goal_node,
        "start_state": {"state": start_state, "source": "png" if true_start else "believed (start node)"},
        "goal_state": {"state": goal_state, "source": "png" if true_goal else "believed (goal node)"},
        "paths_found": len(result.paths), "nodes": result.paths[0],
        "states": [believed[k] for k in result.paths[0]],
        "actions": [Action(*a).as_dict() for a in result.actions[0]],
        "support": result.support[0],
        "motion": [], "simulation": {"ran": False, "final_state": None, "success": False},
        "trajectory_file": None, "html_file": None, "storyboard_file": None, "paths_tried": [], "notes": notes,
        "confidence": confidence(loaded.roadmap, result.paths[0], observations, repairs),
        "closed_loop": closed_loop, "replans": 0, "observed_nodes": [],
    }
    log(f"{task}: start node {result.start_node}, goal node {result.goal_node}, {len(result.paths)} shortest "
        f"path(s) of {len(result.actions[0])} action(s); start state {start_state} ({doc['start_state']['source']})")
    chosen = 0
    if sim and (closed_loop or perturb > 0 or slip > 0):
        t0 = time.perf_counter()
        _run_with_faults(doc, loaded, result, start_state, goal_state, start, out, html, seed, log, closed_loop,
                         perturb, perturb_max, slip, max_replans, save_repairs, timings)
        timings["execute_s"] = time.perf_counter() - t0
    elif sim:
        from tamp.execute import execute
        executed = None
        t0 = time.perf_counter()
        for k, (nodes, actions) in enumerate(zip(result.paths[:MAX_PATHS_TRIED], result.actions[:MAX_PATHS_TRIED])):
            acts = [Action(*a) for a in actions]
            problem = _check_actions(task, start_state, acts)
            if problem:
                doc["paths_tried"].append({"nodes": nodes, "actions": [a.as_dict() for a in acts], "ok": False,
                                           "why": f"by the task rules: {problem}"})
                log(f"path {k + 1}: refused by the task rules: {problem}")
                continue
            executed = execute(task, start_state, acts, out, html=html, log=log)
            reached = executed.success and executed.final_state == goal_state
            why = "" if reached else (
                "; ".join(v["reason"] for v in executed.verdicts if v["reason"]) or
                "; ".join(m.reason for m in executed.motions if m.reason) or
                f"ended in {executed.final_state}, not the goal {goal_state}")
            doc["paths_tried"].append({"nodes": nodes, "actions": [a.as_dict() for a in acts], "ok": reached,
                                       "why": why})
            if reached:
                chosen = k
                break
            log(f"path {k + 1} failed: {why}")
        timings["execute_s"] = time.perf_counter() - t0
        if executed is not None:
            doc.update({"nodes": result.paths[chosen], "states": [believed[n] for n in result.paths[chosen]],
                        "support": result.support[chosen]})
            _record_execution(doc, loaded, executed, start, seed, out, result.goal_node, timings)
            doc["simulation"]["reached_goal_state"] = executed.final_state == goal_state
            doc["simulation"]["success"] = bool(executed.success and executed.final_state == goal_state)
    t0 = time.perf_counter()
    doc["storyboard_file"] = _write_storyboard(loaded, doc, start, goal, out)
    timings["storyboard_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_all
    doc["timings"] = {k: round(v, 3) for k, v in timings.items()}
    atomic_write_json(out / "plan.json", doc)
    return doc


def _camera_view(start: Observation, task: str) -> str:
    """The checks look with the start image's view (when `render` recorded it), else the task's first."""
    views = get_task(task).views
    return start.text.get("view") if start.text.get("view") in views else views[0]


def _render(loaded: LoadedRun, state: str, view: str, seed: int) -> np.ndarray:
    """`state` as the camera would see it now: seeded fresh factors, the run's distractors."""
    from scenes.observe import Renderer, render_seeded
    renderer = _RENDERERS.get(loaded.task) or _RENDERERS.setdefault(loaded.task, Renderer(loaded.task))
    return render_seeded(renderer, state, view, seed, loaded.distractors)[0]


def _observer(loaded: LoadedRun, view: str, rng):
    """Render a state (fresh factors), encode it, find its node (None: refused)."""
    return lambda state: loaded.locate(_render(loaded, state, view, int(rng.integers(1 << 30))))


def _record_execution(doc, loaded, executed, start, seed, out, goal_node, timings) -> None:
    """Copy an execution's keys into plan.json and check its end state's image against the goal node."""
    d = executed.as_dict()
    doc.update({"actions": d["actions"], "motion": d["motion"], "simulation": d["simulation"],
                "trajectory_file": d["trajectory_file"], "html_file": d["html_file"]})
    for key, value in d["timings"].items():
        timings[f"execute_{key}"] = value
    if executed.final_state is not None:
        t0 = time.perf_counter()
        doc["final_observation"] = _final_check(loaded, executed.final_state, start, seed, out, goal_node)
        timings["final_check_s"] = time.perf_counter() - t0


def _run_with_faults(doc, loaded, result, start_state, goal_state, start, out, html, seed, log, closed_loop,
                     perturb, perturb_max, slip, max_replans, save_repairs, timings) -> None:
    """Execute with perturbations and slips, closed loop (observe and replan) or open loop (blind)."""
    from pipeline.closed_loop import LoopReport, run_closed_loop, save_repairs as write_repairs
    from tamp.execute import Executor
    rng = np.random.default_rng(seed)
    view = _camera_view(start, loaded.task)
    executor = Executor(loaded.task, start_state, out, html=html, log=log)
    if closed_loop:
        report = run_closed_loop(loaded, executor, result.start_node, result.goal_node, goal_state, rng=rng,
                                 perturb=perturb, perturb_max=perturb_max, slip=slip, max_replans=max_replans,
                                 observe=_observer(loaded, view, rng), log=log)
        if save_repairs:
            doc["repairs_file"] = str(write_repairs(loaded.path, report.failures))
            _RUNS.pop(str(loaded.path.resolve()), None)
    else:
        report = LoopReport(False)
        actions = [Action(*a) for a in result.actions[0]]
        for k, action in enumerate(actions):
            # Home between actions only where someone may move objects meanwhile (the arm must be out of the way).
            home = k == len(actions) - 1 or perturb > 0
            verdict = executor.step(action, slip=bool(rng.uniform() < slip), home=home)
            report.steps.append({"action": action.as_dict(), "verdict": verdict})
            if len(report.perturbations) < perturb_max and rng.uniform() < perturb:
                moved = executor.perturb(rng)
                if moved:
                    report.perturbations.append(moved)
        report.reached = executor.state == goal_state
    executed = executor.finish()
    doc.update({"replans": report.replans, "observed_nodes": report.observed_nodes, "steps": report.steps,
                "perturbations": report.perturbations, "stop_reason": report.stop_reason,
                "executed_nodes": [n for n in report.observed_nodes if n is not None] if closed_loop else doc["nodes"]})
    _record_execution(doc, loaded, executed, start, seed, out, result.goal_node, timings)
    doc["simulation"]["reached_goal_state"] = bool(report.reached)
    doc["simulation"]["success"] = bool(report.reached)


def _final_check(loaded: LoadedRun, state: str, start: Observation, seed: int, out: Path, goal_node: int) -> dict:
    """Render the simulated end state as the camera would see it (fresh factors), encode, find its node."""
    from scenes.images import write_png
    view = _camera_view(start, loaded.task)
    rgb = _render(loaded, state, view, seed + 7919)
    path = out / "final.png"
    write_png(path, rgb, {"task": loaded.task, "state": state, "view": view})
    node, dist = loaded.locate(rgb)
    return {"image": str(path), "node": node, "in_goal_node": node is not None and node == goal_node,
            "distance": round(float(dist), 5)}


def _write_storyboard(loaded: LoadedRun, doc: dict, start: Observation, goal: Observation, out: Path) -> str:
    from pipeline.storyboard import storyboard
    from scenes.images import read_rgb
    panels = [(start.rgb, f"start\n{doc['start_state']['state']}")]
    nodes = doc.get("executed_nodes") or doc["nodes"]
    for k in nodes:
        panels.append((read_rgb(loaded.path / loaded.nodes[k]["image"]), f"node {k}\n{loaded.nodes[k]['believed_state']}"))
    arrows = ["start"] + [f"{a['pick']}->{a['place']}" for a in doc["actions"]]
    final = doc.get("final_observation")
    if final:
        panels.append((read_rgb(final["image"]), f"simulated end\n{doc['simulation']['final_state']}"))
        arrows.append("sim")
    panels.append((goal.rgb, f"goal\n{doc['goal_state']['state']}"))
    arrows.append("in goal node" if final and final.get("in_goal_node") else "=? goal")
    path = out / "storyboard.png"
    storyboard(panels, arrows, path)
    return str(path)


__all__ = ["plan", "PlanRefused", "BadImage", "default_run", "load_planning_run"]
