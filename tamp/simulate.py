"""Run lowered actions in a Drake physics simulation and judge them by where the objects end up.

The Panda's joints track the timed trajectory under joint-level PD control
(gravity compensated), the fingers squeeze under their own PD law, and the
object is carried by hydroelastic contact and friction alone: no weld, no
attachment.  After each action the objects' poses are read back and turned
into a state string (`scenes.layout.state_from_positions`); an object that
toppled, fell or stands between cells makes the state invalid.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from scenes.layout import cell_of, state_from_positions
from scenes.panda import FINGER_OPEN
from tamp.scene import ObjectPose, cell_pose
from tamp.timing import Trajectory

SETTLE_S = 0.3              # simulated after each action before the verdict
# An object the planned motion keeps this far from (every body of the arm, what it carries, the moved object where
# it stands) sleeps through the action: held where it stands, out of contact with the scenery (its contact with a
# support costs most of the physics: a shelf action simulated 1.7x faster with only the moved object in the world).
# It still meets the arm and the moved object, so what strays that far (tracking lag, slip) moves it, and the
# verdict sees it.
SLEEP_MARGIN_M = 0.03
TOPPLED_DEG = 20.0          # an object leaning more than this has toppled
FELL_Z_M = -0.02            # an object this far below the table top has fallen off it
RECORD_PERIOD_S = 0.04      # meshcat replay frame period (25 frames/s)


@dataclass
class Faults:
    """Deliberate faults, for tests and benchmarks: the verdict must catch what they cause."""
    fingers_stay_open: bool = False     # the gripper ignores "close"
    open_early_s: float | None = None   # the fingers open this long after closing (a slip)
    friction: float | None = None       # contact friction override (e.g. 0.01: nothing can be held)


@dataclass
class ObjectReading:
    index: int
    xyz: tuple[float, float, float]
    yaw: float
    tilt_deg: float
    cell: int | None


@dataclass
class SimulationResult:
    state: str | None                   # None: not a valid state (toppled, fallen, between cells)
    readings: list[ObjectReading] = field(default_factory=list)
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    problems: list[str] = field(default_factory=list)

    def poses(self) -> list[ObjectPose]:
        return [ObjectPose(r.index, r.xyz, r.yaw) for r in self.readings]


class Simulation:
    """One task's simulated world, stepped through trajectories one action at a time."""

    def __init__(self, task: str, *, meshcat=None, faults: Faults | None = None):
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import DiagramBuilder
        from scenes.world import build_world
        self.task = task
        self.faults = faults or Faults()
        builder = DiagramBuilder()
        self.world = build_world(task, robot="simulated", light_rig_count=0, clutter=False, distractors=False,
                                 friction=self.faults.friction)
        builder.AddSystem(self.world.diagram)
        self._lifts = builder.AddSystem(_spatial_forces_source())     # what holds a sleeping object up
        builder.Connect(self._lifts.get_output_port(), self.world.diagram.GetInputPort("plant_applied_spatial_force"))
        self.commanded = SampledCommand(8)      # what the arm and fingers track (arm q, finger)
        builder.AddSystem(self.commanded.system)
        panda_name = self.world.plant.GetModelInstanceName(self.world.panda)
        builder.Connect(self.commanded.system.get_output_port(),
                        self.world.diagram.GetInputPort(f"plant_{panda_name}_desired_state"))
        self.visualizer = None
        if meshcat is not None:
            params = MeshcatVisualizerParams(role=Role.kIllustration, publish_period=RECORD_PERIOD_S)
            self.visualizer = MeshcatVisualizer.AddToBuilder(
                builder, self.world.diagram.GetOutputPort("scene_graph_query"), meshcat, params)
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self._fresh = self.context.Clone()      # as built: what reset() starts from
        self.plant = self.world.plant
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self._scene_graph_context = self.world.scene_graph.GetMyMutableContextFromRoot(self.context)

    # --- set-up and stepping ------------------------------------------------
    def reset(self, poses: list[ObjectPose], q_arm) -> None:
        """The arm at rest at `q_arm`, the objects at rest at `poses`, and nothing kept from what ran before: the
        plant's memory of its last step (which its next step reads) and the objects' velocities are reset with the
        rest of the state, so an action's outcome does not depend on what this simulation ran earlier."""
        self.context.SetTimeStateAndParametersFrom(self._fresh)
        q = np.concatenate([np.asarray(q_arm, float), [FINGER_OPEN, FINGER_OPEN]])
        self.plant.SetPositions(self.plant_context, self.world.panda, q)
        for pose in poses:
            self.plant.SetFreeBodyPose(self.plant_context, self.world.objects[pose.index], pose.transform())
        self.commanded.hold(np.concatenate([np.asarray(q_arm, float), [FINGER_OPEN]]))
        self.simulator.Initialize()

    def _gripper_command(self, trajectory: Trajectory) -> np.ndarray:
        g = trajectory.gripper.copy()
        if self.faults.fingers_stay_open:
            g[:] = FINGER_OPEN
        if self.faults.open_early_s is not None:
            for t_event, kind in trajectory.events:
                if kind == "close":
                    g[trajectory.t >= t_event + self.faults.open_early_s] = FINGER_OPEN
        return g

    def run(self, trajectory: Trajectory, asleep: tuple[int, ...] = ()) -> SimulationResult:
        """Track `trajectory` from the current time, settle, and read the objects back; the objects `asleep`
        (indices: ones the motion keeps SLEEP_MARGIN_M from, `sleeping_objects`) sleep meanwhile."""
        wall = time.perf_counter()
        asleep_filter = self._sleep(asleep)
        try:
            result = self._run(trajectory)
        finally:
            self._wake(asleep_filter)
        result.wall_s = time.perf_counter() - wall
        return result

    def _sleep(self, asleep):
        """Hold each of `asleep` up against gravity where it stands, at rest, out of contact with the scenery and
        with each other (not with the arm or the other objects); the collision filter to remove after (None: none
        sleeps)."""
        from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
        from pydrake.multibody.math import SpatialForce
        from pydrake.multibody.plant import ExternallyAppliedSpatialForce
        if not asleep:
            return None
        plant, context = self.plant, self.plant_context
        lifts = []
        for index in asleep:
            body = self.world.objects[index]
            plant.SetFreeBodySpatialVelocity(context, body, _zero_velocity())
            lift = ExternallyAppliedSpatialForce()
            lift.body_index = body.index()
            lift.p_BoBq_B = body.CalcCenterOfMassInBodyFrame(context)
            lift.F_Bq_W = SpatialForce(np.zeros(3), -body.get_mass(context) * plant.gravity_field().gravity_vector())
            lifts.append(lift)
        self._lifts.set_forces(self.context, lifts)
        sleeping = [g for index in asleep for g in plant.GetCollisionGeometriesForBody(self.world.objects[index])]
        awake = {g for body in [*(plant.get_body(b) for b in plant.GetBodyIndices(self.world.panda)),
                                *(o for k, o in enumerate(self.world.objects) if k not in asleep)]
                 for g in plant.GetCollisionGeometriesForBody(body)}
        inspector = self.world.scene_graph.model_inspector()
        scenery = [g for g in inspector.GetAllGeometryIds() if inspector.GetProximityProperties(g) is not None
                   and g not in awake]            # the static world, and the sleeping objects themselves
        manager = self.world.scene_graph.collision_filter_manager(self._scene_graph_context)
        return manager.ApplyTransient(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(sleeping),
                                                                                  GeometrySet(scenery)))

    def _wake(self, asleep_filter) -> None:
        if asleep_filter is None:
            return
        self.world.scene_graph.collision_filter_manager(self._scene_graph_context).RemoveDeclaration(asleep_filter)
        self._lifts.set_forces(self.context, [])

    def _run(self, trajectory: Trajectory) -> SimulationResult:
        t0 = self.context.get_time()
        g = self._gripper_command(trajectory)
        g_dot = np.gradient(g, trajectory.t) if len(g) > 1 else np.zeros_like(g)
        samples = np.vstack([trajectory.q.T, g[None, :]])
        derivatives = np.vstack([trajectory.v.T, g_dot[None, :]])
        if len(trajectory.t) < 2:      # nothing to move: hold still
            self.commanded.hold(samples[:, 0])
        else:                          # through every 1 kHz sample of the export, with its velocity
            self.commanded.follow(t0 + trajectory.t, samples, derivatives)
        self.context.SetTime(t0)       # the command changed: what was computed from the old one is stale
        when = {}           # object index -> the segment during which it first toppled or fell
        t_end = t0 + trajectory.duration + SETTLE_S
        for name, _, t_seg in [*trajectory.segments, ("settling", 0.0, np.inf)]:
            self.simulator.AdvanceTo(min(max(t0 + t_seg, self.context.get_time()), t_end))
            for reading in self.read().readings:     # between cells is expected while carried
                if _lost(reading):
                    when.setdefault(reading.index, name)
        result = self.read(when)
        result.sim_time_s = trajectory.duration + SETTLE_S
        return result

    # --- reading back --------------------------------------------------------
    def read(self, when: dict[int, str] | None = None) -> SimulationResult:
        """The objects' poses and the state they make; `when`: object index -> segment it was lost in."""
        from pydrake.math import RollPitchYaw
        when = when or {}
        readings, problems = [], []
        for i, body in enumerate(self.world.objects):
            X = self.plant.EvalBodyPoseInWorld(self.plant_context, body)
            z_axis = X.rotation().matrix()[:, 2]
            tilt = float(np.degrees(np.arccos(np.clip(z_axis[2], -1, 1))))
            xyz = tuple(float(v) for v in X.translation())
            yaw = float(RollPitchYaw(X.rotation()).yaw_angle())
            cell = cell_of(self.task, xyz) if tilt <= TOPPLED_DEG else None
            name = self.world.layout.objects[i].name
            reading = ObjectReading(i, xyz, yaw, tilt, cell)
            lost = _lost(reading)
            if lost:
                problems.append(f"{name} {lost}" + (f" during {when[i]}" if i in when else ""))
            elif cell is None:
                problems.append(f"{name} stands between cells at ({xyz[0]:.3f}, {xyz[1]:.3f}, {xyz[2]:.3f})")
            readings.append(reading)
        state = None if problems else state_from_positions(self.task, [r.xyz for r in readings])
        if state is None and not problems:
            problems.append("two objects in one cell")
        return SimulationResult(state, readings, problems=problems)

    def move_object(self, index: int, pose: ObjectPose) -> None:
        """Put object `index` at `pose`, at rest (a person moving it; not part of any plan)."""
        body = self.world.objects[index]
        self.plant.SetFreeBodyPose(self.plant_context, body, pose.transform())
        self.plant.SetFreeBodySpatialVelocity(self.plant_context, body, _zero_velocity())

    # --- replay ----------------------------------------------------------------
    def start_recording(self) -> None:
        if self.visualizer is not None:
            self.visualizer.StartRecording(False)

    def finish_recording(self) -> None:
        if self.visualizer is not None:
            self.visualizer.StopRecording()
            self.visualizer.PublishRecording()


