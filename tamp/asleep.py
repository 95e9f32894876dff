"""Which standing objects an action's motion cannot touch, so that they may sleep through its simulation.

An object standing at rest, untouched, stays where it stands: the simulation holds such objects still instead
of simulating their contact with their supports (`tamp.simulate.Simulation.run`), which cost the shelf's physics
most of its time.  "Untouched" is judged on the planned motion with a margin for what the simulated one does
otherwise (tracking lag, an object turning in the pads): every bounding box of the arm, and of the moved object
while it is carried, keeps the margin from a sphere around the object at every 5 ms of the trajectory, as does
the moved object where it stands before and after, and every object that stays awake (a sleeper would not hold
up a box stacked on it: it is held up against its own weight only).
"""
from __future__ import annotations

import numpy as np

from tamp.grasps import grasps_for
from tamp.scene import TCP_IN_HAND, ObjectPose, PlanningScene

SAMPLE_STEP = 5             # trajectory samples (1 kHz) between two configurations tested


def sleeping_objects(scene: PlanningScene, motion, poses: list[ObjectPose], margin_m: float) -> tuple[int, ...]:
    """The indices of the objects of `poses`, other than the one `motion` (tamp.lower.ActionMotion) moves, that
    its trajectory keeps more than `margin_m` from; () when it moves none."""
    from pydrake.math import RigidTransform
    trajectory = motion.trajectory
    if not motion.ok or trajectory is None:
        return ()
    resting = [p for p in poses if p.index != motion.object_index]
    if not resting:
        return ()
    spheres = [scene.object_sphere(p) for p in resting]
    centres, radii = np.array([c for c, _ in spheres]), np.array([r for _, r in spheres])
    times = {name: (begin, end) for name, begin, end in trajectory.segments}
    carried = (trajectory.t >= times["close"][1]) & (trajectory.t <= times["open"][0])
    grasp = next(g for g in grasps_for(scene.task, motion.object_index) if g.name == motion.grasp)
    held = (motion.object_index, RigidTransform(TCP_IN_HAND) @ grasp.X_OT.inverse())
    clearance = np.full(len(resting), np.inf)
    for holding in (False, True):
        qs = trajectory.q[::SAMPLE_STEP][carried[::SAMPLE_STEP] == holding]
        if len(qs):
            clearance = np.minimum(clearance, scene.box_clearances(qs, centres, held if holding else None).min(axis=0))
    moved = next(p for p in poses if p.index == motion.object_index)
    awake_spheres = [scene.object_sphere(pose) for pose in (moved, motion.place_pose)]    # before and after
    asleep = clearance - radii > margin_m
    while True:     # what stands on, or against, an object that stays awake keeps it awake (a stack's boxes)
        near = np.zeros(len(resting), bool)
        for centre, radius in awake_spheres + [spheres[k] for k in np.flatnonzero(~asleep)]:
            near |= np.linalg.norm(centres - centre, axis=1) - radius - radii <= margin_m
        if not np.any(near & asleep):
            return tuple(p.index for p, sleeps in zip(resting, asleep) if sleeps)
        asleep &= ~near
