"""Lower one pick-and-place action to a checked, timed Panda trajectory.

Waypoints: start -> pregrasp -> grasp -> (close) -> lift -> preplace ->
place -> (open) -> retreat -> home (the last leg only when the arm must be
out of the camera's way after the action: open-loop plans go from one
retreat straight to the next pregrasp).  Free moves (start->pregrasp,
lift->preplace, retreat->home) go through `plan_path`; the approach, lift,
place and retreat are straight joint-space segments between IK solutions
seeded from each other, checked like the rest.  Collision models per stage:
every object standing (the pads keep >= 6.5 mm from the object they will
squeeze, more than the padding), except that the first/last
SUPPORT_CLEAR_M above a support are checked for the arm alone (the held
object touches its support there).  While carried, the held
object is part of the robot.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from core.defaults import CARRY_TCP_ACCEL_M_S2, CARRY_TCP_SPEED_M_S, TIMING_SHARE
from scenes.layout import cell_of, state_from_positions
from scenes.rules import Action
from tamp.grasps import (RELEASE_HEIGHT_M, SUPPORT_CLEAR_M, Approach, Grasp, approach_for, closing_width_m,
                         grasps_for)
from tamp.ik import random_seeds, solve_ik
from tamp.motion import free_curves, plan_path
from tamp.scene import (FINGER_PADDING_M, PADDING_M, TCP_IN_HAND, TRANSFER_PADDING_M, ObjectPose, PlanningScene,
                        cell_pose)
from tamp.timing import Curve, MoveLimits, Trajectory, build_trajectory, path_curves

WIDE_PADDING_M = TRANSFER_PADDING_M     # what every body keeps on a free move where a direct or stored path does

# Extra IK seeds (besides the start and home): the arm over the table, elbow up.
EXTRA_SEEDS = ((0.0, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785), (0.0, -0.3, 0.0, -2.6, 0.0, 2.3, 0.785),
               (0.4, 0.3, 0.0, -1.8, 0.0, 2.1, 0.785), (-0.4, 0.3, 0.0, -1.8, 0.0, 2.1, 0.785))


@dataclass
class ActionMotion:
    action: Action
    ok: bool
    reason: str = ""
    grasp: str = ""
    object_index: int = -1
    segments: list = field(default_factory=list)     # (name, method, path, checked collision model)
    trajectory: Trajectory | None = None
    planning_s: float = 0.0
    place_pose: ObjectPose | None = None
    candidates_tried: int = 0
    grip_width_m: float = 0.0       # the object's width between the pads (the gripper's grasp goal)

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration if self.trajectory is not None else 0.0

    def held(self, task: str) -> tuple[int, object]:
        """(object index, X_HO) of what the hand carries: `PlanningScene.set_objects`' `held` while it carries."""
        grasp = next(g for g in grasps_for(task, self.object_index) if g.name == self.grasp)
        return self.object_index, object_in_hand(grasp)


def object_in_hand(grasp: Grasp):
    """X_HO: where the object sits in the hand frame while `grasp` holds it (the pad centre at the grasp's frame)."""
    from pydrake.math import RigidTransform
    return RigidTransform(TCP_IN_HAND) @ grasp.X_OT.inverse()


def object_in_cell(task: str, poses: list[ObjectPose], cell: int) -> ObjectPose | None:
    for pose in poses:
        if cell_of(task, pose.xyz) == cell:
            return pose
    return None


def _shifted(X, dxyz):
    from pydrake.math import RigidTransform
    return RigidTransform(X.rotation(), X.translation() + np.asarray(dxyz, float))


PICK_SIDE = ("grasp", "pregrasp", "clear", "lift")       # waypoints keyed by the pick cell (the rest: the place's)
# Each straight move: the waypoint it is chained from, the one it is chained out to, and its collision model;
# the pick side's chained from the grasp, the place side's from the place, in this order.
STRAIGHT_MOVES = {"approach": ("grasp", "pregrasp", "all"), "lift_off": ("grasp", "clear", "others"),
                  "lift": ("clear", "lift", "held"), "retreat": ("place", "retreat", "placed"),
                  "set_down": ("place", "place_high", "others"), "lower": ("place_high", "preplace", "held")}
