"""The one builder of each task's Drake world: Panda, table, cells, objects, lights.

`build_world(task)` returns a `World` with the diagram, the plant and scene
graph, and handles to what observations change: the task objects' and
distractors' free bodies, the background clutter, the geometries whose
colour varies, and one renderer per light rig.  Rendering, planning and
simulation all start from this builder so that they agree about the world.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass, field

import numpy as np

from scenes.layout import (CLUTTER, FLOOR_Z, SA_BOARD_T, SA_BOARD_Z, SA_SHELF_CENTER_X, SA_SHELF_DEPTH,
                           SA_UNIT_WIDTH, TABLE, ROOM, Layout, ObjectSpec, get_layout)
from core.defaults import GRASP_FORCE_N
from core.files import atomic_write
from scenes.panda import (ARM_JOINTS, FINGER_JOINTS, FINGER_OPEN, cache_root, disabled_collision_pairs, panda_urdf,
                          panda_urdf_fingers_open)
from scenes.shapes import merged_visual, shape_parts

N_LIGHT_RIGS = 4   # each rig is a renderer, and every renderer costs ~2 ms of pose updates a frame
PALETTE_SIZE = 8    # each parked colour still costs the renderer ~0.08 ms a frame
PARKED_Z = -5.0     # where absent distractors and clutter wait, out of every camera's view


def light_rigs(n: int = N_LIGHT_RIGS) -> list[dict]:
    """Fixed lighting set-ups (key light + fill), the same in every process.

    Drake fixes a renderer's lights when it is made, so each rig is its own
    renderer; per image we pick a rig and vary exposure and white balance.
    """
    rng = np.random.default_rng(20221023)
    rigs = []
    for _ in range(n):
        az = rng.uniform(0, 2 * np.pi)
        el = rng.uniform(np.deg2rad(35), np.deg2rad(80))
        direction = [-np.cos(el) * np.cos(az), -np.cos(el) * np.sin(az), -np.sin(el)]
        warmth = rng.uniform(-1, 1)   # <0 cool daylight, >0 warm bulb
        color = [1.0, 1.0 - 0.12 * max(warmth, 0) + 0.03 * min(warmth, 0), 1.0 - 0.25 * max(warmth, 0) - 0.1 * min(warmth, 0)]
        rigs.append({"direction": [float(v) for v in direction], "color": [float(v) for v in np.clip(color, 0, 1)],
                     "intensity": float(rng.uniform(0.7, 1.2)), "fill": float(rng.uniform(0.25, 0.5))})
    return rigs


@dataclass
class World:
    task: str
    layout: Layout
    diagram: object
    plant: object
    scene_graph: object
    panda: object                                   # ModelInstanceIndex
    held: list                                      # planning only: each object's held copy under the hand
    objects: list = field(default_factory=list)     # bodies of the task objects, layout order
    distractors: list = field(default_factory=list)
    clutter: list = field(default_factory=list)
    appearance: dict = field(default_factory=dict)  # "table"/"background" -> bodies, one per palette colour
    renderers: list = field(default_factory=list)   # renderer names, one per light rig


# Contact in the physics simulation: compliant objects and finger pads against
# rigid scenery (hydroelastic); mu = 1 as for rubber pads on card or ceramic.
FRICTION = 1.0
PAD_MODULUS_PA = 1e6
# Pressure-field mesh sizes: the small finger pads need fine tetrahedra; an
# object's at 1 cm cut the cost of its contacts (shelf task: idle real-time
# factor 1.5 -> 2.6, one action 1.5x faster) and hold as well (50/50).  2 cm
# cut it again but let held objects turn in the pads (mean slip 1.1 -> 2.0 deg,
# at 1.5 cm one turned 177 deg); round objects stand on coarse feet instead
# (scenes/shapes.py).
PAD_RESOLUTION_M = 0.005
OBJECT_RESOLUTION_M = 0.01


def contact_properties(kind: str, sim_friction: float | None, modulus_pa: float | None = None):
    """Collision properties of `kind` ("compliant", "pad", "rigid") for the simulation
    (`sim_friction` given; a compliant object's `modulus_pa`, its layout's), or plain friction for the other
    worlds (None)."""
    from pydrake.geometry import (AddCompliantHydroelasticProperties, AddContactMaterial,
                                  AddRigidHydroelasticProperties, ProximityProperties)
    from pydrake.multibody.plant import CoulombFriction
    if sim_friction is None:
        return CoulombFriction(FRICTION, FRICTION)
    friction = CoulombFriction(sim_friction, sim_friction)
    props = ProximityProperties()
    AddContactMaterial(dissipation=5.0, friction=friction, properties=props)
    if kind == "rigid":
        AddRigidHydroelasticProperties(resolution_hint=0.01, properties=props)
    else:
        pad = kind == "pad"
        if not pad and modulus_pa is None:
            raise ValueError("a compliant object needs its layout's modulus (sim_object_modulus_pa)")
        AddCompliantHydroelasticProperties(resolution_hint=PAD_RESOLUTION_M if pad else OBJECT_RESOLUTION_M,
                                           properties=props,
                                           hydroelastic_modulus=PAD_MODULUS_PA if pad else modulus_pa)
    return props


def _object_body(plant, instance, spec: ObjectSpec, prefix: str = ""):
    from pydrake.multibody.tree import SpatialInertia, UnitInertia
    # A solid cylinder-ish inertia is close enough for every kind at this scale.
    r = max(spec.size[0], 0.02)
    h = spec.size[-1] if len(spec.size) > 1 else 2 * r
    return plant.AddRigidBody(prefix + spec.name, instance, SpatialInertia(
        spec.mass, [0, 0, h / 2], UnitInertia.SolidCylinder(r, h, [0, 0, 1]).ShiftFromCenterOfMass([0, 0, -h / 2])))


def _add_planning_object(plant, instance, spec: ObjectSpec, prefix: str = ""):
    """A free body with the planner's collision primitives (analytic feet) and nothing to draw: the checker
    then moves an object by its position in q instead of adding its shapes anew (milliseconds each)."""
    body = _object_body(plant, instance, spec, prefix)
    for n, part in enumerate(shape_parts(spec, analytic_feet=True)):
        if part.collision:
            plant.RegisterCollisionGeometry(body, part.X_BG, part.shape, f"{prefix}{spec.name}_c{n}",
                                            contact_properties("compliant", None))
    return body


# A held copy not in use hangs this far from the hand (in the hand's frame), past every piece of scenery.
HELD_AWAY_M = 100.0


def _add_held_copy(plant, instance, spec: ObjectSpec, hand):
    """The planner's copy of an object as the hand carries it: a body on a free joint under the hand, placed by
    the grasp (its position in q), so that carrying an object adds no shapes to the checker."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import QuaternionFloatingJoint
    body = _add_planning_object(plant, instance, spec, "held_")
    joint = plant.AddJoint(QuaternionFloatingJoint(f"held_{spec.name}", hand.body_frame(), body.body_frame()))
    joint.SetDefaultPose(RigidTransform([0.0, 0.0, HELD_AWAY_M]))
    return body


