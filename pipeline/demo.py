"""`demo`: render a random start and goal (seeded), plan between them on the shipped default, summarise."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from scenes.rules import get_task

DEMO_DISTANCE = 3            # the goal is this many random legal actions from the start (when distinct)
HARDEST = {"box_manipulation": {"distractors": 0}, "box_stacking": {"distractors": 0},
           "shelf_arrangement": {"distractors": 5}}


def demo_states(task: str, seed: int) -> tuple[str, str]:
    rules = get_task(task)
    rng = np.random.default_rng(seed)
    states = rules.states()
    start = states[rng.integers(len(states))]
    state = start
    for _ in range(DEMO_DISTANCE):
        legal = rules.legal_actions(state)
        state = rules.apply(state, legal[rng.integers(len(legal))])
    if state == start:
        legal = rules.legal_actions(start)
        state = rules.apply(start, legal[0])
    return start, state


def render_pair(task: str, seed: int, out: Path) -> tuple[Path, Path, str, str]:
    """start.png and goal.png in `out`, each from a random view with the task's hardest variation."""
    from scenes.images import write_png
    from scenes.observe import Renderer, render_seeded
    rules = get_task(task)
    start, goal = demo_states(task, seed)
    rng = np.random.default_rng(seed + 1)
    renderer = Renderer(task)
    paths = []
    for role, state, k in (("start", start, 0), ("goal", goal, 1)):
        view = rules.views[rng.integers(len(rules.views))]
        rgb, _ = render_seeded(renderer, state, view, seed * 2 + k + 100, HARDEST[task]["distractors"])
        path = out / f"{role}.png"
        write_png(path, rgb)          # pixels only, as a camera gives them: the truth stays in the demo's doc
        paths.append(path)
    return paths[0], paths[1], start, goal


def demo(task: str = "box_manipulation", seed: int = 0, options=None, log=None) -> dict:
    """Render the pair into `options.out` and plan it (`options`: pipeline.plan.PlanOptions; its task and
    seed are the demo's); plan.json's content plus what the demo rendered."""
    from dataclasses import replace

    from core import artefacts
    from pipeline.plan import PlanOptions, check_plan_output, plan
    options = replace(options or PlanOptions(out="demo_out"), task=task, run=None, seed=seed)
    options.check()
    out = Path(options.out)
    check_plan_output(out)
    out.mkdir(parents=True, exist_ok=True)
    artefacts.clear_artefact(out, "plan")
    start_png, goal_png, start, goal = render_pair(task, seed, out)
    rendered = (start_png.name, goal_png.name)
    artefacts.write_manifest(out, "plan", list(rendered))      # the demo's images are this plan's files
    doc = plan(str(start_png), str(goal_png), options, log=log, also=rendered).as_dict()
    doc["demo"] = {"start_png": str(start_png), "goal_png": str(goal_png), "true_start": start, "true_goal": goal}
    return doc
