"""Collision-free joint-space paths: a direct edge when it is free, else a path found before, else OMPL's RRT-Connect.

The Drake checker is OMPL's validity test; OMPL's simplifier shortcuts the
path (a rope shortcut, then fewer vertices: on 27 shelf plans half the time of
its full `simplifySolution` and 9 % shorter paths).  What is checked densely
(DENSE_STEP_RAD) before a path is trusted is what the arm will run: its timing
curves (`free_curves`), the splines gliding through its corners, or where a
spline touches anything, the straight segments that replace it; a path failing
that re-check is planned again at a finer resolution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tamp.scene import DENSE_STEP_RAD, EDGE_STEP_RAD, PlanningScene
from tamp.timing import Curve, path_curves

RRT_TIMEOUT_S = 3.0
RRT_STEP_RAD = 0.05         # OMPL checks its edges this finely; the dense re-check decides
OMPL_SEED = 20221023
_ompl_ready = False


@dataclass
class PathResult:
    path: list | None            # configurations, start and goal included
    method: str                  # "direct" | "library" | "rrt_connect" | "failed"
    reason: str = ""
    seconds: float = 0.0
    curves: list | None = None   # what the arm runs along `path` (timing curves), each densely checked


def _init_ompl():
    """Quiet OMPL and seed it once (its RNG can be seeded only before the first plan)."""
    global _ompl_ready
    if not _ompl_ready:
        from ompl import util as ou
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        ou.RNG.setSeed(OMPL_SEED)
        _ompl_ready = True


def _rrt_connect(scene: PlanningScene, qa, qb, timeout_s: float, resolution_rad: float) -> list | None:
    from ompl import base as ob, geometric as og
    _init_ompl()
    n = len(qa)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(scene.lower[i]))
        bounds.setHigh(i, float(scene.upper[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    def valid(state) -> bool:
        return scene.free(np.array([state[i] for i in range(n)]))     # a Python bool, as OMPL needs

    setup.setStateValidityChecker(valid)
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(resolution_rad / space.getMaximumExtent())
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], goal[i] = float(qa[i]), float(qb[i])
    setup.setStartAndGoalStates(start, goal)
    setup.setPlanner(og.RRTConnect(info))
    solved = setup.solve(timeout_s)
    if not (solved and setup.haveExactSolutionPath()):
        return None
    solution = setup.getSolutionPath()
    simplifier = og.PathSimplifier(info)
    simplifier.ropeShortcutPath(solution)
    simplifier.reduceVertices(solution)
    states = solution.getStates()
    path = [np.array([s[i] for i in range(n)]) for s in states]
    path[0], path[-1] = np.asarray(qa, float), np.asarray(qb, float)
    return path


def free_curves(scene: PlanningScene, curves: list[Curve], segments_checked: bool = False) -> list[Curve] | None:
    """A path's timing curves (`path_curves`), each densely checked with the scene's current objects; a spline
    that touches anything is replaced by its straight segments, checked in turn (unless `segments_checked`:
    the path's segments were checked already); None when one of those collides.

    The executed motion is checked, and the waypoints' straight segments only where it runs them: checking
    them first as well cost a tenth of a shelf lowering."""
    out = []
    for curve in curves:
        if curve.straight and segments_checked:
            out.append(curve)
            continue
        if not curve.straight and scene.path_free_dense(curve.dense(DENSE_STEP_RAD)):
            out.append(curve)
            continue
        if not segments_checked and not scene.path_free_dense(list(curve.points)):
            return None
        out += [curve] if curve.straight else [Curve(curve.points[k:k + 2]) for k in range(len(curve.points) - 1)]
    return out


def _length(path) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in zip(path[:-1], path[1:])))


def plan_path(scene: PlanningScene, qa, qb, timeout_s: float = RRT_TIMEOUT_S, vias=(),
              search: bool = True, vias_first: bool = False) -> PathResult:
    """A path from `qa` to `qb` in the scene's current objects, or the reason there is none.

    `vias`: interior waypoints of paths found before between nearby ends (tamp.experience), shortest first, densely
    checked, after the direct edge (before it with `vias_first`: the direct edge collided where they were found)
    and before RRT-Connect (not run when `search` is False)."""
    import time
    t0 = time.perf_counter()
    qa, qb = np.asarray(qa, float), np.asarray(qb, float)
    if not scene.free(qa):
        return PathResult(None, "failed", "start configuration in collision", time.perf_counter() - t0)
    if not scene.free(qb):
        return PathResult(None, "failed", "goal configuration in collision", time.perf_counter() - t0)
    # Stored paths shortest first (in joint space, through these ends): another state's can be longer than needed.
    stored = sorted(([qa, *np.asarray(via, float), qb] for via in vias), key=_length)
    direct = [qa, qb]
    for path in [*stored, direct] if vias_first else [direct, *stored]:
        if path is direct:
            if scene.path_free_dense(direct):
                return PathResult(direct, "direct", seconds=time.perf_counter() - t0, curves=[Curve(direct)])
            continue
        curves = free_curves(scene, path_curves(path))
        if curves is not None:
            return PathResult(path, "library", seconds=time.perf_counter() - t0, curves=curves)
    if not search:
        return PathResult(None, "failed", "no direct or stored path", time.perf_counter() - t0)
    for resolution in (RRT_STEP_RAD, EDGE_STEP_RAD, DENSE_STEP_RAD):
        path = _rrt_connect(scene, qa, qb, timeout_s, resolution)
        if path is None:
            return PathResult(None, "failed", f"RRT-Connect found no path in {timeout_s:.0f} s",
                              time.perf_counter() - t0)
        curves = free_curves(scene, path_curves(path))
        if curves is not None:
            return PathResult(path, "rrt_connect", seconds=time.perf_counter() - t0, curves=curves)
    return PathResult(None, "failed", "planned path failed the dense collision re-check", time.perf_counter() - t0)
