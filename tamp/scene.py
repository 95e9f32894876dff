"""The planning model of one task: the 7-DoF Panda, the fixed scenery, and a collision checker.

Objects are not bodies of the planning plant: they are shapes added to the
checker where they stand (on the world frame) or where they are held (on the
hand), so one checker serves every state of the task.  `ObjectPose` lists are
plain data shared with the simulation, which reads them back after each action.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.defaults import POSITION_MARGIN_RAD
from scenes.layout import get_layout
from scenes.robots import PANDA, Robot
from scenes.rules import get_task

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
DENSE_STEP_RAD = 0.005      # the dense re-check of every finished path
TCP_IN_HAND = np.array([0.0, 0.0, 0.1034])   # centre of the finger pads in the panda_hand frame
# A carried object stays upright within this: an RRT path is otherwise free to
# turn a held pot upside down (seen: 138 deg), and what is turned over in two
# pads can slip and land toppled, as it would spill in a real lab.
CARRY_TILT_MAX_DEG = 30.0


@dataclass(frozen=True)
class ObjectPose:
    """Where object `index` (layout order) stands: its base centre and yaw."""
    index: int
    xyz: tuple[float, float, float]
    yaw: float = 0.0

    def transform(self):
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


class PlanningScene:
    """Planning plant + SceneGraphCollisionChecker for one task and arm; objects set per query.

    Both arms are planned with the Panda's kinematics; `robot` sets the joint
    range every configuration keeps (its position limits less POSITION_MARGIN_RAD).
    `library` holds what lowering found before in this world (tamp.experience): seeds, never answers.
    """

    def __init__(self, task: str, robot: Robot = PANDA, use_library: bool = True):
        from pydrake.common import Parallelism
        from pydrake.planning import SceneGraphCollisionChecker
        from scenes.world import build_world
        self.task = task
        self.layout = get_layout(task)
        self.world = build_world(task, light_rig_count=0, clutter=False, distractors=False,
                                 robot="planning", objects=False)
        self.plant = self.world.plant
        self.checker = SceneGraphCollisionChecker(
            model=self.world.diagram, robot_model_instances=[self.world.panda],
            edge_step_size=EDGE_STEP_RAD, env_collision_padding=PADDING_M, self_collision_padding=0.0,
            # One context: every check here runs on one thread, and each added shape is copied into every context.
            implicit_context_parallelism=Parallelism(False))
        self.hand = self.plant.GetBodyByName("panda_hand", self.world.panda)
        for finger in ("panda_leftfinger", "panda_rightfinger"):
            self.checker.SetPaddingOneRobotBodyAllEnvironmentPairs(
                self.plant.GetBodyByName(finger, self.world.panda).index(), FINGER_PADDING_M)
        self.robot = robot
        self.lower = np.maximum(self.plant.GetPositionLowerLimits(), np.add(robot.q_min, POSITION_MARGIN_RAD))
        self.upper = np.minimum(self.plant.GetPositionUpperLimits(), np.subtract(robot.q_max, POSITION_MARGIN_RAD))
        self.home = np.array(self.layout.rest_pose, float)
        if np.any(self.home < self.lower) or np.any(self.home > self.upper):
            raise ValueError(f"the {task} rest pose lies outside the {robot.name}'s joint range")
        from tamp.experience import MotionLibrary, load_library
        # What lowering found before (IK seeds, candidate paths); `use_library=False` plans from scratch.
        self.library = load_library(task, robot) if use_library else MotionLibrary()
        self._groups: dict[str, tuple] = {}     # checker shape group -> what it holds
        self._held_up = None                    # the held object's up axis in the hand frame

    # --- what stands where -------------------------------------------------
    def set_objects(self, poses: list[ObjectPose], held: tuple[int, object] | None = None) -> None:
        """Environment = `poses` (objects standing); `held` = (index, X_HO) carried by the hand.

        Only the groups that change are re-added: adding a shape updates every
        checker context and costs milliseconds.
        """
        from scenes.shapes import shape_parts
        self._held_up = None if held is None else held[1].rotation().matrix()[:, 2].copy()
        wanted = {f"object{p.index}": ("stand", p) for p in poses}
        if held is not None:
            wanted["held"] = ("held", held[0], tuple(np.round(held[1].GetAsMatrix34().ravel(), 9)))
        for group in [g for g in self._groups if self._groups[g] != wanted.get(g)]:
            self.checker.RemoveAllAddedCollisionShapes(group)
            del self._groups[group]
        for group, key in wanted.items():
            if group in self._groups:
                continue
            if key[0] == "stand":
                pose = key[1]
                X_WO = pose.transform()
                for part in shape_parts(self.layout.objects[pose.index], analytic_feet=True):
                    if part.collision:
                        self.checker.AddCollisionShapeToFrame(group, self.plant.world_frame(), part.shape,
                                                              X_WO @ part.X_BG)
            else:
                index, X_HO = held
                for part in shape_parts(self.layout.objects[index], analytic_feet=True):
                    if part.collision:
                        self.checker.AddCollisionShapeToBody(group, self.hand, part.shape, X_HO @ part.X_BG)
            self._groups[group] = key

    def set_hand_padding(self, padding_m: float = PADDING_M) -> None:
        """Clearance the hand (and a held object) keeps from the environment in every check."""
        self.checker.SetPaddingOneRobotBodyAllEnvironmentPairs(self.hand.index(), padding_m)

    # --- checks --------------------------------------------------------------
    def free(self, q) -> bool:
        """Collision-free, and a held object upright within CARRY_TILT_MAX_DEG."""
        q = np.asarray(q, float)
        return self.upright(q) and bool(self.checker.CheckConfigCollisionFree(q))

    def upright(self, q) -> bool:
        if self._held_up is None:
            return True
        R_WH = self.tcp_pose(q).rotation().matrix()      # the TCP frame is the hand's, shifted
        return bool((R_WH @ self._held_up)[2] >= np.cos(np.radians(CARRY_TILT_MAX_DEG)))

    def path_free_dense(self, path, step: float = DENSE_STEP_RAD) -> bool:
        """Every segment sampled so that no joint moves more than `step` rad between samples, endpoints included,
        and a held object's tilt tested every 4 steps (it changes slowly).

        A segment longer than `step` goes to Drake's edge check, which stops at the first collision (its step is
        the L2 joint distance, so each segment gets the one that makes its samples `step` apart in the joint that
        moves most); a path already sampled that finely (a spline's dense samples) has each configuration
        checked once, instead of every one twice as the end of one edge and the start of the next."""
        path = [np.asarray(q, float) for q in path]
        if len(path) == 1:
            return self.free(path[0])
        if self._held_up is not None and not all(self.upright(q) for q in _spaced(path, 4 * step)):
            return False
        try:
            for k, (qa, qb) in enumerate(zip(path[:-1], path[1:])):
                largest = float(np.max(np.abs(qb - qa)))
                if largest <= step:         # the start is checked here once; every later qa was the last qb
                    if (k == 0 and not self.checker.CheckConfigCollisionFree(qa)) or \
                            not self.checker.CheckConfigCollisionFree(qb):
                        return False
                    continue
                self.checker.set_edge_step_size(step * float(np.linalg.norm(qb - qa)) / largest)
                if not self.checker.CheckEdgeCollisionFree(qa, qb):
                    return False
            return True
        finally:
            self.checker.set_edge_step_size(EDGE_STEP_RAD)

    # --- kinematics ------------------------------------------------------------
    def tcp_pose(self, q):
        """X_W(tcp): the hand frame moved to the centre of the finger pads."""
        from pydrake.math import RigidTransform
        context = self.checker.plant_context()
        self.plant.SetPositions(context, np.asarray(q, float))
        return self.plant.EvalBodyPoseInWorld(context, self.hand) @ RigidTransform(TCP_IN_HAND)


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