CARTESIAN_STEP_M = 0.015     # straight moves that a single joint-space edge cannot follow
MAX_STEP_JUMP_RAD = 0.3
MAX_ANCHORS = 4             # IK solutions of a grasp/place pose tried as the start of its straight moves
CHOICE_MARGIN_M = 0.003     # the library's choice of configurations allows for objects this far off their cells


def middle_waypoint(move: str) -> str:
    """The library's key for the middle of a straight move that took two edges."""
    return f"{move}:middle"


def solve_ik_seeds(seeds, scene: PlanningScene, n_random: int = 16):
    """The given seeds, then a fixed set of random ones within the joint range (16: with 8 one FR3 shelf
    transition of 1528 found no place configuration; the first 8 are the same either way)."""
    return [*seeds, *random_seeds(tuple(scene.lower), tuple(scene.upper), n_random, 11)]


def _follows_line(scene: PlanningScene, path, X_a, X_b, tol_m: float = 0.01) -> bool:
    """The TCP stays within `tol_m` of the segment X_a-X_b along the joint-space path, whose waypoints are IK
    answers for points of it (within POSITION_TOL_M): tested at four points between each two."""
    p_a, p_b = X_a.translation(), X_b.translation()
    d = p_b - p_a
    path = np.asarray(path, float)
    t = np.linspace(0, 1, 6)[1:-1, None, None]
    p = scene.tcp_positions((path[:-1] + (path[1:] - path[:-1]) * t).reshape(-1, path.shape[1]))
    s = np.clip((p - p_a) @ d / max(float(np.dot(d, d)), 1e-12), 0, 1)
    return bool(np.all(np.linalg.norm(p - (p_a + s[:, None] * d), axis=1) <= tol_m))


def _straight(scene: PlanningScene, q_a, X_a, X_b, near=(), middle=()):
    """A path from q_a (TCP at X_a) to the TCP at X_b along the Cartesian line, and the timing curves the arm
    runs along it, checked densely with the scene's current objects; (None, None) when there is none.

    One IK and one joint-space edge when that edge is free and keeps the TCP on the line, the IK seeded first by
    `near` (the library's answer for X_b, a few mm away: a third of the time of an IK seeded a move away), then by
    q_a; else two through the line's midpoint; otherwise IK at every CARTESIAN_STEP_M, each seeded by the previous.
    Where the library kept a `middle` (the move took two edges there), two edges seeded by it come first.
    Each path is checked as run (`free_curves`): one edge, or the spline through two edges' corner and the edges
    only where it touches; that check covers their IK answers too, so IK does not check them first (it did, ~0.1 ms
    each) and an answer in collision fails its attempt (the steps' IK keeps its own check, and its retry).
    """
    from pydrake.math import RigidTransform
    q_a = np.asarray(q_a, float)
    p_a, p_b = X_a.translation(), X_b.translation()
    # One edge, else two through the line's midpoint: a chord's distance from the line shrinks ~4x when halved, so
    # most moves one edge cannot follow are followed by two (a shelf slot's 13 cm set-down and retreat otherwise
    # took 9 IK steps and their checks), and so are most whose one edge passes an object too near (the shelf
    # task's approaches, pads reaching past the object's axis).
    # each attempt: one IK seed per piece (None: the previous piece's end)
    attempts = ([[m, near[0] if near else None] for m in middle] + [[seed] for seed in near] + [[None], [None, None]])
    for seeds in attempts:
        pieces = len(seeds)
        poses = [X_a, *[RigidTransform(X_b.rotation(), (p_a * (pieces - k) + p_b * k) / pieces)
                        for k in range(1, pieces)], X_b]
        path = [q_a]
        for X_k, seed in zip(poses[1:], seeds):
            q_k = solve_ik(scene, X_k, [path[-1] if seed is None else seed], collision=False, random_restarts=0,
                           quick_first=True)
            if q_k is None:
                break
            path.append(q_k)
        if len(path) == len(poses) and all(_follows_line(scene, path[k - 1:k + 1], poses[k - 1], poses[k])
                                           for k in range(1, len(path))):
            if pieces == 1:
                if scene.path_free_dense(path):
                    return path, [Curve(path)]
                continue
            curves = free_curves(scene, path_curves(path))
            if curves is not None:
                return path, curves
    n = max(2, int(np.ceil(np.linalg.norm(p_b - p_a) / CARTESIAN_STEP_M)))
    path = [q_a]
    for k in range(1, n + 1):
        X_k = RigidTransform(X_b.rotation(), p_a + (p_b - p_a) * k / n)
        q_k = solve_ik(scene, X_k, [path[-1]], random_restarts=0, quick_first=True)
        if q_k is None or np.max(np.abs(q_k - path[-1])) > MAX_STEP_JUMP_RAD:
            return None, None
        if not scene.path_free_dense([path[-1], q_k]):
            return None, None
        path.append(q_k)
    return path, free_curves(scene, path_curves(path), segments_checked=True)