def _add_free_object(plant, instance, spec: ObjectSpec, collision: bool, prefix: str = "",
                     sim_friction: float | None = None, modulus_pa: float | None = None):
    from pydrake.geometry import Mesh
    from pydrake.math import RigidTransform
    body = _object_body(plant, instance, spec, prefix)
    merged = merged_visual(spec)
    if merged is not None:
        plant.RegisterVisualGeometry(body, RigidTransform(), Mesh(str(merged)), f"{spec.name}_v", spec.color)
    parts = shape_parts(spec)
    footed = any(part.foot for part in parts)
    for n, part in enumerate(parts):
        if part.rgba is not None and merged is None:
            plant.RegisterVisualGeometry(body, part.X_BG, part.shape, f"{spec.name}_v{n}", part.rgba)
        if collision and part.collision:
            # An object with a foot (the round ones) stands on it, compliant, and is rigid above it: the compliant
            # pads then meet a rigid body, cheaper in every held step than compliant-compliant.  Boxes stay
            # compliant throughout: under a rigid box a thin compliant foot made stacks bounce at 7.5 ms.
            kind = "rigid" if footed and not part.foot else "compliant"
            plant.RegisterCollisionGeometry(body, part.X_BG, part.shape, f"{spec.name}_c{n}",
                                            contact_properties(kind, sim_friction, modulus_pa))
    return body


def _slabs_mesh(name: str, slabs: list[tuple[tuple, tuple]]) -> str:
    """Boxes (size, centre) merged into one cached OBJ: one draw call instead of many.

    Software rendering pays ~0.5 ms per visible geometry, so static scenery is
    drawn as one mesh (its collision boxes stay separate).
    """
    import hashlib
    key = hashlib.sha1(repr([(tuple(map(float, e)), tuple(map(float, c))) for e, c in slabs]).encode()).hexdigest()[:10]
    out = cache_root() / "shapes-v1" / f"{name}_{key}.obj"
    if not out.exists():
        import trimesh
        mesh = trimesh.util.concatenate([trimesh.creation.box(extents=e).apply_translation(c) for e, c in slabs])
        mesh.unmerge_vertices()     # flat shading: every face keeps its own normal
        atomic_write(out, mesh.export(file_type="obj", include_normals=True).encode())
    return str(out)


