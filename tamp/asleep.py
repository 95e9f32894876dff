"""Which standing objects an action's motion cannot touch, so that they may sleep through its simulation.

An object standing at rest, untouched, stays where it stands: the simulation holds such objects still instead
of simulating their contact with their supports (`tamp.simulate.Simulation.run`), which cost the shelf's physics
most of its time.  "Untouched" is judged on the planned motion with a margin for what the simulated one does
otherwise (tracking lag, an object turning in the pads): every bounding box of the arm, and of the moved object
while it is carried, keeps the margin from the object (the farther of two covers of its box by spheres) at
every 5 ms of the trajectory, as does the moved object where it stands before and after, and every object that
stays awake (a sleeper would not hold up a box stacked on it: it is held up against its own weight only).
"""
from __future__ import annotations

import numpy as np

from tamp.lower import ActionMotion
from tamp.scene import ObjectPose, PlanningScene

SAMPLE_STEP = 5             # trajectory samples (1 kHz) between two configurations tested


def sleeping_objects(scene: PlanningScene, motion: ActionMotion, poses: list[ObjectPose],
                     margin_m: float) -> tuple[int, ...]:
    """The indices of the objects of `poses`, other than the one `motion` moves, that
    its trajectory keeps more than `margin_m` from; () when it moves none."""
    trajectory = motion.trajectory
    if not motion.ok or trajectory is None:
        return ()
    resting = [p for p in poses if p.index != motion.object_index]
    if not resting:
        return ()
    # Two covers of each object's box, one sphere and three stacked (tighter at its sides, looser above and
    # below): an object is as far from anything as the farther of the two says.
    covers = [[scene.object_spheres(p, count) for p in resting] for count in (1, 3)]
    times = {name: (begin, end) for name, begin, end in trajectory.segments}
    carried = (trajectory.t >= times["close"][1]) & (trajectory.t <= times["open"][0])
    held = motion.held(scene.task)
    samples = [(trajectory.q[::SAMPLE_STEP][carried[::SAMPLE_STEP] == holding], held if holding else None)
               for holding in (False, True)]

    def arm_gaps(spheres) -> np.ndarray:
        centres = np.concatenate([c for c, _ in spheres])
        owner = np.repeat(np.arange(len(spheres)), [len(c) for c, _ in spheres])        # each centre's object
        clearance = np.full(len(centres), np.inf)
        for qs, holding in samples:
            if len(qs):
                clearance = np.minimum(clearance, scene.box_clearances(qs, centres, holding).min(axis=0))
        return np.array([clearance[owner == k].min() - r for k, (_, r) in enumerate(spheres)])

    def gaps_to(spheres, others) -> np.ndarray:
        """Each object's gap to the nearest of `others` (spheres: (centres, radius))."""
        return np.array([min(np.linalg.norm(c[:, None] - oc[None], axis=2).min() - r - orad for oc, orad in others)
                         for c, r in spheres]) if others else np.full(len(spheres), np.inf)

    asleep = np.maximum(*(arm_gaps(spheres) for spheres in covers)) > margin_m
    moved = next(p for p in poses if p.index == motion.object_index)
    awake_covers = [[scene.object_spheres(pose, count) for pose in (moved, motion.place_pose)] for count in (1, 3)]
    while True:     # what stands on, or against, an object that stays awake keeps it awake (a stack's boxes)
        near = np.maximum(*(gaps_to(spheres, awake + [spheres[k] for k in np.flatnonzero(~asleep)])
                            for spheres, awake in zip(covers, awake_covers))) <= margin_m
        if not np.any(near & asleep):
            return tuple(p.index for p, sleeps in zip(resting, asleep) if sleeps)
        asleep &= ~near
