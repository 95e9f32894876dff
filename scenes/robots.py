"""The arms an export is timed for, named for and checked against: Franka's published joint limits as data.

Both arms share the Panda's kinematics (Franka publishes the same
Denavit-Hartenberg parameters for the FER and the FR3), so one Drake model
plans and simulates both; what differs is each joint's limits and the joint
names robot software uses.  libfranka checks every 1 kHz command against
these limits less LIMIT_EPS and aborts the motion when one is broken.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CONTROL_DT = 1e-3       # libfranka's control period (kDeltaT), s
LIMIT_EPS = 1e-3        # libfranka's safety epsilon (kLimitEps), taken off every limit

# Sources (looked up 2026-12; the numbers are Franka's, the tables here copy them):
#   FER_DOCS  frankaemika/docs source/control_parameters.rst, "Limits for Panda"
#   FER_LIB   frankaemika/libfranka include/franka/rate_limiting.h (0.9.x): kMaxJointJerk,
#             kMaxJointAcceleration, kMaxJointVelocity (the soft limit the docs list)
#   FR3_DOCS  frankarobotics/docs source/robot_specifications.rst and control-parameters-joint-fr3.csv
FER_DOCS = "frankaemika/docs source/control_parameters.rst (Limits for Panda)"
FER_LIB = "frankaemika/libfranka include/franka/rate_limiting.h (kMaxJoint*)"
FR3_DOCS = "frankarobotics/docs source/robot_specifications.rst, control-parameters-joint-fr3.csv"


@dataclass(frozen=True)
class Robot:
    """One arm's joint names and limits (rad, rad/s, rad/s^2, rad/s^3), each with where it comes from."""
    name: str
    description: str
    joint_names: tuple[str, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    v_max: tuple[float, ...]
    a_max: tuple[float, ...]
    j_max: tuple[float, ...]
    sources: dict
    note: str = ""

    def limits(self, kind: str) -> np.ndarray:
        """`kind` in v, a, j: the symmetric limit per joint."""
        return np.array({"v": self.v_max, "a": self.a_max, "j": self.j_max}[kind], float)


PANDA = Robot(
    name="panda",
    description="Franka Emika Panda (FER)",
    joint_names=tuple(f"panda_joint{i}" for i in range(1, 8)),
    q_min=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),      # FER_DOCS
    q_max=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),            # FER_DOCS
    v_max=(2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100),             # FER_DOCS, FER_LIB
    a_max=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),                            # FER_DOCS, FER_LIB
    j_max=(7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0),          # FER_DOCS, FER_LIB
    sources={"position": FER_DOCS, "velocity": f"{FER_DOCS}; {FER_LIB}",
             "acceleration": f"{FER_DOCS}; {FER_LIB}", "jerk": f"{FER_DOCS}; {FER_LIB}"},
)

FR3 = Robot(
    name="fr3",
    description="Franka Research 3",
    joint_names=tuple(f"fr3_joint{i}" for i in range(1, 8)),
    q_min=(-2.9007, -1.8361, -2.9007, -3.0770, -2.8763, 0.4398, -3.0508),      # FR3_DOCS
    q_max=(2.9007, 1.8361, 2.9007, -0.1169, 2.8763, 4.6216, 3.0508),           # FR3_DOCS
    v_max=(2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26),                          # FR3_DOCS
    a_max=(10.0,) * 7,                                                         # FR3_DOCS
    j_max=(5000.0,) * 7,                                                       # FR3_DOCS
    sources={"position": FR3_DOCS, "velocity": FR3_DOCS, "acceleration": FR3_DOCS, "jerk": FR3_DOCS},
    note="Franka lowers the FR3's velocity limits near the position limits (the robot reports them); "
         "these constant ones are the maxima, and our paths keep 0.05 rad from every position limit.",
)

ROBOTS = {robot.name: robot for robot in (PANDA, FR3)}
DEFAULT_ROBOT = "panda"         # the model we plan and simulate with


def get_robot(name: str) -> Robot:
    if name not in ROBOTS:
        raise KeyError(f"unknown robot {name!r} (known: {', '.join(ROBOTS)})")
    return ROBOTS[name]