def _add_static_boxes(plant, name: str, slabs, rgba, collision: bool = True, sim_friction: float | None = None) -> None:
    from pydrake.geometry import Box, Mesh
    from pydrake.math import RigidTransform
    plant.RegisterVisualGeometry(plant.world_body(), RigidTransform(), Mesh(_slabs_mesh(name, slabs)), name, list(rgba))
    if collision:
        for i, (size, centre) in enumerate(slabs):
            plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(list(centre)), Box(*size),
                                            f"{name}{i}", contact_properties("rigid", sim_friction))


def _room_mesh() -> str:
    """Floor and four walls as one mesh, so that one body gives the room its colour."""
    (x0, x1), (y0, y1), h, t = ROOM["x"], ROOM["y"], ROOM["height"], 0.02
    cx, cy, cz = (x0 + x1) / 2, (y0 + y1) / 2, FLOOR_Z + h / 2
    # The floor has a hole under the table: every camera looks down on the
    # table, and hidden surfaces still cost software rendering ~1 ms each.
    (tx0, tx1), (ty0, ty1) = TABLE["x"], TABLE["y"]
    fz = FLOOR_Z - t / 2
    return _slabs_mesh("room", [
        ((tx0 - x0, y1 - y0, t), ((x0 + tx0) / 2, cy, fz)), ((x1 - tx1, y1 - y0, t), ((tx1 + x1) / 2, cy, fz)),
        ((tx1 - tx0, ty0 - y0, t), ((tx0 + tx1) / 2, (y0 + ty0) / 2, fz)),
        ((tx1 - tx0, y1 - ty1, t), ((tx0 + tx1) / 2, (ty1 + y1) / 2, fz)),
        ((x1 - x0, t, h), (cx, y0, cz)), ((x1 - x0, t, h), (cx, y1, cz)),
        ((t, y1 - y0, h), (x0, cy, cz)), ((t, y1 - y0, h), (x1, cy, cz))])


def palette(kind: str, n: int = PALETTE_SIZE) -> list[tuple[float, float, float]]:
    """Fixed colours for the table top or the room, the same in every process."""
    rng = np.random.default_rng({"table": 7, "background": 11}[kind])
    lo, hi, s_hi = {"table": (0.35, 0.9, 0.6), "background": (0.25, 0.95, 0.8)}[kind]
    return [colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.05, s_hi), rng.uniform(lo, hi)) for _ in range(n)]


def _add_room(plant, variants: bool, sim_friction: float | None = None, with_room: bool = True) -> dict:
    """Table top (collision always) and its look; with `variants`, one free body per palette colour.

    Changing a geometry's perception colour costs ~4 ms (Drake re-registers it
    with every renderer); moving a pre-coloured body costs microseconds.
    """
    from pydrake.geometry import Box, Mesh
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import SpatialInertia
    (x0, x1), (y0, y1), t = TABLE["x"], TABLE["y"], TABLE["thickness"]
    top, X_top = Box(x1 - x0, y1 - y0, t), RigidTransform([(x0 + x1) / 2, (y0 + y1) / 2, -t / 2])
    plant.RegisterCollisionGeometry(plant.world_body(), X_top, top, "table_top",
                                    contact_properties("rigid", sim_friction))
    if not variants:
        plant.RegisterVisualGeometry(plant.world_body(), X_top, top, "table_top", [0.6, 0.45, 0.3, 1])
        if with_room:
            plant.RegisterVisualGeometry(plant.world_body(), RigidTransform(), Mesh(_room_mesh()), "room",
                                         [0.7, 0.7, 0.72, 1])
        return {}
    bodies = {"table": [], "background": []}
    inst = plant.AddModelInstance("appearance")
    for kind, shape, X in (("table", top, X_top), ("background", Mesh(_room_mesh()), RigidTransform())):
        for i, rgb in enumerate(palette(kind)):
            body = plant.AddRigidBody(f"{kind}{i}", inst, SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
            plant.RegisterVisualGeometry(body, X, shape, f"{kind}{i}", [*rgb, 1.0])
            bodies[kind].append(body)
    return bodies


def _add_tiles(plant, layout: Layout):
    side = layout.cell_size_m - 0.01
    _add_static_boxes(plant, "tiles", [((side, side, 0.003), (x, y, 0.0012)) for x, y, _ in layout.cells],
                      (0.82, 0.82, 0.8, 1), collision=False)


def _add_shelves(plant, layout: Layout, sim_friction: float | None = None):
    d, w, t = SA_SHELF_DEPTH, SA_UNIT_WIDTH, SA_BOARD_T
    top, x = SA_BOARD_Z[-1], SA_SHELF_CENTER_X
    slabs = []
    for unit in layout.shelves:
        y = unit["y"]
        slabs += [((d, w, t), (x, y, z - t / 2)) for z in SA_BOARD_Z]                  # boards
        slabs += [((d, t, top), (x, y + dy, top / 2)) for dy in (-w / 2, w / 2)]       # sides
        slabs.append(((t, w, top), (x + d / 2, y, top / 2)))                            # back
    _add_static_boxes(plant, "shelves", slabs, (0.55, 0.38, 0.22, 1), sim_friction=sim_friction)


def _apply_srdf_filters(plant, scene_graph, panda):
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
    manager = scene_graph.collision_filter_manager()
    for a, b in disabled_collision_pairs():
        if not (plant.HasBodyNamed(a, panda) and plant.HasBodyNamed(b, panda)):
            continue
        ga = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(a, panda))
        gb = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(b, panda))
        if ga and gb:
            manager.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(ga), GeometrySet(gb)))


