"""Observations: a state plus freshly drawn task-irrelevant factors, rendered to RGB.

`sample_factors` is pure: from a state, a view and a random generator it
draws everything about one image that does not change the state (object
identities, position noise, lights, colours, camera jitter, distractors,
clutter, blur).  `Renderer.render` turns a state and its factors into pixels,
so the same seed always gives the same image.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from functools import lru_cache

import numpy as np

from core import defaults
from core.errors import BadInput
from scenes.layout import CLUTTER, CLUTTER_REGION, FLOOR_Z, PERSON_REGION, SA_SHELF_DEPTH, SA_SHELF_CENTER_X, SA_UNIT_WIDTH, get_layout
from scenes.rules import get_task
from scenes.world import N_LIGHT_RIGS, PALETTE_SIZE, PARKED_Z, build_world

DEFAULT_SIZE = defaults.IMAGE_PX      # core.defaults: one place for every default
BLUR_PROBABILITY = 0.1
DISTRACTOR_PROBABILITY = 0.8

# What varies, and how much: copied into every dataset's meta.json.
FACTORS_OF_VARIATION = {
    "light_rig": f"one of {N_LIGHT_RIGS} fixed key+fill light set-ups (direction, colour, intensity)",
    "exposure": "x U(0.75, 1.25)",
    "white_balance": "per channel x U(0.9, 1.1)",
    "table_color": f"one of {PALETTE_SIZE} fixed table-top colours",
    "background_color": f"one of {PALETTE_SIZE} fixed floor-and-wall colours",
    "camera_jitter_m": "eye and target each moved up to the view's jitter (2 cm) per axis",
    "object_identity": "which object stands in which occupied cell, shuffled per image",
    "position_noise": "planar offset per object, uniform within the task's position_noise_m; yaw noise",
    "shelf_side": "shelf slots: object stands left or right in the shelf",
    "distractors": f"shelf task: each of K distractors present with p={DISTRACTOR_PROBABILITY} on a random shelf",
    "clutter": "box-manipulation side view: background objects (each present with p=0.8) and a person, moved per image",
    "blur": f"out of focus with p={BLUR_PROBABILITY}: Gaussian sigma U(1.0, 2.5) px",
}


@dataclass
class Factors:
    view: str
    rig: int
    exposure: float
    white_balance: list
    eye_offset: list
    target_offset: list
    table: int                  # palette index
    background: int             # palette index
    object_order: list          # object index standing in each occupied cell (cells ascending)
    offsets: list               # (dx, dy, yaw) per occupied cell
    shelf_side: list            # -1 / +1 per occupied cell (shelf slots only; 0 elsewhere)
    distractors: list           # per distractor: None (absent) or (x, y, z, yaw)
    clutter: list               # per clutter item: None (absent) or (x, y, yaw)
    blur_sigma: float

    def to_dict(self) -> dict:
        return asdict(self)


def _shelf_distractor_places(rng, n, cells):
    """Random non-overlapping places at the back of the shelves."""
    shelves = [c for c in cells[4:]]
    taken: list[tuple[int, float]] = []
    out = []
    for _ in range(n):
        for _attempt in range(50):
            s = int(rng.integers(len(shelves)))
            y = float(rng.uniform(-SA_UNIT_WIDTH / 2 + 0.05, SA_UNIT_WIDTH / 2 - 0.05))
            if all(s != s2 or abs(y - y2) > 0.085 for s2, y2 in taken):
                break
        taken.append((s, y))
        x = float(SA_SHELF_CENTER_X + SA_SHELF_DEPTH / 2 - 0.06 + rng.uniform(-0.01, 0.01))
        cx, cy, cz = shelves[s]
        out.append((x, float(cy + y), float(cz), float(rng.uniform(-np.pi, np.pi))))
    return out


def sample_factors(task: str, state: str, view: str, rng: np.random.Generator, distractors: int = 0) -> Factors:
    layout = get_layout(task)
    get_task(task).check_state(state)
    if view not in layout.cameras:
        raise BadInput(f"unknown view {view!r} for task {task}; views: {', '.join(layout.cameras)}")
    n_occupied = state.count("1")
    occupied = [k for k, c in enumerate(state) if c == "1"]
    order = [int(i) for i in rng.permutation(len(layout.objects))[:n_occupied]]
    noise = layout.position_noise_m
    offsets = [[float(rng.uniform(-noise, noise)), float(rng.uniform(-noise, noise)),
                float(rng.uniform(-layout.yaw_noise_rad, layout.yaw_noise_rad))] for _ in occupied]
    shelf_side = [int(rng.choice([-1, 1])) if (layout.shelves and k >= 4) else 0 for k in occupied]
    jitter = layout.cameras[view].jitter_m
    present = [bool(rng.uniform() < DISTRACTOR_PROBABILITY) for _ in range(min(distractors, len(layout.distractors)))]
    places = _shelf_distractor_places(rng, len(present), layout.cells) if present else []
    distractor_poses = [list(p) if on else None for on, p in zip(present, places)]
    distractor_poses += [None] * (len(layout.distractors) - len(distractor_poses))
    clutter = []
    if layout.cameras[view].clutter:
        for spec in CLUTTER:
            region = PERSON_REGION if spec.kind == "person" else CLUTTER_REGION
            on = spec.kind == "person" or rng.uniform() < 0.8
            x, y = rng.uniform(*region["x"]), rng.uniform(*region["y"])
            yaw = rng.uniform(-np.pi, np.pi)
            clutter.append([float(x), float(y), float(yaw)] if on else None)
    blur = float(rng.uniform(1.0, 2.5)) if rng.uniform() < BLUR_PROBABILITY else 0.0
    return Factors(
        view=view,
        rig=int(rng.integers(N_LIGHT_RIGS)),
        exposure=float(rng.uniform(0.75, 1.25)),
        white_balance=[float(v) for v in rng.uniform(0.9, 1.1, size=3)],
        eye_offset=[float(v) for v in rng.uniform(-jitter, jitter, size=3)],
        target_offset=[float(v) for v in rng.uniform(-jitter, jitter, size=3)],
        table=int(rng.integers(PALETTE_SIZE)),
        background=int(rng.integers(PALETTE_SIZE)),
        object_order=order,
        offsets=offsets,
        shelf_side=shelf_side,
        distractors=distractor_poses,
        clutter=clutter,
        blur_sigma=blur,
    )


def look_at(eye, target):
    """Camera pose X_WC for Drake's camera convention (+z forward, +x right, +y down)."""
    from pydrake.math import RigidTransform, RotationMatrix
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), eye)


