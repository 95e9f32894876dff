"""The planning model of one task: the 7-DoF Panda, the fixed scenery, and a collision checker.

Objects are free bodies of the planning plant, placed by their part of the
checker's configuration, and so is what the hand holds (each object's held
copy hangs under the hand on a free joint), so one checker serves every state
of the task and nothing is added to it per query.  `ObjectPose` lists are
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
        for finger in ("panda_leftfinger", "panda_rightfinger"):
            self.checker.SetPaddingOneRobotBodyAllEnvironmentPairs(
                self.plant.GetBodyByName(finger, self.world.panda).index(), FINGER_PADDING_M)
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
        self._held_up = None                    # the held object's up axis in the hand frame
        self._standing: dict[int, ObjectPose] | None = None
        self.set_objects([])
        # IK and the TCP's pose on the arm alone (7 positions, not the checker's objects' too).
        self.arm_plant, self.arm_hand = _arm_plant()
        self.arm_context = self.arm_plant.CreateDefaultContext()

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
            self._standing, self._held = standing, key
        self._held_up = None if held is None else held[1].rotation().matrix()[:, 2].copy()

    def full(self, q) -> np.ndarray:
        """The checker's configuration: the arm at `q`, the objects where set_objects put them."""
        x = self._q_env.copy()
        x[self._arm] = q
        return x

    def set_hand_padding(self, padding_m: float = PADDING_M) -> None:
        """Clearance the hand (and a held object) keeps from the environment in every check."""
        for body in [self.hand, *self.world.held]:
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
        R_WH = self.tcp_pose(q).rotation().matrix()      # the TCP frame is the hand's, shifted
        return bool((R_WH @ self._held_up)[2] >= np.cos(np.radians(CARRY_TILT_MAX_DEG)))

    def path_free_dense(self, path, step: float = DENSE_STEP_RAD) -> bool:
        """Every segment sampled so that no joint moves more than `step` rad between samples, endpoints included,
        and a held object's tilt tested every 4 steps (it changes slowly).

        A segment longer than `step` goes to Drake's edge check, on every core (its step is the L2 joint
        distance, so each segment gets the one that makes its samples `step` apart in the joint that moves most);
        a run of a path already sampled that finely (a spline's dense samples) is checked as one batch, each
        configuration once, instead of every one twice as the end of one edge and the start of the next."""
        from pydrake.common import Parallelism
        path = [np.asarray(q, float) for q in path]
        if len(path) == 1:
            return self.free(path[0])
        if self._held_up is not None and not all(self.upright(q) for q in _spaced(path, 4 * step)):
            return False
        everywhere = Parallelism.Max()
        batch = []                              # configurations not yet checked, in path order

        def batch_free() -> bool:
            free = all(self.checker.CheckConfigsCollisionFree(batch, everywhere)) if batch else True
            batch.clear()
            return free

        try:
            for k, (qa, qb) in enumerate(zip(path[:-1], path[1:])):
                largest = float(np.max(np.abs(qb - qa)))
                if largest <= step:             # an edge checks its start: so does a run of samples, only first
                    batch += [self.full(qa)] if k == 0 else []
                    batch.append(self.full(qb))
                    continue
                if not batch_free():
                    return False
                self.checker.set_edge_step_size(step * float(np.linalg.norm(qb - qa)) / largest)
                if not self.checker.CheckEdgeCollisionFreeParallel(self.full(qa), self.full(qb), everywhere):
                    return False
            return batch_free()
        finally:
            self.checker.set_edge_step_size(EDGE_STEP_RAD)

    # --- kinematics ------------------------------------------------------------
    def tcp_pose(self, q):
        """X_W(tcp): the hand frame moved to the centre of the finger pads."""
        self.arm_plant.SetPositions(self.arm_context, np.asarray(q, float))
        return self.arm_plant.EvalBodyPoseInWorld(self.arm_context, self.arm_hand) @ self._X_HT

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