def _try_grasp(scene: PlanningScene, poses, target: ObjectPose, grasp: Grasp, place: ObjectPose, q_start,
               at_pick: Approach, at_place: Approach, home: bool = True, cells: tuple[int, int] = (-1, -1),
               state: str = "", choose: bool = False):
    """The segments (name, method, path, collision model) for one grasp candidate, or (None, reason).

    `cells` (pick, place) and `state` look up what the scene's library found before: first IK seeds, paths
    before RRT.  `choose` (building the library): of up to MAX_ANCHORS grasp and place configurations, the one
    whose free moves are direct edges most often (`_direct_free_moves`), not the first."""
    from pydrake.math import RigidTransform
    others = [p for p in poses if p.index != target.index]
    u_pick, d_pick = np.asarray(at_pick.direction_W), at_pick.distance_m
    u_place, d_place = np.asarray(at_place.direction_W), at_place.distance_m
    up = np.array([0.0, 0.0, 1.0])
    X_grasp = target.transform() @ grasp.X_OT
    X_place = place.transform() @ grasp.X_OT
    held = (target.index, object_in_hand(grasp))
    X = {
        "pregrasp": _shifted(X_grasp, -u_pick * d_pick),
        "grasp": X_grasp,
        "clear": _shifted(X_grasp, up * SUPPORT_CLEAR_M),
        "lift": _shifted(X_grasp, up * d_pick) if at_pick.vertical else
                _shifted(X_grasp, up * SUPPORT_CLEAR_M - u_pick * d_pick),
        "preplace": _shifted(X_place, up * d_place) if at_place.vertical else
                    _shifted(X_place, up * SUPPORT_CLEAR_M - u_place * d_place),
        "place_high": _shifted(X_place, up * SUPPORT_CLEAR_M),
        "place": X_place,
        "retreat": _shifted(X_place, -u_place * d_place),
    }
    models = {"all": (poses, None), "others": (others, None), "held": (others, held),
              "placed": (others + [place], None)}
    seeds = [q_start, scene.home, *EXTRA_SEEDS]
    q, paths = {}, {}
    move_curves = {}        # each move's timing curves, checked as the arm will run them
    scene.set_objects(*models["all"])      # the free moves run last: a start in collision fails first, at once
    if not scene.free(q_start):
        return None, f"to_pregrasp: start configuration in collision ({grasp.name} grasp)"

    def anchors(name, model, extra_seeds=(), near=()):
        """IK solutions for a contact-side waypoint, one per seed that converges (distinct ones); `near` seeds
        (the library's, a few mm from the answer) first, solved like a straight move's."""
        found = []
        for k, seed in enumerate(solve_ik_seeds([*near, *extra_seeds, *seeds], scene)):
            scene.set_objects(*models[model])
            sol = solve_ik(scene, X[name], [seed], random_restarts=0, quick_first=k < len(near))
            if sol is not None and all(np.max(np.abs(sol - f)) > 0.1 for f in found):
                found.append(sol)
                yield sol
                if len(found) >= MAX_ANCHORS:
                    return

    def chain(seg, a, b, model):
        """Straight from the known waypoint a to b; stores the path in execution order."""
        scene.set_objects(*models[model])
        side = pick if b in PICK_SIDE else drop
        path, curves = _straight(scene, q[a], X[a], X[b], library.seed(target.index, side, grasp.name, b, state),
                                 library.seed(target.index, side, grasp.name, middle_waypoint(seg), state))
        if path is None:
            return False
        q[b] = path[-1]
        paths[seg] = path
        move_curves[seg] = curves
        return True

    def settle(name, model, extra_seeds, near, chains, moves, free_moves):
        """The first IK solution of `name` from which every straight move in `chains` is free ("" or why not);
        with `choose`, of those, the one whose `free_moves` (a, b, model) are direct edges most often, then
        the shortest."""
        settled = []
        for q[name] in anchors(name, model, extra_seeds, near):
            if all(chain(*c) for c in chains):
                if not choose:
                    return ""
                settled.append((_direct_free_moves(scene, [(q_of(a), q_of(b), models[m]) for a, b, m in free_moves]),
                                len(settled), dict(q), dict(paths), dict(move_curves)))
        if settled:
            _, _, q_best, paths_best, curves_best = min(settled, key=lambda s: s[:2])
            q.update(q_best)
            paths.update(paths_best)
            move_curves.update(curves_best)
            return ""
        if name in q:
            return f"no {name} configuration with a free straight {moves} ({grasp.name} grasp)"
        return f"no collision-free IK solution for the {name} pose ({grasp.name} grasp)"

    def q_of(waypoint):
        return q_start if waypoint == "start" else scene.home if waypoint == "home" else q[waypoint]

    # Phase 1: the contact-side waypoints from IK, the straight moves chained out from them
    # (the approach, set-down and lowering are chained backwards and then reversed).
    library, (pick, drop) = scene.library, cells
    why = settle("grasp", "all", (), library.seed(target.index, pick, grasp.name, "grasp", state),
                 [(seg, *STRAIGHT_MOVES[seg]) for seg in ("approach", "lift_off", "lift")], "approach and lift",
                 [("start", "pregrasp", "all")])
    if why:
        return None, why
    why = settle("place", "placed", [q["lift"]], library.seed(target.index, drop, grasp.name, "place", state),
                 [(seg, *STRAIGHT_MOVES[seg]) for seg in ("retreat", "set_down", "lower")], "placing move and retreat",
                 [("lift", "preplace", "held")] + ([("retreat", "home", "placed")] if home else []))
    if why:
        return None, why
    for seg in ("approach", "set_down", "lower"):
        paths[seg] = paths[seg][::-1]
        move_curves[seg] = [Curve(curve.points[::-1]) for curve in reversed(move_curves[seg])]   # the same curves
    # Phase 2: free moves between them, in the order that changes the checker's objects least: phase 1 ends
    # holding the object, and the last move leaves every object standing.
    free_moves = [("transfer", "lift", "preplace", "held")] + ([("to_home", "retreat", None, "placed")] if home else [])
    free_moves.append(("to_pregrasp", None, "pregrasp", "all"))
    for seg, a, b, model in free_moves:
        scene.set_objects(*models[model])
        qa, qb = q_start if a is None else q[a], scene.home if b is None else q[b]
        vias = library.vias(target.index, pick, drop, grasp.name, seg, state)
        detour = library.found_in(target.index, pick, drop, grasp.name, seg, state)
        for paddings, search in free_move_paddings(seg):
            scene.set_paddings(*paddings)
            try:
                result = plan_path(scene, qa, qb, vias=vias, search=search, vias_first=detour)
            finally:
                scene.set_paddings()
            if result.path is not None:
                break
        if result.path is None:
            return None, f"{seg}: {result.reason} ({grasp.name} grasp)"
        paths[seg] = (result.method, result.path)
        move_curves[seg] = result.curves
    order = [("to_pregrasp", "all"), ("approach", "all"), ("close", None), ("lift_off", "others"),
             ("lift", "held"), ("transfer", "held"), ("lower", "held"), ("set_down", "others"), ("open", None),
             ("retreat", "placed")] + ([("to_home", "placed")] if home else [])
    segments = []
    for seg, model in order:
        if model is None:
            segments.append((seg, "gripper", None, None))
        elif isinstance(paths[seg], tuple):
            segments.append((seg, paths[seg][0], paths[seg][1], model))
        else:
            segments.append((seg, "straight", paths[seg], model))
    return (segments, move_curves), ""


