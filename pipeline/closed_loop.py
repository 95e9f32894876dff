"""Closed loop: look again after every action, notice when the world is not what the plan expected, replan.

After each simulated action the camera is rendered again with fresh
task-irrelevant factors (as a real camera would see the scene), encoded, and
matched to a roadmap node (the observer, `pipeline.plan`).  If that is not
the node the plan expected, `RoadmapPolicy` searches again from the observed
node to the goal, avoiding edges whose lowering or simulated execution
failed.  Their failure counts are the run's repairs: kept beside the run
folder (`RUN.repairs.json`, `learning.run.repairs_path`), never inside it,
so a run stays as it was trained.

Confidence (plan.json `confidence`): an edge backed by n action pairs scores
n / (n + 5) (5 pairs: 0.5, 45 pairs: 0.9), an observation at distance d from
its node of radius r scores max(0, 1 - d / r); the plan's score is the
weaker of its start and goal observations times the geometric mean of its
edges' scores, in [0, 1].  It ranks plans; it is not a probability.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from core.defaults import MAX_REPLANS, SUPPORT_HALF
from learning.run import BadRun, repairs_path
from core.files import atomic_write_json
from scenes.rules import Action


def load_repairs(run: Path) -> Counter:
    """(u, v) -> how often that edge failed in execution, from the run's repairs file (empty when none)."""
    path = repairs_path(run)
    if not path.exists():
        return Counter()
    try:
        doc = json.loads(path.read_text())
        return Counter({(int(e["u"]), int(e["v"])): int(e["failures"]) for e in doc.get("failed_edges", [])})
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise BadRun(f"repairs file {path} is unreadable ({error}); delete it to start afresh") from None


def save_repairs(run: Path, failures: Counter) -> Path:
    path = repairs_path(run)
    atomic_write_json(path, {"failed_edges": [{"u": u, "v": v, "failures": n} for (u, v), n in sorted(failures.items())]})
    return path


def confidence(roadmap, path: list[int], observations: dict, failures: Counter) -> dict:
    """Per edge: support and failures; per observation: distance and radius; the overall score."""
    edges = []
    for u, v in zip(path, path[1:]):
        n = int(roadmap.edges[(u, v)]["support"])
        edges.append({"u": u, "v": v, "support": n, "failures": int(failures.get((u, v), 0)),
                      "score": round(n / (n + SUPPORT_HALF), 4)})
    obs = {k: {"node": o["node"], "distance": round(o["distance"], 5), "radius": round(o["radius"], 5),
               "score": round(max(0.0, 1.0 - o["distance"] / (o["radius"] * o.get("reach", 1.0))), 4)
               if o["radius"] > 0 else 0.0,
               **({"margin": round(o["margin"], 4)} if "margin" in o else {}),
               **{k: o[k] for k in ("read_by", "cells", "cell_confidence", "reach") if k in o}}
           for k, o in observations.items()}
    edge_mean = float(np.exp(np.mean([np.log(max(e["score"], 1e-9)) for e in edges]))) if edges else 1.0
    weakest = min((o["score"] for o in obs.values()), default=1.0)
    return {"edges": edges, "observations": obs, "score": round(weakest * edge_mean, 4)}


class RoadmapPolicy:
    """Follow a roadmap path; after each action compare the observed node with the expected one, replan if off.

    A `tamp.episode` policy: the observer's result is `(node or None, distance)`.
    Each step's `info` records from which node it acted, which it expected and
    which it saw.  `failures` counts the edges whose action failed.
    """

    def __init__(self, roadmap, start_node: int, goal_node: int, failures: Counter | None = None,
                 max_replans: int = MAX_REPLANS, log=print):
        self.roadmap, self.goal, self.max_replans, self.log = roadmap, goal_node, max_replans, log
        self.failures = Counter(failures or {})
        self.node = start_node
        self.path = self._path_from(start_node)
        self.replans = 0
        self.observed_nodes: list = [start_node]
        self.stop_reason = ""

    def _path_from(self, node: int) -> list[int] | None:
        paths = self.roadmap.shortest_paths(node, self.goal, avoid=self.failures)
        return paths[0] if paths else None

    def step_budget(self, steps_a_node: int) -> int:
        """How many actions the episode may take: a few per planned node and replan."""
        return steps_a_node * ((len(self.path) if self.path else 1) + self.max_replans + 1)

    def next_action(self, last) -> Action | None:
        if last is not None and not self._take(last):
            return None
        if self.node == self.goal:
            return None
        if self.path is None or len(self.path) < 2:
            self.stop_reason = f"no roadmap path from node {self.node} to the goal node {self.goal}"
            return None
        return Action(*self.roadmap.edges[(self.node, self.path[1])]["action"])

    def is_last(self) -> bool:
        return True         # the camera looks after every action: the arm always goes home

    def record(self, step) -> None:
        """Count a failed action against its edge (also when the episode stops right after it)."""
        if not step.verdict["success"]:
            self.failures[(self.node, self.path[1])] += 1

    def _take(self, last) -> bool:
        """Follow the observation after the step just taken; False when the episode should stop."""
        expected = self.path[1]
        seen, distance = last.observation
        self.observed_nodes.append(seen)
        last.info.update({"from": self.node, "expected": expected, "observed": seen,
                          "distance": round(float(distance), 5)})
        if seen is None:
            self.stop_reason = "the camera image after the action looks like no known state"
            return False
        if seen == expected:
            self.node, self.path = expected, self.path[1:]
            return True
        if self.replans >= self.max_replans:
            self.stop_reason = f"still off the plan after {self.max_replans} replans"
            return False
        self.replans += 1
        self.log(f"observed node {seen}, expected {expected}: replanning ({self.replans}/{self.max_replans})")
        self.node = seen
        self.path = self._path_from(seen)
        return True
