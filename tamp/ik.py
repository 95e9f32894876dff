"""Inverse kinematics of the pad centre: Drake InverseKinematics solved by SNOPT.

Position and orientation of the TCP, plus a minimum distance to everything
the checker knows (objects standing, the held object), so an IK answer is
already collision-free.  A quadratic cost keeps the answer near its seed:
neighbouring waypoints (pregrasp, grasp, lift) then lie close in joint space
and the straight joint-space segment between them stays near the Cartesian line.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from tamp.scene import IK_DISTANCE_M, TCP_IN_HAND, PlanningScene

ORIENTATION_TOL_RAD = 0.01
POSITION_TOL_M = 0.001
RANDOM_RESTARTS = 8


def solve_ik(scene: PlanningScene, X_WT, seeds, *, collision: bool = True,
             random_restarts: int = RANDOM_RESTARTS, quick_first: bool = False) -> np.ndarray | None:
    """A configuration putting the TCP at `X_WT`, tried from each seed in turn; None if none converges.

    After the given seeds, `random_restarts` seeds drawn uniformly within the
    joint limits (the same ones every call, so lowering is deterministic).
    Each seed is solved first without the distance constraint (~10x faster);
    only an answer in collision is solved again with it.  The constraint's checker context is made only
    then (no answer collided in 90 random transitions of the three tasks) and dropped on return.
    `quick_first` tries NLopt's SLSQP before SNOPT on each seed: for a target a few cm from its seed (the
    straight moves) it takes ~0.9 ms against ~2.6, lands within ~1e-3 rad of SNOPT's answer, and fails on ~8 %
    of such problems, which SNOPT then solves (100 random ones, a probe).
    """
    seeds = [*seeds, *random_seeds(tuple(scene.lower), tuple(scene.upper), random_restarts, 7)]
    distance_context = None
    for seed in seeds:
        if quick_first:
            q = _solve(scene, X_WT, seed, None, quick=True)
            if q is not None and (not collision or scene.free(q)):
                return q
        q = _solve(scene, X_WT, seed, None)
        if q is not None and (not collision or scene.free(q)):
            return q
        if collision and q is not None:
            distance_context = distance_context or scene.checker.MakeStandaloneModelContext()
            q = _solve(scene, X_WT, seed, distance_context)
            if q is not None and scene.free(q):
                return q
    return None


@lru_cache(maxsize=16)
def random_seeds(lower: tuple, upper: tuple, n: int, rng_seed: int) -> tuple:
    """`n` configurations drawn uniformly within [lower, upper] from `rng_seed`: the same every call, drawn once
    (drawing them took ~0.7 ms a call, several calls a transition), read-only since every call shares them."""
    rng = np.random.default_rng(rng_seed)
    seeds = tuple(rng.uniform(lower, upper) for _ in range(n))
    for seed in seeds:
        seed.setflags(write=False)
    return seeds


def _solve(scene: PlanningScene, X_WT, seed, distance_context, quick: bool = False) -> np.ndarray | None:
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics, MinimumDistanceLowerBoundConstraint
    from pydrake.solvers import NloptSolver, Solve, SolverOptions
    plant, hand = scene.arm_plant, scene.arm_hand
    ik = InverseKinematics(plant, scene.arm_context, with_joint_limits=False)
    ik.prog().AddBoundingBoxConstraint(scene.lower, scene.upper, ik.q())     # the robot's range, with its margin
    p = X_WT.translation()
    tol = np.full(3, POSITION_TOL_M)
    ik.AddPositionConstraint(hand.body_frame(), TCP_IN_HAND, plant.world_frame(), p - tol, p + tol)
    # The TCP frame is the hand frame shifted along its z: same orientation.
    ik.AddOrientationConstraint(hand.body_frame(), RotationMatrix(), plant.world_frame(), X_WT.rotation(),
                                ORIENTATION_TOL_RAD)
    if distance_context is not None:
        ik.prog().AddConstraint(MinimumDistanceLowerBoundConstraint(scene.checker, IK_DISTANCE_M, distance_context),
                                scene.full_variables(ik.prog(), ik.q()))
    seed = np.asarray(seed, float)
    ik.prog().AddQuadraticErrorCost(np.eye(len(seed)), seed, ik.q())
    ik.prog().SetInitialGuess(ik.q(), seed)
    if quick:
        options = SolverOptions()
        options.SetOption(NloptSolver.id(), "algorithm", "LD_SLSQP")
        result = NloptSolver().Solve(ik.prog(), seed, options)
    else:
        result = Solve(ik.prog())
    return result.GetSolution(ik.q()) if result.is_success() else None