# Joint-level PD gains of the simulated Panda (arm gravity is compensated ideally).
ARM_KP = (800.0, 800.0, 800.0, 800.0, 300.0, 200.0, 100.0)
ARM_KD = (80.0, 80.0, 80.0, 80.0, 25.0, 15.0, 8.0)
ARM_EFFORT = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)   # N m, the Panda's torque limits
# The fingers squeeze with GRASP_FORCE_N whatever the object's width, as a franka_gripper Grasp goal does: the PD
# saturates at its effort limit for every object wider than 27 mm (tests/test_tamp.py checks each grasp). At kp 1500 it
# was a spring (~34 N on the bowl, less on narrower objects): a bowl carried out of a shelf turned 11 deg in the pads
# and toppled when set down (one transition of 50, seed 0, with the B-spline command); squeezed at 40 N it turned 8 deg
# and stood.
FINGER_KP, FINGER_KD, FINGER_EFFORT = 3000.0, 10.0, GRASP_FORCE_N
ROBOT_MODES = ("free", "planning", "simulated")


def _add_actuators(plant, panda) -> None:
    from pydrake.multibody.tree import PdControllerGains
    for name, kp, kd, effort in zip(ARM_JOINTS, ARM_KP, ARM_KD, ARM_EFFORT):
        actuator = plant.AddJointActuator(name, plant.GetJointByName(name, panda), effort)
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))
    # The second finger follows the first through the URDF's mimic (a SAP coupler constraint).
    actuator = plant.AddJointActuator(FINGER_JOINTS[0], plant.GetJointByName(FINGER_JOINTS[0], panda), FINGER_EFFORT)
    actuator.set_controller_gains(PdControllerGains(p=FINGER_KP, d=FINGER_KD))


def _make_pads_compliant(plant, scene_graph, panda, sim_friction: float) -> None:
    """The rubber tips of the fingers (the URDF's lowest finger boxes) become soft hydroelastic pads."""
    from pydrake.geometry import Box, RoleAssign
    inspector = scene_graph.model_inspector()
    for link in ("panda_leftfinger", "panda_rightfinger"):
        geometries = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(link, panda))
        boxes = [g for g in geometries if isinstance(inspector.GetShape(g), Box)]
        tip = max(boxes, key=lambda g: inspector.GetPoseInFrame(g).translation()[2])
        scene_graph.AssignRole(plant.get_source_id(), tip, contact_properties("pad", sim_friction), RoleAssign.kReplace)