def _direct_free_moves(scene: PlanningScene, moves) -> tuple[int, float]:
    """(how many of `moves` (qa, qb, set_objects' arguments) are not one free edge at the paddings a free move
    tries first plus CHOICE_MARGIN_M, their joint-space length): the library's choice of configurations, so that
    lowering later finds its free moves at once and short (with the hand pitched 8 deg, the first IK answer for
    a table slot's grasp swung the wrist through the table on the way from home), also with the objects a few
    mm off their cells (a transfer free only at the nominal poses sent 4 of 640 noisy shelf lowerings to
    RRT-Connect, 0.23-0.46 s each)."""
    blocked, length = 0, 0.0
    scene.set_paddings(*(padding_m + CHOICE_MARGIN_M for padding_m in free_move_paddings("to_home")[0][0]))
    try:
        for qa, qb, objects in moves:
            scene.set_objects(*objects)
            blocked += not scene.path_free_dense([qa, qb])
            length += float(np.linalg.norm(np.asarray(qb) - np.asarray(qa)))
    finally:
        scene.set_paddings()
    return blocked, length


def free_move_paddings(move: str) -> list[tuple[tuple[float, float, float], bool]]:
    """The (arm, hand, fingers) paddings a free move is tried with, in order, the first that gives a path, and
    whether RRT-Connect may search at them (else only the direct edge and stored paths): ends in collision fail
    at once, a failed search spends its timeouts.

    Every body keeps WIDE_PADDING_M where the direct edge or a stored path does (their dense re-check's gaps, twice
    the padding, grow to 24 mm, and the motion is the same); RRT-Connect searches only at the paddings before.
    The carried transfer keeps it for the hand and what it holds when a path does, against tracking lag and
    slip; the fingers keep the hand's when a path does (they need their own thin one only on the straight moves
    beside the object they squeeze, where it would hold every gap at 4 mm)."""
    narrow, wide = PADDING_M, WIDE_PADDING_M
    hands = (wide, narrow) if move == "transfer" else (narrow,)
    return [((wide, wide, wide), False)] + [((narrow, hand_m, fingers_m), True)
                                            for hand_m in hands for fingers_m in (hand_m, FINGER_PADDING_M)]