class SampledCommand:
    """What the simulated arm and fingers track: [x; dx/dt] at the context's time, through the 1 kHz samples
    and their rates, linear between samples (at most ~1e-6 rad from a cubic through them), the ends' outside.

    A linear B-spline of the samples in a TrajectorySource, evaluated in C++: no Python call and no GIL at
    each step, built in ~8 ms an action.  It replaced a Python system doing the same (box stacking's physics
    1.31x faster without it, the others 1.00-1.04x: benchmarks/results/simulation_bspline_grip.md) and, before
    that, a cubic PiecewisePolynomial through every sample that TrajectorySource differentiated (~130 ms an
    action to build and free, 1.45-1.70x slower physics: benchmarks/results/simulation_sampled_command.md)."""

    def __init__(self, size: int):
        from pydrake.systems.primitives import TrajectorySource
        self.size = size
        self.trajectory = self._spline(np.zeros(1), np.zeros((size, 1)), np.zeros((size, 1)))
        self.system = TrajectorySource(self.trajectory, 0)

    def hold(self, x) -> None:
        self.follow(np.zeros(1), np.asarray(x, float).reshape(-1, 1), np.zeros((self.size, 1)))

    def follow(self, t, x, xdot) -> None:
        """Samples at times `t` (n,) of x and dx/dt, both (size, n).  The caller refreshes the context's time:
        Drake caches the output per time."""
        self.trajectory = self._spline(np.asarray(t, float), np.asarray(x, float), np.asarray(xdot, float))
        self.system.UpdateTrajectory(self.trajectory)

    def value(self, t: float) -> np.ndarray:
        """The commanded x at time t, (size, 1)."""
        return self.trajectory.value(t)[:self.size]

    @staticmethod
    def _spline(t, x, xdot):
        from pydrake.math import BsplineBasis
        from pydrake.trajectories import BsplineTrajectory
        points = np.vstack([x, xdot])
        if len(t) == 1:                 # held: two equal points (a B-spline of order 2 needs two)
            t, points = np.array([t[0], t[0] + 1.0]), np.repeat(points, 2, axis=1)
        knots = np.concatenate([[t[0]], t, [t[-1]]])
        return BsplineTrajectory(BsplineBasis(2, knots), [points[:, k:k + 1] for k in range(len(t))])


