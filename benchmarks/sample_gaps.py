"""How far each body of the arm, or what it holds, moves between two configurations the dense re-check tests.

Every legal directed transition of each task is lowered from poses with the simulation's noise, and every path
the dense re-check tests is kept, with the paddings in force then.  On each, the largest move of any point of
each body's collision geometry (`tamp.scene.body_points`: a mesh's hull vertices, a primitive's corners and
rims) between consecutive checked configurations is measured against that body's gap (`PlanningScene.box_gaps`:
twice its padding), under today's rule (`PlanningScene.dense_samples`) and under the rule before it (every body
within the fingers' 4 mm gap, `gap_m=UNIFORM_GAP_M`), with the number of configurations each would check
(every one of the path, also where a check stops at a collision).

    .venv/bin/python benchmarks/sample_gaps.py [--tasks box_manipulation,...] [--limit N] [--seed 5]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.motion_planning import directed_transitions, noisy     # noqa: E402
from scenes.rules import TASKS                                         # noqa: E402
from tamp.lower import lower_action                                    # noqa: E402
from tamp.scene import FINGER_PADDING_M, GAP_PER_PADDING, PlanningScene, body_points, poses_for_state   # noqa: E402

UNIFORM_GAP_M = GAP_PER_PADDING * FINGER_PADDING_M      # the rule before: every body within the fingers' gap


class RecordingScene(PlanningScene):
    """A planning scene that keeps every path it checks densely, with what the hand held and the paddings then."""

    def __init__(self, task: str):
        super().__init__(task)
        self.checked = []

    def path_free_dense(self, path, *args, **kwargs) -> bool:
        self.checked.append(([np.asarray(q, float) for q in path], self.holding, self.paddings))
        return super().path_free_dense(path, *args, **kwargs)


def collision_points(scene: PlanningScene) -> tuple[list, list]:
    """[(arm-plant body, its collision points in its frame)] for each colliding arm body, and [each held copy's
    points in the object's frame]."""
    plant, inspector = scene.plant, scene.world.scene_graph.model_inspector()
    arm = [(scene.arm_plant.GetBodyByName(body.name()), body_points(plant, inspector, body))
           for body in scene.colliding]
    return arm, [body_points(plant, inspector, copy) for copy in scene.world.held]


def largest_moves(scene: PlanningScene, points: tuple, configurations: list, holding) -> np.ndarray:
    """For each pair of consecutive configurations, the largest move of any collision point (`collision_points`)
    of each arm body, then of the held object (`holding` = (index, X_HO) or None), in metres: (pairs, bodies), the
    bodies in the order of `PlanningScene.box_gaps`."""
    arm, copies = points
    previous, moves = None, []
    for q in configurations:
        scene.arm_plant.SetPositions(scene.arm_context, q)
        world = []
        for body, local in arm:
            X = scene.arm_plant.EvalBodyPoseInWorld(scene.arm_context, body)
            world.append(local @ X.rotation().matrix().T + X.translation())
        if holding is not None:
            X_WO = (scene.arm_plant.EvalBodyPoseInWorld(scene.arm_context, scene.arm_hand) @ holding[1]).GetAsMatrix4()
            world.append(copies[holding[0]] @ X_WO[:3, :3].T + X_WO[:3, 3])
        if previous is not None:
            moves.append([float(np.max(np.linalg.norm(a - b, axis=1))) for a, b in zip(world, previous)])
        previous = world
    return np.array(moves).reshape(-1, len(arm) + (holding is not None))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--limit", type=int, default=0, help="first N transitions per task (0: all)")
    parser.add_argument("--seed", type=int, default=5, help="of the pose noise (3 mm, 2 deg)")
    args = parser.parse_args()
    print(f"Largest move of any collision point of each body between two checked configurations, as a share of "
          f"that body's gap (twice its padding then; pose noise seed {args.seed}); the rule before kept every body "
          f"within {1000 * UNIFORM_GAP_M:.0f} mm")
    print("| task | transitions | paths | configurations now | before | ratio | largest move / gap now: median / "
          "p99 / max | moves over their gap now | before | largest move now: max mm | before: max mm |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for task in args.tasks.split(","):
        scene, rng = RecordingScene(task), np.random.default_rng(args.seed)
        points = collision_points(scene)
        cases = directed_transitions(task)[:args.limit or None]
        shares, largest, counts = ([], []), ([], []), [0, 0]      # each: today's rule, the one before
        for state, action in tqdm(cases, desc=task, unit="transition", file=sys.stderr):
            poses = [noisy(p, rng, 0.003, np.radians(2)) for p in poses_for_state(task, state)]
            scene.checked.clear()
            lower_action(scene, poses, action, scene.home)
            for path, holding, paddings in scene.checked:
                if len(path) == 1:
                    continue
                scene.set_objects(poses, holding)       # the held object's box and the paddings, as when checked
                scene.set_paddings(*paddings)
                gaps = scene.box_gaps()
                for rule, samples in enumerate((scene.dense_samples(path), scene.dense_samples(path, UNIFORM_GAP_M))):
                    moves = largest_moves(scene, points, samples, holding)
                    shares[rule].append((moves / gaps).max(axis=1))
                    largest[rule].append(moves.max(axis=1))
                    counts[rule] += len(samples)
                scene.set_paddings()
        a, b = (np.concatenate(kept) for kept in shares)
        print(f"| {task} | {len(cases)} | {len(shares[0])} | {counts[0]} | {counts[1]} | {counts[0] / counts[1]:.2f} | "
              f"{np.median(a):.2f} / {np.percentile(a, 99):.2f} / {a.max():.2f} | {np.mean(a > 1):.2%} | "
              f"{np.mean(b > 1):.2%} | {1000 * np.concatenate(largest[0]).max():.2f} | "
              f"{1000 * np.concatenate(largest[1]).max():.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    import os
    os._exit(code)      # skip OMPL's nanobind exit-time leak report