def build_world(task: str, *, time_step: float = 0.0, light_rig_count: int = N_LIGHT_RIGS,
                clutter: bool = True, distractors: bool = True, robot: str = "free",
                objects: bool = True, friction: float | None = None) -> World:
    """Build the task's diagram (a pydrake RobotDiagram).

    `robot`: "free" — the Panda with jointed fingers, no actuators (rendering);
    "planning" — fingers welded open, 7 DoF (IK, collision checking); its
    objects are free bodies with the planner's collision primitives only,
    and each has a held copy on a free joint under the hand (`World.held`);
    "simulated" — PD-actuated joints and fingers, hydroelastic contact on
    objects and finger pads, a discrete plant (SAP, `time_step` defaults to
    the layout's `sim_time_step_s`); its input port `plant_<panda instance>_desired_state` takes [q; v]
    of the 8 actuated joints; `friction` overrides mu there (fault injection).
    `light_rig_count=0` builds no renderer.
    """
    from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams, LightParameter, Rgba
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import ContactModel, DiscreteContactApproximation
    from pydrake.planning import RobotDiagramBuilder

    if robot not in ROBOT_MODES:
        raise ValueError(f"robot must be one of {ROBOT_MODES}, not {robot!r}")
    simulated = robot == "simulated"
    sim_friction = (FRICTION if friction is None else friction) if simulated else None
    layout = get_layout(task)
    if simulated and time_step <= 0:
        time_step = layout.sim_time_step_s
    robot_builder = RobotDiagramBuilder(time_step)
    plant, scene_graph = robot_builder.plant(), robot_builder.scene_graph()
    if simulated:
        approximation = {"lagged": DiscreteContactApproximation.kLagged, "similar": DiscreteContactApproximation.kSimilar,
                         "sap": DiscreteContactApproximation.kSap}
        plant.set_discrete_contact_approximation(approximation[layout.sim_contact_approximation])
        plant.set_contact_model(ContactModel.kHydroelasticWithFallback)
    urdf = panda_urdf_fingers_open() if robot == "planning" else panda_urdf()
    panda = Parser(plant, "panda").AddModels(str(urdf))[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", panda), RigidTransform())
    if simulated:
        _add_actuators(plant, panda)
        _make_pads_compliant(plant, scene_graph, panda, sim_friction)

    # The room's walls are for camera images; a 3D replay looks at the robot from outside them.
    appearance = _add_room(plant, variants=light_rig_count > 0, sim_friction=sim_friction, with_room=robot == "free")
    if layout.tiles:
        _add_tiles(plant, layout)
    if layout.shelves:
        _add_shelves(plant, layout, sim_friction=sim_friction)
    object_bodies = []
    if objects:
        objects_instance = plant.AddModelInstance("objects")
        object_bodies = [_add_planning_object(plant, objects_instance, spec) if robot == "planning" else
                         _add_free_object(plant, objects_instance, spec, True, sim_friction=sim_friction,
                                          modulus_pa=layout.sim_object_modulus_pa)
                         for spec in layout.objects]
    held_bodies = []
    if robot == "planning":
        hand = plant.GetBodyByName("panda_hand", panda)
        held_instance = plant.AddModelInstance("held")
        held_bodies = [_add_held_copy(plant, held_instance, spec, hand) for spec in layout.objects]
    distractor_bodies = []
    if distractors and layout.distractors:
        inst = plant.AddModelInstance("distractors")
        distractor_bodies = [_add_free_object(plant, inst, spec, True, "distractor_", sim_friction,
                                              layout.sim_object_modulus_pa)
                             for spec in layout.distractors]
    clutter_bodies = []
    if clutter and any(c.clutter for c in layout.cameras.values()):
        inst = plant.AddModelInstance("clutter")
        clutter_bodies = [_add_free_object(plant, inst, spec, False, "clutter_") for spec in CLUTTER]
    if simulated:
        plant.set_gravity_enabled(panda, False)     # ideal gravity compensation, as on the real arm
    plant.Finalize()
    _apply_srdf_filters(plant, scene_graph, panda)

    renderers = []
    for r, rig in enumerate(light_rigs(light_rig_count)):
        params = RenderEngineVtkParams()
        params.default_clear_color = [0.6, 0.6, 0.6]
        params.lights = [
            LightParameter(type="directional", frame="world", direction=rig["direction"],
                           color=Rgba(*rig["color"], 1.0), intensity=rig["intensity"]),
            LightParameter(type="directional", frame="camera", direction=[0, 0, 1], intensity=rig["fill"]),
        ]
        name = f"rig{r}"
        scene_graph.AddRenderer(name, MakeRenderEngineVtk(params))
        renderers.append(name)

    q0 = np.zeros(plant.num_positions(panda))
    q0[:7] = layout.rest_pose
    q0[7:] = FINGER_OPEN
    plant.SetDefaultPositions(panda, q0)
    diagram = robot_builder.Build()
    return World(task, layout, diagram, plant, scene_graph, panda, held_bodies, object_bodies, distractor_bodies,
                 clutter_bodies, appearance, renderers)