def _lost(reading: ObjectReading) -> str:
    """Why an object is out of play (toppled or fallen off the table), or ""."""
    if reading.tilt_deg > TOPPLED_DEG:
        return f"toppled ({reading.tilt_deg:.0f} deg)"
    if reading.xyz[2] < FELL_Z_M:
        return f"fell off the table (z = {reading.xyz[2]:.2f} m)"
    return ""


def _spatial_forces_source():
    """A system whose output, the plant's applied spatial forces, is an abstract parameter of its context (set by
    `Simulation._sleep`; none as built), so the physics reads it from the cache, not from Python, at each step."""
    from pydrake.common.cpp_param import List
    from pydrake.common.value import Value
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce_
    from pydrake.systems.framework import AbstractParameterIndex, LeafSystem

    class SpatialForces(LeafSystem):
        def __init__(self):
            super().__init__()
            none = Value[List[ExternallyAppliedSpatialForce_[float]]]([])
            self.forces = self.DeclareAbstractParameter(none)
            self.DeclareAbstractOutputPort("forces", none.Clone, self._output,
                                           prerequisites_of_calc={
                                               self.abstract_parameter_ticket(AbstractParameterIndex(self.forces))})

        def _output(self, context, output):
            output.set_value(context.get_abstract_parameter(self.forces).get_value())

        def set_forces(self, root_context, forces) -> None:
            self.GetMyMutableContextFromRoot(root_context).get_mutable_abstract_parameter(self.forces).set_value(forces)

    return SpatialForces()


def _zero_velocity():
    from pydrake.multibody.math import SpatialVelocity
    return SpatialVelocity(np.zeros(3), np.zeros(3))


def placement_error_m(task: str, reading: ObjectReading) -> float | None:
    """Planar distance from the object's centre to its cell's nominal place (None when between cells)."""
    if reading.cell is None:
        return None
    nominal = cell_pose(task, reading.cell, reading.index)
    return float(np.hypot(reading.xyz[0] - nominal.xyz[0], reading.xyz[1] - nominal.xyz[1]))
