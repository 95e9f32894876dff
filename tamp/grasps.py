"""Grasps per object kind: where the finger pads go, and from which side the hand comes.

Boxes are taken from above, fingers across two faces, with four hand yaws to
choose from (the lowering keeps the first whose whole descent is free).  The
shelf task's objects are taken from the front with the hand horizontal: the
only way into a shelf with a board 21 cm above, and the same grasp serves
the table slots, so an object never needs regrasping between table and shelf.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.layout import ObjectSpec, get_layout

TOP_APPROACH_M = 0.10       # pregrasp/preplace height above a top-down grasp
FRONT_APPROACH_M = 0.13     # how far in front of a shelf grasp the hand waits (hand fully outside)
FRONT_LIFT_M = 0.015        # lift inside the shelf before retreating
SUPPORT_CLEAR_M = 0.015     # the last/first cm near a support are checked for the arm alone
RELEASE_HEIGHT_M = 0.003    # an object is let go this far above its support
FRONT_GRIP_HEIGHT_M = 0.045 # pad centre above the object's base (the hand is 6.3 cm thick)
PALM_GAP_M = 0.015          # front grasps: room between the palm's centre and the object (its tilt takes ~1 cm)
TCP_TO_PALM_M = 0.037       # pad centre to the palm's face (panda_hand collision mesh)
FRONT_TILT_RAD = np.deg2rad(20)   # fingers pitched down: a level hand this low puts the wrist in the table


@dataclass(frozen=True)
class Grasp:
    """The pad-centre (TCP) frame in the object frame, and how the hand approaches.

    `approach_W`: unit vector from the pregrasp towards the grasp, in world axes
    (the same at pick and place, since the object keeps its yaw up to the grasp's).
    """
    name: str
    X_OT: object            # RigidTransform
    approach_W: tuple[float, float, float]
    approach_m: float
    lift_m: float           # straight lift after closing, before the approach is retraced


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
        out.append(Grasp(f"top_yaw{k * 90}", RigidTransform(R, [0, 0, h / 2]), (0.0, 0.0, -1.0),
                         TOP_APPROACH_M, TOP_APPROACH_M))
    return out


def front_grasps(spec: ObjectSpec) -> list[Grasp]:
    """Hand horizontal along +x (into the shelf), closing along y; pads at FRONT_GRIP_HEIGHT_M.

    The pads stop short of the object's centre where needed so that the palm
    stays PALM_GAP_M off the object's near side.
    """
    from pydrake.math import RigidTransform
    tilt = FRONT_TILT_RAD
    # size[0]: the radius (rim for the bowl)
    depth = min(0.0, TCP_TO_PALM_M * np.cos(tilt) - spec.size[0] - PALM_GAP_M)
    out = []
    for name, y_axis in (("front", [0, 1, 0]), ("front_flipped", [0, -1, 0])):
        R = _R_from([np.cos(tilt), 0, -np.sin(tilt)], y_axis)
        out.append(Grasp(name, RigidTransform(R, [depth, 0, FRONT_GRIP_HEIGHT_M]), (1.0, 0.0, 0.0),
                         FRONT_APPROACH_M, FRONT_LIFT_M))
    return out


def grasps_for(task: str, index: int) -> list[Grasp]:
    spec = get_layout(task).objects[index]
    return front_grasps(spec) if task == "shelf_arrangement" else top_grasps(spec)