def object_poses(task: str, state: str, factors: Factors) -> list:
    """(object index, RigidTransform) of every task object that stands in a cell."""
    from pydrake.math import RigidTransform, RollPitchYaw
    layout = get_layout(task)
    occupied = [k for k, c in enumerate(state) if c == "1"]
    poses = []
    for cell, obj, (dx, dy, yaw), side in zip(occupied, factors.object_order, factors.offsets, factors.shelf_side):
        x, y, z = layout.cells[cell]
        y += side * layout.slot_side_offset_m
        poses.append((obj, RigidTransform(RollPitchYaw(0, 0, yaw), [x + dx, y + dy, z])))
    return poses


@lru_cache(maxsize=None)
def _parked(i: int):
    """Out of every camera's view: outside the room, below its floor."""
    from pydrake.math import RigidTransform
    return RigidTransform([10.0 + i, 10.0, PARKED_Z])


class Renderer:
    """A task's world with a context to render observations in (one per process)."""

    def __init__(self, task: str, light_rig_count: int = N_LIGHT_RIGS):
        """`light_rig_count`: the first rigs only (each is a renderer to build: ~0.08 s)."""
        self.task = task
        self.world = build_world(task, light_rig_count=light_rig_count)
        self.context = self.world.diagram.CreateDefaultContext()
        self.plant_context = self.world.plant.GetMyMutableContextFromRoot(self.context)
        self.sg_context = self.world.scene_graph.GetMyMutableContextFromRoot(self.context)
        self._cameras: dict = {}
        self._appearance: dict = {}
        for i, body in enumerate(self.world.appearance.get("table", []) + self.world.appearance.get("background", [])):
            self.world.plant.SetFreeBodyPose(self.plant_context, body, _parked(60 + i))

    def _camera(self, rig: int, size: int, fov_y_deg: float, width: int | None = None):
        from pydrake.geometry import ClippingRange, ColorRenderCamera, RenderCameraCore
        from pydrake.math import RigidTransform
        from pydrake.systems.sensors import CameraInfo
        width = width or size
        key = (rig, size, fov_y_deg, width)
        if key not in self._cameras:
            core = RenderCameraCore(self.world.renderers[rig], CameraInfo(width, size, np.deg2rad(fov_y_deg)),
                                    ClippingRange(0.02, 12.0), RigidTransform())
            self._cameras[key] = ColorRenderCamera(core, False)
        return self._cameras[key]

    def set_scene(self, state: str, factors: Factors) -> None:
        """Put objects, distractors and clutter where `state` and `factors` say."""
        from pydrake.math import RigidTransform, RollPitchYaw
        plant, w = self.world.plant, self.world
        placed = dict(object_poses(self.task, state, factors))
        for i, body in enumerate(w.objects):
            plant.SetFreeBodyPose(self.plant_context, body, placed.get(i, _parked(i)))
        for i, body in enumerate(w.distractors):
            pose = factors.distractors[i] if i < len(factors.distractors) else None
            X = _parked(20 + i) if pose is None else RigidTransform(RollPitchYaw(0, 0, pose[3]), pose[:3])
            plant.SetFreeBodyPose(self.plant_context, body, X)
        for i, body in enumerate(w.clutter):
            item = factors.clutter[i] if i < len(factors.clutter) else None
            if item is None:
                plant.SetFreeBodyPose(self.plant_context, body, _parked(40 + i))
                continue
            x, y, yaw = item
            z = FLOOR_Z if CLUTTER[i].kind == "person" else 0.0
            plant.SetFreeBodyPose(self.plant_context, body, RigidTransform(RollPitchYaw(0, 0, yaw), [x, y, z]))
        for kind, chosen in (("table", factors.table), ("background", factors.background)):
            current = self._appearance.get(kind)
            if current != chosen:   # only two bodies move: the old colour out, the new one in
                bodies = w.appearance[kind]
                if current is not None:
                    plant.SetFreeBodyPose(self.plant_context, bodies[current], _parked(60 + current))
                plant.SetFreeBodyPose(self.plant_context, bodies[chosen], RigidTransform())
                self._appearance[kind] = chosen

    def render(self, state: str, factors: Factors, size: int = DEFAULT_SIZE, width: int | None = None) -> np.ndarray:
        """An RGB uint8 image (size x width x 3, width = size unless given) of `state` seen with `factors`.

        The vertical field of view is the view's whatever the frame's shape: a wider frame shows more at
        the sides, as a wider sensor behind the same lens would, and its centre square is the square render.
        """
        get_task(self.task).check_state(state)
        self.set_scene(state, factors)
        cam = self.world.layout.cameras[factors.view]
        X_WC = look_at(np.add(cam.eye, factors.eye_offset), np.add(cam.target, factors.target_offset))
        query = self.world.scene_graph.get_query_output_port().Eval(self.sg_context)
        image = query.RenderColorImage(self._camera(factors.rig, size, cam.fov_y_deg, width),
                                       self.world.scene_graph.world_frame_id(), X_WC)
        rgb = np.ascontiguousarray(np.asarray(image.data)[:, :, :3])
        return postprocess(rgb, factors, size)


