"""Grasps per object kind: where the finger pads go, and from which side the hand comes.

Boxes are taken from above, fingers across two faces, with four hand yaws to
choose from (the lowering keeps the first whose whole descent is free).  The
shelf task's objects are taken from the side with the hand nearly level
(pitched down 8 deg: a level hand this low puts the wrist in the table):
the only way into a shelf with a board 21 cm above.  The pads reach past a
round object's widest line: pads that meet it only on the near side squeeze
it outwards, and in the simulation it crept 4-5 mm towards the fingertips
while carried (pitched down 20 deg, with the palm 15 mm off it).  The same grasp serves
the table slots (entered from above there), so an object never needs
regrasping between table and shelf.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.layout import ObjectSpec, get_layout
from scenes.shapes import widest_radius

TOP_APPROACH_M = 0.10       # pregrasp/preplace height above a top-down grasp
FRONT_APPROACH_M = 0.13     # how far in front of a shelf grasp the hand waits (hand fully outside)
SUPPORT_CLEAR_M = 0.015     # the last/first cm near a support are checked for the arm alone
RELEASE_HEIGHT_M = 0.003    # an object is let go this far above its support
FRONT_GRIP_HEIGHT_M = 0.045 # pad centre above the object's base (the hand is 6.3 cm thick)
PALM_GAP_M = 0.0086         # front grasps: room between the palm's centre and the object (its tilt takes 4.4 mm)
TCP_TO_PALM_M = 0.037       # pad centre to the palm's face (panda_hand collision mesh)
FRONT_TILT_RAD = np.deg2rad(8)    # fingers pitched down: a level hand this low puts the wrist in the table


@dataclass(frozen=True)
class Grasp:
    """The pad-centre (TCP) frame in the object frame (the object keeps it from pick to place)."""
    name: str
    X_OT: object            # RigidTransform


@dataclass(frozen=True)
class Approach:
    """How the hand comes to a cell and leaves it: along `direction_W` (towards the object) for `distance_m`.

    Vertical approaches leave straight up; horizontal ones (into a shelf) lift
    SUPPORT_CLEAR_M first and then back out the way they came.
    """
    direction_W: tuple[float, float, float]
    distance_m: float

    @property
    def vertical(self) -> bool:
        return abs(self.direction_W[2]) > 0.5


def approach_for(task: str, cell: int) -> Approach:
    """Shelf slots are entered from the front; everything else from above."""
    layout = get_layout(task)
    if layout.shelves and cell >= 4:
        return Approach((1.0, 0.0, 0.0), FRONT_APPROACH_M)
    return Approach((0.0, 0.0, -1.0), TOP_APPROACH_M)


def _R_from(z_axis, y_axis):
    from pydrake.math import RotationMatrix
    z, y = np.asarray(z_axis, float), np.asarray(y_axis, float)
    return RotationMatrix(np.column_stack([np.cross(y, z), y, z]))


def top_grasps(spec: ObjectSpec) -> list[Grasp]:
    """Hand pointing down, pads at the box's mid-height, closing along one of the box's axes."""
    from pydrake.math import RigidTransform
    h = spec.size[2]
    out = []
    for k in range(4):
        yaw = k * np.pi / 2
        R = _R_from([0, 0, -1], [np.cos(yaw), np.sin(yaw), 0])
        out.append(Grasp(f"top_yaw{k * 90}", RigidTransform(R, [0, 0, h / 2])))
    return out


def front_grasps(spec: ObjectSpec) -> list[Grasp]:
    """Hand horizontal along +x (into the shelf), closing along y; pads at FRONT_GRIP_HEIGHT_M.

    The pads stop short of the object's centre where needed so that the palm
    stays PALM_GAP_M off the object's near side (a pot's lid, which overhangs it,
    included: measured from the side, the palm came within the padding of the
    lid); the pads, 9.5 mm past their centre, still reach the widest line.
    """
    from pydrake.math import RigidTransform
    tilt = FRONT_TILT_RAD
    depth = min(0.0, TCP_TO_PALM_M * np.cos(tilt) - widest_radius(spec) - PALM_GAP_M)
    out = []
    for name, y_axis in (("front", [0, 1, 0]), ("front_flipped", [0, -1, 0])):
        R = _R_from([np.cos(tilt), 0, -np.sin(tilt)], y_axis)
        out.append(Grasp(name, RigidTransform(R, [depth, 0, FRONT_GRIP_HEIGHT_M])))
    return out


def grasps_for(task: str, index: int) -> list[Grasp]:
    spec = get_layout(task).objects[index]
    return front_grasps(spec) if task == "shelf_arrangement" else top_grasps(spec)


def closing_width_m(spec: ObjectSpec, grasp: Grasp) -> float:
    """The object's width between the pads (the width a franka_gripper Grasp goal names).

    A box's extent along the closing axis; a round object's diameter (a bowl's
    rim: at the pads' height it is a little narrower, within the goal's epsilon)."""
    if spec.kind in ("box", "book"):
        y_O = np.asarray(grasp.X_OT.rotation().matrix())[:, 1]
        return float(abs(y_O[0]) * spec.size[0] + abs(y_O[1]) * spec.size[1])
    return float(2 * spec.size[0])
