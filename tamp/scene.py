"""The planning model of one task: the 7-DoF Panda, the fixed scenery, and a collision checker.

Objects are free bodies of the planning plant, placed by their part of the
checker's configuration, and so is what the hand holds (each object's held
copy hangs under the hand on a free joint), so one checker serves every state
of the task and nothing is added to it per query.  `ObjectPose` lists are
plain data shared with the simulation, which reads them back after each action.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from core.defaults import POSITION_MARGIN_RAD
from scenes.layout import get_layout
from scenes.robots import PANDA, Robot
from scenes.rules import get_task
from tamp.kinematics import body_poses, chain_of

# Clearances (DRAKE-FACTS: at a grasp the fingertips are ~15 mm above the
# table, so padding 0.01 + IK bound 0.01 makes every grasp infeasible).
PADDING_M = 0.005           # checker padding between robot (and held object) and environment
FINGER_PADDING_M = 0.002    # the open fingers pass 4-7 mm beside the object they will squeeze
# The carried transfer (an RRT path, fast) keeps the hand and what it holds this far from the scenery when a path
# with it is found (else PADDING_M): tracking lag and a degree of slip in the pads brought a held pot 5 mm closer
# than planned, onto a shelf.
TRANSFER_PADDING_M = 0.012
IK_DISTANCE_M = 0.001       # extra minimum distance IK keeps on top of the padding (pads-bowl: 7 mm)
EDGE_STEP_RAD = 0.02        # edge checks: the checker's interpolation step
DENSE_STEP_RAD = 0.005      # a spline's samples for its dense re-check (then spaced by the gap below)
# The dense re-check of every finished path spaces its configurations so that between two of them no point of a
# body of the arm, or of what it holds, moves more than GAP_PER_PADDING times the padding that body keeps from the
# environment then (the fingers' 2 mm: 4 mm; the arm's 5 mm: 10 mm), so nothing the checker pads can be touched
# unseen between checks.  (0.005 rad in the joint that moves most, the rule before, let points move up to 6.6 mm
# while most moved under 2: benchmarks/sample_gaps.py.)
GAP_PER_PADDING = 2.0
GAP_PROBE_RAD = 0.25        # a segment's corners are measured this often along it (at 0.5 rad, up to 1.23x low)
CURVE_PROBE_RAD = 0.25      # a curve's corner velocities this often
GAP_SAFETY = 1.2            # over the rates measured: on random segments the true one was up to 1.11x
FINGERS = ("panda_leftfinger", "panda_rightfinger")
_PADDED = ("arm", "hand", "fingers")       # which of `PlanningScene.paddings` a body keeps
TCP_IN_HAND = np.array([0.0, 0.0, 0.1034])   # centre of the finger pads in the panda_hand frame
# A carried object stays upright within this: an RRT path is otherwise free to
# turn a held pot upside down (seen: 138 deg), and what is turned over in two
# pads can slip and land toppled, as it would spill in a real lab.
CARRY_TILT_MAX_DEG = 30.0
TILT_STEP_RAD = 0.02        # the finest a held object's tilt is tested along a path (near the limit)
TILT_PROBE_RAD = 0.25       # a held object's tilt is first tested this often (in the leaning joints' turns), at once


@dataclass(frozen=True)
class ObjectPose:
    """Where object `index` (layout order) stands: its base centre and yaw."""
    index: int
    xyz: tuple[float, float, float]
    yaw: float = 0.0

    def transform(self):
        return self._X_WO

    @cached_property
    def _X_WO(self):
        """Made once (~15 us, and lowering places the same poses a dozen times a transition); not to be modified."""
        from pydrake.math import RigidTransform, RollPitchYaw
        return RigidTransform(RollPitchYaw(0, 0, self.yaw), list(self.xyz))


def cell_pose(task: str, cell: int, index: int, yaw: float = 0.0) -> ObjectPose:
    """The nominal pose of an object in `cell` (shelf slots: the inner side, 6 cm from the unit's centre)."""
    layout = get_layout(task)
    x, y, z = (float(v) for v in layout.cells[cell])
    if layout.shelves and cell >= 4:
        y += layout.slot_side_offset_m * (-1.0 if y > 0 else 1.0)
    return ObjectPose(index, (x, y, z), yaw)


def poses_for_state(task: str, state: str, order=None) -> list[ObjectPose]:
    """Objects 0..3 (or `order`'s, a permutation) at their nominal poses in the occupied cells of `state`, in
    cell order."""
    get_task(task).check_state(state)
    cells = [k for k, c in enumerate(state) if c == "1"]
    order = range(len(cells)) if order is None else order
    return [cell_pose(task, k, int(i)) for i, k in zip(order, cells)]


# Where an object absent from a check stands (held, or not in the state): far below the floor, out of every reach.
AWAY_M = (0.0, 0.0, -10.0)


class PlanningScene:
    """Planning plant + SceneGraphCollisionChecker for one task and arm; objects set per query.

    The objects are free bodies of the planning plant, so setting where they stand changes only the
    environment's part of each checked configuration (adding a shape to the checker costs ~1.1 ms a primitive,
    copied into every context); with nothing to copy, the checker keeps one context a core and checks an
    edge's configurations on all of them. What the hand holds is that object's held copy, a body on a free joint
    under the hand, placed by the grasp the same way.
    Configurations here are the arm's 7 joints; `full(q)` is the checker's whole q.
    Both arms are planned with the Panda's kinematics; `robot` sets the joint
    range every configuration keeps (its position limits less POSITION_MARGIN_RAD).
    `library` holds what lowering found before in this world (tamp.experience): seeds, never answers.
    """

    def __init__(self, task: str, robot: Robot = PANDA, use_library: bool = True):
        from pydrake.common import Parallelism
        from pydrake.math import RigidTransform
        from pydrake.planning import SceneGraphCollisionChecker
        from scenes.world import HELD_AWAY_M, build_world
        self.task = task
        self.layout = get_layout(task)
        self.world = build_world(task, light_rig_count=0, clutter=False, distractors=False, robot="planning")
        self.plant = self.world.plant
        # The held copies count as the robot (they move with it); their joints are not planned, only placed.
        self.checker = SceneGraphCollisionChecker(
            model=self.world.diagram, robot_model_instances=[self.world.panda, self.world.held[0].model_instance()],
            edge_step_size=EDGE_STEP_RAD, env_collision_padding=PADDING_M, self_collision_padding=0.0,
            implicit_context_parallelism=Parallelism.Max())
        self.hand = self.plant.GetBodyByName("panda_hand", self.world.panda)
        # The Panda's bodies with collision geometry, and those that keep each of `paddings` (held copies: the hand's)
        self.colliding = [b for b in (self.plant.get_body(i) for i in self.plant.GetBodyIndices(self.world.panda))
                          if self.plant.GetCollisionGeometriesForBody(b)]
        self._padded_bodies = [[b for b in self.colliding if _padded(b.name()) == k] for k in range(len(_PADDED))]
        self._padded_bodies[_PADDED.index("hand")] += self.world.held
        self.set_paddings()
        # A held copy collides with what a shape on the hand would: not the hand, nor what the hand may touch
        # (the SRDF's pairs), nor the other copies (all hang at one spot far away).
        # (one matrix for all: a filter set pair by pair costs ~1 ms with two contexts)
        matrix = self.checker.GetFilteredCollisionMatrix().copy()   # 1 filtered, 0 checked, -1 on the diagonal
        hand, copies = int(self.hand.index()), [int(c.index()) for c in self.world.held]
        row = matrix[hand].copy()
        row[[hand, *copies]] = 1
        for c in copies:
            matrix[c, :], matrix[:, c] = row, row
            matrix[c, c] = -1
        self.checker.SetCollisionFilterMatrix(matrix)
        self._held_joints = [self.plant.GetJointByName(copy.name()) for copy in self.world.held]
        self._arm = self.plant.GetPositionsFromArray(
            self.world.panda, np.arange(self.plant.num_positions(), dtype=float)).astype(int)
        self._placing = self.plant.CreateDefaultContext()      # where each object stands: its q is read back
        self._X_away = RigidTransform(list(AWAY_M))
        self._X_held_away = RigidTransform([0.0, 0.0, HELD_AWAY_M])
        self._X_HT = RigidTransform(TCP_IN_HAND)
        self.robot = robot
        self.lower = np.maximum(self.plant.GetPositionLowerLimits()[self._arm], np.add(robot.q_min, POSITION_MARGIN_RAD))
        self.upper = np.minimum(self.plant.GetPositionUpperLimits()[self._arm], np.subtract(robot.q_max, POSITION_MARGIN_RAD))
        self.home = np.array(self.layout.rest_pose, float)
        if np.any(self.home < self.lower) or np.any(self.home > self.upper):
            raise ValueError(f"the {task} rest pose lies outside the {robot.name}'s joint range")
        from tamp.experience import MotionLibrary, load_library
        # What lowering found before (IK seeds, candidate paths); `use_library=False` plans from scratch.
        self.library = load_library(task, robot) if use_library else MotionLibrary()
        self._held: tuple | None = None         # what the hand holds (index, X_HO as a hashable key)
        self.holding: tuple | None = None       # ... as set_objects got it: (index, X_HO)
        self._held_up = None                    # the held object's up axis in the hand frame
        self._standing: dict[int, ObjectPose] | None = None
        # IK and the TCP's pose on the arm alone (7 positions, not the checker's objects' too).
        self.arm_plant, self.arm_hand = _arm_plant()
        self.arm_context = self.arm_plant.CreateDefaultContext()
        # The bounding-box corners of every colliding arm body (in its frame) and of each held copy (in the
        # object's): how far they move between two checked configurations bounds every point's (gap_step).
        # Their bodies' poses come many configurations at once (tamp.kinematics: `_chain`'s bodies are these,
        # then the hand, which carries a held object and the TCP).
        inspector = self.world.scene_graph.model_inspector()
        boxed = [self.arm_plant.GetBodyByName(body.name()) for body in self.colliding]
        self._chain = chain_of(self.arm_plant, self.arm_context, [*boxed, self.arm_hand])
        self._hand_in_chain = len(boxed)
        # Each box's body (in `_chain`), its corners there, and which of `paddings` it keeps (a held object's: the
        # hand's).
        self._arm_boxes = (np.arange(len(boxed)),
                           np.array([_box_corners(self.plant, inspector, body) for body in self.colliding]),
                           np.array([_padded(body.name()) for body in self.colliding]))
        self._held_boxes = [_box_corners(self.plant, inspector, copy) for copy in self.world.held]
        # Each arm joint (child body, its frame there, axis) and which boxed bodies it moves (a held object's box,
        # last when there is one, moves with the hand).
        arm = self.arm_plant
        joints = sorted((arm.get_joint(i) for i in arm.GetJointIndices(self.arm_hand.model_instance())
                         if arm.get_joint(i).num_positions() == 1), key=lambda joint: joint.position_start())
        boxed = [b.index() for b in boxed]
        self._revolute = (np.array([boxed.index(j.child_body().index()) for j in joints]),
                          np.array([j.frame_on_child().GetFixedPoseInBodyFrame().GetAsMatrix4() for j in joints]),
                          np.array([j.revolute_axis() for j in joints]))
        self._outboard = (self._chain.after[:, None] >= np.arange(len(joints))).astype(float)    # `_chain`'s bodies
        # Which joints can lean a held object: one turning about the vertical on a body fixed to the world (the
        # Panda's first) turns everything outboard of it about the vertical, which leaves every lean as it was.
        fixed = {b.index() for b in arm.GetBodiesWeldedTo(arm.world_body())}
        self._tilting = np.array([not (j.parent_body().index() in fixed and abs(
            (arm.EvalBodyPoseInWorld(self.arm_context, j.parent_body()).rotation()
             @ j.frame_on_parent().GetFixedPoseInBodyFrame().rotation()).matrix() @ j.revolute_axis())[2] > 1 - 1e-12)
            for j in joints])
        self.set_objects([])

    # --- what stands where -------------------------------------------------
    def set_objects(self, poses: list[ObjectPose], held: tuple[int, object] | None = None) -> None:
        """Environment = `poses` (objects standing); `held` = (index, X_HO) carried by the hand.

        Both are placed by the environment's part of the checked q (nothing is added to the checker): a change
        costs only setting and reading back the poses.
        """
        standing = {p.index: p for p in poses}
        key = None if held is None else (held[0], tuple(np.round(held[1].GetAsMatrix34().ravel(), 9)))
        if standing != self._standing or key != self._held:
            for index, body in enumerate(self.world.objects):
                pose = standing.get(index)
                self.plant.SetFreeBodyPose(self._placing, body, self._X_away if pose is None else pose.transform())
            for index, joint in enumerate(self._held_joints):
                joint.SetPose(self._placing, held[1] if key is not None and index == held[0] else self._X_held_away)
            self._q_env = self.plant.GetPositions(self._placing)
            self._standing, self._held, self.holding = standing, key, held
            self._boxes = self._boxes_for(held)
        self._held_up = None if held is None else held[1].rotation().matrix()[:, 2].copy()

    def _boxes_for(self, held) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bodies (in `_chain`) whose boxes bound the moving geometry, the boxes' corners in their frames, and
        which padding each keeps: the arm's, and with `held` (index, X_HO) the held object's on the hand."""
        bodies, corners, roles = self._arm_boxes
        if held is None:
            return bodies, corners, roles
        X_HO = held[1].GetAsMatrix4()
        corners_H = self._held_boxes[held[0]] @ X_HO[:3, :3].T + X_HO[:3, 3]
        return (np.append(bodies, self._hand_in_chain), np.concatenate([corners, corners_H[None]]),
                np.append(roles, _PADDED.index("hand")))

    def box_clearances(self, qs, points, held: tuple[int, object] | None = None) -> np.ndarray:
        """How far each of `points` (n, 3) lies outside the nearest bounding box of the arm's bodies (and, with
        `held` (index, X_HO), of the held object) at each of `qs`: (configurations, n), 0 inside one."""
        bodies, corners, _ = self._boxes_for(held)
        X = body_poses(self._chain, qs, bodies)                              # (m, b, 4, 4)
        lo, hi = corners.min(axis=1), corners.max(axis=1)                    # axis-aligned in their bodies' frames
        offset = np.asarray(points, float)[None, None] - X[:, :, None, :3, 3]         # (m, b, n, 3)
        local = np.einsum("mbij,mbni->mbnj", X[..., :3, :3], offset)
        outside = local - np.clip(local, lo[None, :, None], hi[None, :, None])
        return np.linalg.norm(outside, axis=3).min(axis=1)

    def object_spheres(self, pose: ObjectPose, count: int = 3) -> tuple[np.ndarray, float]:
        """The centres (world, (count, 3)) and the radius of `count` equal spheres, stacked along its height, that
        together cover the bounding box of the object at `pose` (one sphere around a tall object's box reaches
        far beyond its sides)."""
        corners = self._held_boxes[pose.index]          # the held copy's: the object's shape, in its frame
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        half = (hi - lo) / 2
        slab = half[2] / count
        centres = np.tile((lo + hi) / 2, (count, 1))
        centres[:, 2] = lo[2] + slab * (2 * np.arange(count) + 1)
        X = pose.transform().GetAsMatrix4()
        return centres @ X[:3, :3].T + X[:3, 3], float(np.linalg.norm([half[0], half[1], slab]))

    def box_gaps(self) -> np.ndarray:
        """How far each box (`_boxes`: the arm's bodies', then a held object's) may move between two checked
        configurations: GAP_PER_PADDING times the padding it keeps from the environment now."""
        return GAP_PER_PADDING * np.array(self.paddings)[self._boxes[2]]

    def full(self, q) -> np.ndarray:
        """The checker's configuration: the arm at `q`, the objects where set_objects put them."""
        x = self._q_env.copy()
        x[self._arm] = q
        return x

    def set_paddings(self, arm_m: float = PADDING_M, hand_m: float = PADDING_M,
                     fingers_m: float = FINGER_PADDING_M) -> None:
        """Clearance the arm's links, the hand (and a held object) and the fingers keep from the environment in
        every check (`paddings`, in that order); the dense re-check's gaps follow (`box_gaps`)."""
        before = getattr(self, "paddings", (None,) * len(_PADDED))
        self.paddings = (arm_m, hand_m, fingers_m)
        for bodies, padding_m, was in zip(self._padded_bodies, self.paddings, before):
            for body in bodies if padding_m != was else ():
                self.checker.SetPaddingOneRobotBodyAllEnvironmentPairs(body.index(), padding_m)

    # --- checks --------------------------------------------------------------
    def free(self, q) -> bool:
        """Collision-free, and a held object upright within CARRY_TILT_MAX_DEG."""
        q = np.asarray(q, float)
        return self.upright(q) and self.collision_free(q)

    def collision_free(self, q) -> bool:
        return bool(self.checker.CheckConfigCollisionFree(self.full(q)))

    def upright(self, q) -> bool:
        if self._held_up is None:
            return True
        return bool(self._tilt(q) <= np.radians(CARRY_TILT_MAX_DEG))     # a Python bool: OMPL's validity test

    def _tilt(self, q) -> float:
        """How far (rad) the held object's up axis leans from the vertical at `q`."""
        R_WH = self.tcp_pose(q).rotation().matrix()      # the TCP frame is the hand's, shifted
        return float(np.arccos(np.clip((R_WH @ self._held_up)[2], -1.0, 1.0)))

    def _tilts(self, qs) -> np.ndarray:
        """`_tilt` at each of `qs`, at once."""
        R_WH = body_poses(self._chain, qs, self._hand_in_chain)[:, :3, :3]
        return np.arccos(np.clip(R_WH[:, 2] @ self._held_up, -1.0, 1.0))

    def _upright_along(self, path) -> bool:
        """The held object upright within CARRY_TILT_MAX_DEG all along `path`.

        It turns with the hand, and the hand turns by at most the sum of the joints' turns (each turns it about
        a unit axis; the first joint's, about the vertical, leans nothing: `_tilting`), so the lean changes no
        faster than the other joints turn between them: a stretch between two tested configurations stays
        upright when its turns fit within both ends' margins to the limit.  The leans are tested at every
        TILT_PROBE_RAD of those turns along the path and at its end, at once, then at the middle of every
        stretch they do not clear, at once, and so on; a stretch TILT_STEP_RAD long in the joint that moves most
        is not cut further (near the limit, as the test before stepped)."""
        limit = np.radians(CARRY_TILT_MAX_DEG)
        path = np.asarray(path, float)
        turns = np.abs(np.diff(path, axis=0))
        lengths = turns[:, self._tilting].sum(axis=1)
        finest = TILT_STEP_RAD * lengths / np.maximum(turns.max(axis=1), 1e-300)      # each segment's, in lengths
        ends = np.concatenate([[0.0], np.cumsum(lengths)])

        def leans_at(x) -> tuple[np.ndarray, np.ndarray]:
            """The leans at turns x from the start, and the segments they lie on."""
            k = np.minimum(np.searchsorted(ends, x, side="right") - 1, len(lengths) - 1)
            t = np.where(lengths[k] > 0, (x - ends[k]) / np.maximum(lengths[k], 1e-300), 1.0)
            return self._tilts(path[k] + (path[k + 1] - path[k]) * np.minimum(t, 1.0)[:, None]), k

        marks = np.append(np.arange(0.0, ends[-1], TILT_PROBE_RAD), ends[-1])
        leans, segments = leans_at(marks)
        while not np.any(leans > limit):
            margins = limit - leans
            widths = np.diff(marks)
            cut = (widths > margins[:-1] + margins[1:]) & (widths > finest[segments[:-1]])
            if not cut.any():
                return True
            middles = (marks[:-1][cut] + marks[1:][cut]) / 2
            more, where = leans_at(middles)
            order = np.argsort(np.concatenate([marks, middles]), kind="stable")
            marks = np.concatenate([marks, middles])[order]
            leans = np.concatenate([leans, more])[order]
            segments = np.concatenate([segments, where])[order]
        return False

    def path_free_dense(self, path, gap_m: float | None = None) -> bool:
        """Collision-free at every configuration of `dense_samples(path, gap_m)`, and a held object upright all
        along it (`_upright_along`).

        A segment goes to Drake's edge check on every core (which stops at its first collision), given the L2
        step that makes its samples those of `dense_samples`; a run of a spline's samples is checked as one
        batch, each configuration once, instead of every one twice as the end of one edge and the start of the
        next."""
        from pydrake.common import Parallelism
        path = [np.asarray(q, float) for q in path]
        if len(path) == 1:
            return self.free(path[0])
        if self._held_up is not None and not self._upright_along(path):
            return False
        everywhere = Parallelism.Max()
        try:
            for edge, configurations in self._dense_pieces(path, gap_m):
                if edge:
                    (qa, qb), n = configurations
                    # a hair over L2 / n: Drake cuts the edge into ceil(L2 / step) pieces, n and not n + 1
                    self.checker.set_edge_step_size(float(np.linalg.norm(qb - qa)) / n * (1 + 1e-9))
                    free = self.checker.CheckEdgeCollisionFreeParallel(self.full(qa), self.full(qb), everywhere)
                else:
                    free = all(self.checker.CheckConfigsCollisionFree([self.full(q) for q in configurations],
                                                                        everywhere))
                if not free:
                    return False
            return True
        finally:
            self.checker.set_edge_step_size(EDGE_STEP_RAD)

    def dense_samples(self, path, gap_m: float | None = None) -> list:
        """The configurations the dense re-check tests along `path`, in order, each once: between two of them no
        point of a body of the arm, or of what it holds, moves more than its gap (`box_gaps`), or than `gap_m`
        when given (`gap_step`, piece by piece)."""
        out = []
        for edge, configurations in self._dense_pieces([np.asarray(q, float) for q in path], gap_m):
            if edge:
                (qa, qb), n = configurations
                configurations = [qa + (qb - qa) * (k / n) for k in range(1 if out else 0, n + 1)]
            out += configurations
        return out

    def _dense_pieces(self, path, gap_m: float | None):
        """(True, ((qa, qb), n)) for each segment longer than DENSE_STEP_RAD, cut evenly into n pieces no longer
        than its gap step (Drake's edge check tests both its ends), and (False, configurations) for each run of
        shorter ones, spaced at its own; a run after the first leaves out its start, the piece before's end."""
        for k, (samples, run) in enumerate(_runs(path, DENSE_STEP_RAD)):
            step = self.gap_step(run, gap_m)
            if samples:
                yield False, _spaced(run, step)[0 if k == 0 else 1:]
            else:
                yield True, ((run[0], run[1]), max(1, int(np.ceil(float(np.max(np.abs(run[1] - run[0]))) / step))))

    def gap_step(self, path, gap_m: float | None = None) -> float:
        """The joint step (rad, in the joint that moves most) at which no point of a body of the arm, or of what
        it holds, moves more than that body's gap (`box_gaps`; `gap_m` for every body when given) along `path`:
        a straight segment [qa, qb], or a run of a curve's fine samples.

        A point of a rigid body moves by an affine function of where it sits in the body, so no point inside a
        box around the body moves farther than the box's farthest-moving corner: the fastest corner's rate (m a
        rad) bounds every point's, and the body whose rate is the largest share of its gap sets the step.  Along
        a segment it is measured by the corners' chords between configurations GAP_PROBE_RAD apart.  Along a
        curve, whose heading turns, each fine step's rate is taken at its own heading from the corners'
        velocities (each joint turns those outboard of it about its axis) at either of the configurations
        CURVE_PROBE_RAD apart around it.  The step keeps a margin of GAP_SAFETY."""
        path = np.asarray(path, float)
        gaps = self.box_gaps() if gap_m is None else np.full(len(self._boxes[2]), float(gap_m))
        if len(path) == 2:
            heading = path[1] - path[0]
            largest = float(np.max(np.abs(heading)))
            m = int(np.ceil(largest / GAP_PROBE_RAD))
            if m == 0:
                return np.inf
            corners = self._box_poses(path[0] + heading * (np.arange(m + 1) / m)[:, None])[0]
            chords = np.linalg.norm(np.diff(corners, axis=0), axis=3).max(axis=(0, 2))      # each body's longest
            rate = float(np.max(chords / gaps)) * m / largest
        else:
            turns = np.diff(path, axis=0)
            largest = np.abs(turns).max(axis=1)
            moving = np.flatnonzero(largest > 0)
            if not len(moving):
                return np.inf
            headings = turns[moving] / largest[moving, None]
            along = np.concatenate([[0.0], np.cumsum(largest)])
            probes = [*np.searchsorted(along, np.arange(0.0, along[-1], CURVE_PROBE_RAD)), len(path) - 1]
            jacobians = self._corner_jacobians(path[probes])
            before = np.searchsorted(np.asarray(probes[:-1]), moving, side="right") - 1      # each step's probes
            rate = 0.0
            for k in np.unique(before):         # each step's headings at the probes either side of it, only
                turning, probed = headings[before == k].T, jacobians[k:k + 2]
                speeds = np.linalg.norm(probed @ turning, axis=2).reshape(len(probed), len(gaps), -1, turning.shape[1])
                rate = max(rate, float(np.max(speeds.max(axis=2) / gaps[None, :, None])))
        return 1.0 / (GAP_SAFETY * rate) if rate > 0 else np.inf

    def _corner_jacobians(self, qs) -> np.ndarray:
        """d(box corners)/dq at each of `qs`, (configurations, corners, 3, 7): each joint turns the corners of the
        bodies outboard of it about its axis."""
        P, X = self._box_poses(qs)                     # (m, b, 8, 3), (m, b, 4, 4)
        child, X_CM, axis = self._revolute             # each joint's frame on its child (a boxed body), its axis
        X_WM = X[:, child] @ X_CM
        axes = np.matmul(X_WM[..., :3, :3], axis[:, :, None])[..., 0]                     # (m, 7, 3)
        velocity = _cross(axes[:, None, None], P[:, :, :, None, :] - X_WM[:, None, None, :, :3, 3])   # (m, b, 8, 7, 3)
        velocity *= self._outboard[:P.shape[1], None, :, None]
        return velocity.reshape(len(P), -1, axes.shape[1], 3).transpose(0, 1, 3, 2)

    def _box_poses(self, qs) -> tuple[np.ndarray, np.ndarray]:
        """The boxes' corners in the world at each of `qs`, (configurations, boxes, 8, 3), and their bodies' poses,
        (configurations, boxes, 4, 4)."""
        bodies, corners, _ = self._boxes
        X = body_poses(self._chain, qs, bodies)
        return np.matmul(corners[None], X[..., :3, :3].swapaxes(-1, -2)) + X[:, :, None, :3, 3], X

    # --- kinematics ------------------------------------------------------------
    def tcp_pose(self, q):
        """X_W(tcp): the hand frame moved to the centre of the finger pads."""
        self.arm_plant.SetPositions(self.arm_context, np.asarray(q, float))
        return self.arm_plant.EvalBodyPoseInWorld(self.arm_context, self.arm_hand) @ self._X_HT

    def tcp_positions(self, qs) -> np.ndarray:
        """The TCP's position at each of `qs`, (configurations, 3)."""
        X_WH = body_poses(self._chain, qs, self._hand_in_chain)
        return X_WH[:, :3, :3] @ TCP_IN_HAND + X_WH[:, :3, 3]

    def full_variables(self, prog, q_vars) -> np.ndarray:
        """The checker's q as variables of `prog`: the arm's `q_vars`, and the objects' held where they stand
        (for a constraint on the checker, such as a minimum distance)."""
        env = np.setdiff1d(np.arange(len(self._q_env)), self._arm)
        fixed = prog.NewContinuousVariables(len(env), "objects")
        prog.AddBoundingBoxConstraint(self._q_env[env], self._q_env[env], fixed)
        out = np.empty(len(self._q_env), dtype=object)
        out[self._arm], out[env] = list(q_vars), list(fixed)
        return out


def _arm_plant():
    """The planning Panda alone (fingers welded open, link0 at the world origin, as in the planning world)."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from scenes.panda import panda_urdf_fingers_open
    plant = MultibodyPlant(0.0)
    panda = Parser(plant, "panda").AddModels(str(panda_urdf_fingers_open()))[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", panda), RigidTransform())
    plant.Finalize()
    return plant, plant.GetBodyByName("panda_hand", panda)


def body_points(plant, inspector, body) -> np.ndarray:
    """Points of `body`'s collision geometry in its frame, (n, 3): a mesh's convex hull's vertices, a box's
    corners, 32 points around each rim of a cylinder or capsule (and a capsule's tips), a sphere's poles."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere
    ring = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    circle = np.stack([np.cos(ring), np.sin(ring), np.zeros_like(ring)], axis=1)
    axes = np.vstack([np.eye(3), -np.eye(3)])
    points = []
    for geometry in plant.GetCollisionGeometriesForBody(body):
        shape = inspector.GetShape(geometry)
        if isinstance(shape, (Mesh, Convex)):
            hull = shape.GetConvexHull()
            local = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        elif isinstance(shape, Box):
            local = _corners(-shape.size() / 2, shape.size() / 2)
        elif isinstance(shape, Cylinder):
            local = np.vstack([shape.radius() * circle + [0, 0, z] for z in (-shape.length() / 2, shape.length() / 2)])
        elif isinstance(shape, Capsule):
            h = shape.length() / 2
            local = np.vstack([shape.radius() * circle + [0, 0, z] for z in (-h, h)] +
                              [[[0, 0, h + shape.radius()], [0, 0, -h - shape.radius()]]])
        elif isinstance(shape, Sphere):
            local = shape.radius() * axes
        elif isinstance(shape, Ellipsoid):
            local = axes * [shape.a(), shape.b(), shape.c()]
        else:
            raise TypeError(f"no points for a {type(shape).__name__} on {body.name()}")
        X_BG = inspector.GetPoseInFrame(geometry).GetAsMatrix4()
        points.append(local @ X_BG[:3, :3].T + X_BG[:3, 3])
    return np.vstack(points)


def _padded(name: str) -> int:
    """Which of `PlanningScene.paddings` (`_PADDED`) the Panda body `name` keeps."""
    return _PADDED.index("hand" if name == "panda_hand" else "fingers" if name in FINGERS else "arm")


def _box_corners(plant, inspector, body) -> np.ndarray:
    """The 8 corners, in `body`'s frame, of a box around all of its collision geometry."""
    points = body_points(plant, inspector, body)
    return _corners(points.min(axis=0), points.max(axis=0))


def _cross(a, b) -> np.ndarray:
    """a x b over the last axis, broadcast (numpy's cross is ~5x slower on these small arrays)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _corners(lo, hi) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _runs(path: list, fine: float) -> list:
    """`path` cut into its segments longer than `fine` (False, [qa, qb]) and the runs of shorter ones between
    them (True, their configurations), in order; consecutive pieces share their end configuration."""
    runs = []
    for qa, qb in zip(path[:-1], path[1:]):
        short = float(np.max(np.abs(qb - qa))) <= fine
        if short and runs and runs[-1][0]:
            runs[-1][1].append(qb)
        else:
            runs.append((short, [qa, qb]))
    return runs


def _spaced(path: list, spacing: float) -> list:
    """Configurations along `path` no more than `spacing` rad apart in any joint, measured along the path: its
    ends, points within each longer segment, and of a finely sampled stretch one sample per `spacing`."""
    out, since = [path[0]], 0.0
    for qa, qb in zip(path[:-1], path[1:]):
        largest = float(np.max(np.abs(qb - qa)))
        if since + largest > spacing:
            n = max(1, int(np.ceil(largest / spacing)))
            out += [qa] if since > 0 else []
            out += [qa + (qb - qa) * t for t in np.linspace(0, 1, n + 1)[1:]]
            since = 0.0
        else:
            since += largest
    return out + ([path[-1]] if since > 0 else [])