def postprocess(rgb: np.ndarray, factors: Factors, size: int) -> np.ndarray:
    """What the camera adds: exposure, white balance, focus blur.

    No sensor noise: it made every PNG 9x larger and 3x slower to write.
    """
    import cv2
    gains = factors.exposure * np.asarray(factors.white_balance, np.float32)
    table = np.clip(np.arange(256, dtype=np.float32)[:, None] * gains[None, :], 0, 255).astype(np.uint8)
    rgb = cv2.LUT(rgb, table.reshape(1, 256, 3))     # one pass over the image for all three channels
    if factors.blur_sigma > 0:
        rgb = cv2.GaussianBlur(rgb, (0, 0), factors.blur_sigma * size / DEFAULT_SIZE)
    return rgb


def render_seeded(renderer: Renderer, state: str, view: str, seed: int, distractors: int = 0,
                  size: int = DEFAULT_SIZE, width: int | None = None,
                  rig: int | None = None) -> tuple[np.ndarray, Factors]:
    """`state` under factors drawn from `seed`; `rig`: under that light rig instead of the drawn one."""
    factors = sample_factors(renderer.task, state, view, np.random.default_rng(seed), distractors)
    if rig is not None:
        factors = replace(factors, rig=rig)
    return renderer.render(state, factors, size, width), factors
