"""Where everything stands in each task's world: plain data, no Drake.

Frames: world origin at the Panda's base, which is mounted on the table top
(z = 0); +x points away from the robot over the table, +z up.  Lengths in
metres.  The builder in `scenes.world` turns these numbers into bodies; the
renderer and (later) the planner read cell positions from here, so the
world, the camera and the robot never disagree about where a cell is.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.panda import REST_POSE


@dataclass(frozen=True)
class Camera:
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_y_deg: float = 50.0
    jitter_m: float = 0.02         # max eye/target displacement per observation
    clutter: bool = False          # this view always sees changing background clutter


@dataclass(frozen=True)
class ObjectSpec:
    """A task object or distractor, built from primitives or a generated mesh."""
    name: str
    kind: str                      # box | bowl | pot | mug | jar | can | ball | book | bottle | toy
    color: tuple[float, float, float, float]
    size: tuple[float, ...]        # kind-specific dimensions (see scenes.shapes)
    mass: float = 0.1


@dataclass(frozen=True)
class Layout:
    task: str
    cells: np.ndarray                       # (n_cells, 3): resting position of an object's base centre
    position_noise_m: float                 # planar noise of each object within its cell (uniform, +-)
    yaw_noise_rad: float
    objects: tuple[ObjectSpec, ...]
    cameras: dict[str, Camera]
    tiles: bool = False
    shelves: tuple[dict, ...] = ()          # shelving units: centre y, boards' top z
    slot_side_offset_m: float = 0.0         # shelf slots: object stands left or right by this much
    distractors: tuple[ObjectSpec, ...] = ()
    cell_size_m: float = 0.0
    rest_pose: tuple[float, ...] = REST_POSE  # where the arm waits while the camera looks
    # Physics step (s): 5 ms holds stacks and shelf objects; boxes standing on
    # tiles hold as well at 10 ms, which runs 1.7x faster (benchmarks/simulation.py).
    sim_time_step_s: float = 0.005
    # SAP's convex approximation of contact (Drake's DiscreteContactApproximation: lagged | similar | sap;
    # TAMSI cannot run the arm's implicit PD actuators)
    sim_contact_approximation: str = "lagged"
    # Hydroelastic modulus (Pa) of the objects' compliant parts (boxes whole, round objects' feet).
    sim_object_modulus_pa: float = 5e6


BOX_COLORS = ((0.85, 0.15, 0.12, 1.0), (0.15, 0.6, 0.2, 1.0), (0.15, 0.3, 0.85, 1.0), (0.95, 0.8, 0.1, 1.0))

# --- box manipulation: a 3x3 grid of tiles, k = row*3 + col ----------------------
BM_PITCH = 0.12
BM_BOX = 0.05


def _bm_cells() -> np.ndarray:
    # row 0 is nearest the robot; column 0 on the robot's right (-y).
    return np.array([[0.40 + BM_PITCH * (k // 3), BM_PITCH * (k % 3 - 1), 0.0] for k in range(9)])


# --- box stacking: 3 columns x 3 levels, k = level*3 + column ---------------------
BS_BOX = 0.055
BS_COLUMN_Y = (-0.14, 0.0, 0.14)
BS_X = 0.55


def _bs_cells() -> np.ndarray:
    return np.array([[BS_X, BS_COLUMN_Y[k % 3], BS_BOX * (k // 3)] for k in range(9)])


# --- shelf arrangement: slots 0-3 on the table, 4-7 on the shelves ----------------
SA_TABLE_X = 0.42
SA_TABLE_Y = (-0.27, -0.09, 0.09, 0.27)
SA_SHELF_X = 0.69                 # where task objects stand inside a shelf
SA_SHELF_DEPTH = 0.26
SA_SHELF_CENTER_X = 0.75
SA_UNIT_Y = (-0.21, 0.21)         # two shelving units
SA_UNIT_WIDTH = 0.38
SA_BOARD_Z = (0.12, 0.35, 0.58)   # top of the lower shelf, the upper shelf, the roof
SA_BOARD_T = 0.02


def _sa_cells() -> np.ndarray:
    table = [[SA_TABLE_X, y, 0.0] for y in SA_TABLE_Y]
    # slot 4/5: left unit lower/upper, 6/7: right unit lower/upper
    shelf = [[SA_SHELF_X, SA_UNIT_Y[u], SA_BOARD_Z[level]] for u in (0, 1) for level in (0, 1)]
    return np.array(table + shelf)


LAYOUTS: dict[str, Layout] = {
    "box_manipulation": Layout(
        task="box_manipulation",
        cells=_bm_cells(),
        cell_size_m=BM_PITCH,
        position_noise_m=0.015,
        yaw_noise_rad=np.deg2rad(10),
        objects=tuple(ObjectSpec(f"box{i}", "box", c, (BM_BOX,) * 3) for i, c in enumerate(BOX_COLORS)),
        cameras={
            "top": Camera(eye=(0.56, 0.0, 1.05), target=(0.56, 0.0, 0.0), fov_y_deg=33),
            "side": Camera(eye=(0.50, -0.80, 0.42), target=(0.52, 0.05, 0.02), fov_y_deg=45, clutter=True),
        },
        tiles=True,
        sim_time_step_s=0.01,
    ),
    "box_stacking": Layout(
        task="box_stacking",
        cells=_bs_cells(),
        cell_size_m=BS_BOX,
        position_noise_m=0.17 * BS_BOX,
        yaw_noise_rad=np.deg2rad(6),
        objects=tuple(ObjectSpec(f"box{i}", "box", c, (BS_BOX,) * 3) for i, c in enumerate(BOX_COLORS)),
        cameras={
            "front": Camera(eye=(1.35, 0.0, 0.42), target=(0.55, 0.0, 0.09), fov_y_deg=32),
            "left": Camera(eye=(1.10, 0.62, 0.42), target=(0.55, 0.0, 0.08), fov_y_deg=32),
            "right": Camera(eye=(1.10, -0.62, 0.42), target=(0.55, 0.0, 0.08), fov_y_deg=32),
        },
        # 10 ms on boxes of 1 MPa: 100 of 100 simulated transitions on validation seeds 1 and 2, placement error
        # median 2.2 mm both, real-time factor 1.16-1.27x that of 7.5 ms at 5 MPa (which had been ~1.5x that of
        # 5 ms).  At 5 MPa, 10 ms made stacks wobble at rest and topple (86 %); the softer contact holds them.
        # The shelf at 7.5 ms lost 3 of 50, and at 1 MPa placed 2 mm worse (kept at 5 ms, 5 MPa).
        sim_time_step_s=0.01,
        sim_object_modulus_pa=1e6,
    ),
    "shelf_arrangement": Layout(
        task="shelf_arrangement",
        cells=_sa_cells(),
        cell_size_m=0.18,
        position_noise_m=0.01,
        yaw_noise_rad=np.deg2rad(15),
        objects=(
            # Sized for the Panda hand (8 cm opening) reaching into a shelf: each has a band
            # 3.6-5.4 cm above its base, at most 6.7 cm wide, for a horizontal grasp.
            ObjectSpec("bowl", "bowl", (0.9, 0.9, 0.85, 1.0), (0.035, 0.06)),       # rim radius, height
            ObjectSpec("pot", "pot", (0.25, 0.25, 0.28, 1.0), (0.03, 0.08)),        # radius, height
            ObjectSpec("mug", "mug", (0.8, 0.2, 0.15, 1.0), (0.032, 0.085)),        # radius, height
            ObjectSpec("jar", "jar", (0.55, 0.75, 0.85, 1.0), (0.028, 0.1)),        # radius, height
        ),
        cameras={"front": Camera(eye=(-0.05, -0.6, 0.88), target=(0.62, 0.0, 0.22), fov_y_deg=52)},
        shelves=tuple({"y": y} for y in SA_UNIT_Y),
        slot_side_offset_m=0.06,   # leaves the hand (20.5 cm across) clear of the shelf's side walls
        rest_pose=(1.35, -0.5, 0.0, -2.5, 0.0, 2.0, 0.785),   # swung aside, clear of the camera's view
        distractors=(
            ObjectSpec("can", "can", (0.1, 0.55, 0.75, 1.0), (0.028, 0.1)),
            ObjectSpec("ball", "ball", (0.95, 0.45, 0.1, 1.0), (0.035,)),
            ObjectSpec("book", "book", (0.45, 0.1, 0.5, 1.0), (0.12, 0.03, 0.16)),
            ObjectSpec("bottle", "bottle", (0.2, 0.7, 0.35, 1.0), (0.025, 0.16)),
            ObjectSpec("toy", "toy", (0.95, 0.3, 0.6, 1.0), (0.03, 0.05)),
        ),
    ),
}

# Background clutter for views with `clutter=True`: simple things on the far
# side of the table plus a "person" behind it, moved and recoloured per image.
CLUTTER = (
    ObjectSpec("hat", "can", (0.2, 0.2, 0.2, 1.0), (0.07, 0.05)),
    ObjectSpec("coffee_mug", "mug", (0.9, 0.9, 0.9, 1.0), (0.035, 0.09)),
    ObjectSpec("mask", "book", (0.3, 0.6, 0.9, 1.0), (0.12, 0.02, 0.08)),
    ObjectSpec("bottle", "bottle", (0.3, 0.6, 0.3, 1.0), (0.03, 0.2)),
    ObjectSpec("ball", "ball", (0.9, 0.2, 0.2, 1.0), (0.05,)),
    ObjectSpec("person", "person", (0.3, 0.35, 0.5, 1.0), (0.2, 1.6)),
)
CLUTTER_REGION = {"x": (0.05, 1.0), "y": (0.48, 0.72)}    # on the table, behind the tiles (side view)
PERSON_REGION = {"x": (-0.3, 1.3), "y": (1.1, 1.6)}

TABLE = {"x": (-0.25, 1.05), "y": (-0.55, 0.8), "thickness": 0.04}
FLOOR_Z = -0.75
ROOM = {"x": (-1.8, 2.8), "y": (-2.2, 2.2), "height": 3.5}   # floor and walls around the table


def get_layout(task: str) -> Layout:
    return LAYOUTS[task]


def cell_of(task: str, position, tolerance_m: float | None = None) -> int | None:
    """The cell an object standing at `position` (its base centre) occupies, or None if between cells.

    Tolerance: the planar noise, plus the left/right offset inside shelf slots,
    plus 1 cm; the height must match the cell's resting height within 2 cm.
    """
    layout = LAYOUTS[task]
    tol = tolerance_m if tolerance_m is not None else layout.position_noise_m * 1.5 + 0.01
    p = np.asarray(position, float)
    for k, c in enumerate(layout.cells):
        dy = abs(p[1] - c[1])
        if layout.shelves and k >= 4:
            dy = abs(dy - layout.slot_side_offset_m)
        if abs(p[0] - c[0]) <= tol and dy <= tol and abs(p[2] - c[2]) <= 0.02:
            return k
    return None


def state_from_positions(task: str, positions) -> str | None:
    """The state string for objects at `positions`, or None when one is between cells or two share one."""
    cells = [cell_of(task, p) for p in positions]
    if any(c is None for c in cells) or len(set(cells)) != len(cells):
        return None
    n = len(LAYOUTS[task].cells)
    return "".join("1" if k in cells else "0" for k in range(n))


def check_distractors(task: str, n) -> None:
    """Distractors stand on the shelf only, at most one of each kind."""
    from core import checks
    from core.errors import BadInput
    if task != "shelf_arrangement" and n != 0:
        raise BadInput(f"distractors apply to shelf_arrangement only, not {task}", "distractors")
    kinds = len(get_layout("shelf_arrangement").distractors)
    checks.whole_between(n, 0, kinds, "distractors", f"number of distractors (the shelf has {kinds} kinds)")
