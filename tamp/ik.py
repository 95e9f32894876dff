"""Inverse kinematics of the pad centre: Drake InverseKinematics solved by SNOPT.

Position and orientation of the TCP, plus a minimum distance to everything
the checker knows (objects standing, the held object), so an IK answer is
already collision-free.  A quadratic cost keeps the answer near its seed:
neighbouring waypoints (pregrasp, grasp, lift) then lie close in joint space
and the straight joint-space segment between them stays near the Cartesian line.
"""
from __future__ import annotations

import weakref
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


class _Program:
    """One scene's IK program without the distance constraint, built once and re-aimed each solve: building it
    (InverseKinematics, its constraints and cost through pybind) took ~0.2 ms of a ~0.5 ms quick solve."""

    def __init__(self, scene: PlanningScene):
        self.ik, self.position, self.cost = _build(scene, None)
        self.prog, self.q = self.ik.prog(), self.ik.q()
        self.orientation = None

    def aim(self, scene: PlanningScene, X_WT, seed) -> None:
        from pydrake.math import RotationMatrix
        p = X_WT.translation()
        self.position.evaluator().set_bounds(p - POSITION_TOL_M, p + POSITION_TOL_M)
        if self.orientation is not None:
            self.prog.RemoveConstraint(self.orientation)
        self.orientation = self.ik.AddOrientationConstraint(scene.arm_hand.body_frame(), RotationMatrix(),
                                                            scene.arm_plant.world_frame(), X_WT.rotation(),
                                                            ORIENTATION_TOL_RAD)
        # AddQuadraticErrorCost(I, seed)'s coefficients: 1/2 x'(2I)x - 2 seed'x + seed'seed
        self.cost.evaluator().UpdateCoefficients(2.0 * np.eye(len(seed)), -2.0 * seed, float(seed @ seed))
        self.prog.SetInitialGuess(self.q, seed)


_programs: "weakref.WeakKeyDictionary[PlanningScene, _Program]" = weakref.WeakKeyDictionary()


def _build(scene: PlanningScene, distance_context, X_WT=None, seed=None):
    """The IK program: the TCP's position within POSITION_TOL_M and its orientation within ORIENTATION_TOL_RAD of
    X_WT (unset without it), the robot's range, a minimum distance with `distance_context`, and a quadratic cost
    towards `seed` (zeros without it): (InverseKinematics, its position constraint's binding, its cost's)."""
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics, MinimumDistanceLowerBoundConstraint
    plant, hand = scene.arm_plant, scene.arm_hand
    ik = InverseKinematics(plant, scene.arm_context, with_joint_limits=False)
    ik.prog().AddBoundingBoxConstraint(scene.lower, scene.upper, ik.q())     # the robot's range, with its margin
    p = np.zeros(3) if X_WT is None else X_WT.translation()
    position = ik.AddPositionConstraint(hand.body_frame(), TCP_IN_HAND, plant.world_frame(),
                                        p - POSITION_TOL_M, p + POSITION_TOL_M)
    # The TCP frame is the hand frame shifted along its z: same orientation.
    if X_WT is not None:
        ik.AddOrientationConstraint(hand.body_frame(), RotationMatrix(), plant.world_frame(), X_WT.rotation(),
                                    ORIENTATION_TOL_RAD)
    if distance_context is not None:
        ik.prog().AddConstraint(MinimumDistanceLowerBoundConstraint(scene.checker, IK_DISTANCE_M, distance_context),
                                scene.full_variables(ik.prog(), ik.q()))
    seed = np.zeros(plant.num_positions()) if seed is None else seed
    cost = ik.prog().AddQuadraticErrorCost(np.eye(len(seed)), seed, ik.q())
    ik.prog().SetInitialGuess(ik.q(), seed)
    return ik, position, cost


@lru_cache(maxsize=1)
def _solvers():
    """SLSQP (NLopt) with its options, and the solver Drake's Solve picks for these programs (SNOPT), made once."""
    from pydrake.solvers import NloptSolver, SnoptSolver, SolverOptions
    options = SolverOptions()
    options.SetOption(NloptSolver.id(), "algorithm", "LD_SLSQP")
    return NloptSolver(), options, SnoptSolver()


def _solve(scene: PlanningScene, X_WT, seed, distance_context, quick: bool = False) -> np.ndarray | None:
    seed = np.asarray(seed, float)
    if distance_context is None:
        program = _programs.get(scene)
        if program is None:
            program = _programs[scene] = _Program(scene)
        program.aim(scene, X_WT, seed)
        prog, q = program.prog, program.q
    else:
        ik, _, _ = _build(scene, distance_context, X_WT, seed)
        prog, q = ik.prog(), ik.q()
    slsqp, options, snopt = _solvers()
    result = slsqp.Solve(prog, seed, options) if quick else snopt.Solve(prog, None, None)
    return result.GetSolution(q) if result.is_success() else None