def lower_action(scene: PlanningScene, poses: list[ObjectPose], action: Action, q_start,
                 home: bool = True, choose: bool = False) -> ActionMotion:
    """Grasp, IK, motion and timing for `action` with the objects at `poses` (their true poses).

    `home=False` ends the trajectory at the retreat pose (the next action starts there); `choose=True` (building
    the motion library) spends more IK on configurations whose free moves are direct edges (`_try_grasp`)."""
    t0 = time.perf_counter()
    task = scene.task
    target = object_in_cell(task, poses, action.pick)
    if target is None:
        return ActionMotion(action, False, f"no object stands in cell {action.pick}")
    if object_in_cell(task, poses, action.place) is not None:
        return ActionMotion(action, False, f"cell {action.place} is occupied")
    nominal = cell_pose(task, action.place, target.index, target.yaw)
    place = ObjectPose(target.index, (nominal.xyz[0], nominal.xyz[1], nominal.xyz[2] + RELEASE_HEIGHT_M), target.yaw)
    state = state_from_positions(task, [p.xyz for p in poses]) or ""
    reasons = []
    # The grasps the library knows at this cell first (the one that worked there before), then the rest in order.
    candidates = sorted(grasps_for(task, target.index),
                        key=lambda g: not scene.library.knows(target.index, action.pick, g.name, state))
    for n, grasp in enumerate(candidates, 1):
        found, reason = _try_grasp(scene, poses, target, grasp, place, q_start,
                                   approach_for(task, action.pick), approach_for(task, action.place), home,
                                   (action.pick, action.place), state, choose)
        if found is None:
            reasons.append(reason)
            continue
        segments, curves = found
        carrying = MoveLimits(TIMING_SHARE, CARRY_TCP_SPEED_M_S, CARRY_TCP_ACCEL_M_S2,
                              scene.tcp_positions)
        pieces = [("gripper", name, name) if method == "gripper" else
                  ("move", curves[name], name, carrying if model == "held" else MoveLimits())
                  for name, method, path, model in segments]
        trajectory = build_trajectory(pieces, q_start, robot=scene.robot)
        scene.set_objects(poses)
        return ActionMotion(action, True, "", grasp.name, target.index, segments, trajectory,
                            time.perf_counter() - t0, ObjectPose(target.index, nominal.xyz, target.yaw), n,
                            closing_width_m(scene.layout.objects[target.index], grasp))
    scene.set_objects(poses)
    return ActionMotion(action, False, "; ".join(dict.fromkeys(reasons)), object_index=target.index,
                        planning_s=time.perf_counter() - t0, candidates_tried=len(candidates))
