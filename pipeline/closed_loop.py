"""Closed loop: look again after every action, notice when the world is not what the plan expected, replan.

After each simulated action the camera is rendered again with fresh
task-irrelevant factors (as a real camera would see the scene), encoded, and
matched to a roadmap node.  If that is not the node the plan expected, the
planner searches again from the observed node to the goal, avoiding edges
whose lowering or simulated execution failed (their failure counts are the
roadmap's repairs, which can be saved back to the run).

Confidence (plan.json `confidence`): an edge backed by n action pairs scores
n / (n + 5) (5 pairs: 0.5, 45 pairs: 0.9), an observation at distance d from
its node of radius r scores max(0, 1 - d / r); the plan's score is the
weaker of its start and goal observations times the geometric mean of its
edges' scores, in [0, 1].  It ranks plans; it is not a probability.
"""
from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenes.files import atomic_write_json
from scenes.rules import Action

SUPPORT_HALF = 5
REPAIRS_FILE = "repairs.json"


def load_repairs(run: Path) -> Counter:
    """(u, v) -> how often that edge failed in execution, from RUN/repairs.json."""
    path = Path(run) / REPAIRS_FILE
    if not path.exists():
        return Counter()
    doc = json.loads(path.read_text())
    return Counter({(int(e["u"]), int(e["v"])): int(e["failures"]) for e in doc.get("failed_edges", [])})


def save_repairs(run: Path, failures: Counter) -> Path:
    path = Path(run) / REPAIRS_FILE
    atomic_write_json(path, {"failed_edges": [{"u": u, "v": v, "failures": n} for (u, v), n in sorted(failures.items())]})
    return path


def paths_avoiding(roadmap, start: int, goal: int, failures: Counter, max_paths: int = 20) -> list[list[int]]:
    """Shortest node paths, first without any failed edge; if none exists, fewest failures first."""
    import networkx as nx
    if start == goal:
        return [[start]]
    graph = roadmap.graph()
    bad = {frozenset(uv) for uv, n in failures.items() if n > 0}
    clean = graph.copy()
    clean.remove_edges_from([tuple(e) for e in bad if len(e) == 2 and clean.has_edge(*tuple(e))])
    def penalised(u, v, _data):     # the roadmap's cached graph stays untouched
        return 1 + 10 * (failures.get((u, v), 0) + failures.get((v, u), 0))

    for g, weight in ((clean, None), (graph, penalised)):
        try:
            out = []
            for p in nx.all_shortest_paths(g, start, goal, weight=weight):
                out.append(p)
                if len(out) >= max_paths:
                    break
            return out
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            continue
    return []


def edge_action(roadmap, u: int, v: int) -> Action:
    return Action(*roadmap.edges[(u, v)]["action"])


def confidence(roadmap, path: list[int], observations: dict, failures: Counter) -> dict:
    """Per edge: support and failures; per observation: distance and radius; the overall score."""
    edges = []
    for u, v in zip(path, path[1:]):
        n = int(roadmap.edges[(u, v)]["support"])
        edges.append({"u": u, "v": v, "support": n, "failures": int(failures.get((u, v), 0)),
                      "score": round(n / (n + SUPPORT_HALF), 4)})
    obs = {k: {"node": o["node"], "distance": round(o["distance"], 5), "radius": round(o["radius"], 5),
               "score": round(max(0.0, 1.0 - o["distance"] / o["radius"]), 4) if o["radius"] > 0 else 0.0}
           for k, o in observations.items()}
    edge_mean = float(np.exp(np.mean([np.log(max(e["score"], 1e-9)) for e in edges]))) if edges else 1.0
    weakest = min((o["score"] for o in obs.values()), default=1.0)
    return {"edges": edges, "observations": obs, "score": round(weakest * edge_mean, 4)}


@dataclass
class LoopReport:
    reached: bool
    steps: list = field(default_factory=list)           # per action: action, nodes, verdict, observation
    replans: int = 0
    observed_nodes: list = field(default_factory=list)
    perturbations: list = field(default_factory=list)
    stop_reason: str = ""
    failures: Counter = field(default_factory=Counter)


def run_closed_loop(loaded, executor, start_node: int, goal_node: int, goal_state: str | None, *,
                    rng, perturb: float = 0.0, perturb_max: int = 1, slip: float = 0.0, max_replans: int = 5,
                    observe=None, log=print) -> LoopReport:
    """Act, observe, compare, replan; `observe(state) -> (node or None, distance)` renders and encodes."""
    roadmap = loaded.roadmap
    failures = load_repairs(loaded.path)
    report = LoopReport(False, observed_nodes=[start_node], failures=failures)
    node = start_node
    paths = paths_avoiding(roadmap, node, goal_node, failures)
    path = paths[0] if paths else None
    budget = 4 * (len(path) if path else 1) + 4 * max_replans + 4
    for _ in range(budget):
        if node == goal_node:
            break
        if path is None or len(path) < 2:
            report.stop_reason = f"no roadmap path from node {node} to the goal node {goal_node}"
            break
        nxt = path[1]
        action = edge_action(roadmap, node, nxt)
        slipped = bool(rng.uniform() < slip)
        verdict = executor.step(action, slip=slipped)
        if not verdict["success"]:
            failures[(node, nxt)] += 1
        moved = None
        if len(report.perturbations) < perturb_max and rng.uniform() < perturb:
            moved = executor.perturb(rng)
            if moved:
                report.perturbations.append(moved)
        state = executor.state
        if state is None:
            report.steps.append({"action": action.as_dict(), "from": node, "expected": nxt, "verdict": verdict})
            report.stop_reason = "an object toppled, fell or stands between cells: no valid state to observe"
            break
        seen, dist = observe(state)
        report.observed_nodes.append(seen)
        report.steps.append({"action": action.as_dict(), "from": node, "expected": nxt, "observed": seen,
                             "distance": round(float(dist), 5), "verdict": verdict, "slipped": slipped,
                             "perturbation": moved})
        if seen is None:
            report.stop_reason = "the camera image after the action looks like no known state"
            break
        if seen == nxt:
            node, path = nxt, path[1:]
            continue
        if report.replans >= max_replans:
            report.stop_reason = f"still off the plan after {max_replans} replans"
            break
        report.replans += 1
        log(f"observed node {seen}, expected {nxt}: replanning ({report.replans}/{max_replans})")
        node = seen
        paths = paths_avoiding(roadmap, node, goal_node, failures)
        path = paths[0] if paths else None
    else:
        report.stop_reason = "step budget spent"
    report.reached = goal_state is not None and executor.state == goal_state
    if not report.reached and not report.stop_reason:
        report.stop_reason = f"ended in {executor.state}, not the goal {goal_state}"
    return report
