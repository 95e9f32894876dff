"""How far any point of the arm, or of what it holds, moves between two configurations the dense re-check tests.

Every legal directed transition of each task is lowered from poses with the simulation's noise, and every path
the dense re-check tests is kept.  On each, the largest move of any point of the collision geometry
(`tamp.scene.body_points`: a mesh's hull vertices, a primitive's corners and rims) between consecutive checked
configurations is measured, under today's rule (`PlanningScene.dense_samples`: at most GAP_M) and under the rule
before it (every 0.005 rad in the joint that moves most, a spline's samples as they are), with the number of
configurations each would check (every one of the path, also where a check stops at a collision).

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
from tamp.scene import GAP_M, PlanningScene, body_points, poses_for_state   # noqa: E402

JOINT_STEP_BEFORE_RAD = 0.005


class RecordingScene(PlanningScene):
    """A planning scene that keeps every path it checks densely, with what the hand held then."""

    def __init__(self, task: str):
        super().__init__(task)
        self.checked = []

    def path_free_dense(self, path, *args, **kwargs) -> bool:
        self.checked.append(([np.asarray(q, float) for q in path], self.holding))
        return super().path_free_dense(path, *args, **kwargs)


def samples_before(path) -> list:
    """The configurations the rule before checked: each segment longer than the step cut evenly at it."""
    out = [path[0]]
    for qa, qb in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(float(np.max(np.abs(qb - qa))) / JOINT_STEP_BEFORE_RAD)))
        out += [qa + (qb - qa) * (k / n) for k in range(1, n + 1)]
    return out


def collision_points(scene: PlanningScene) -> tuple[list, list]:
    """[(arm-plant body, its collision points in its frame)] for each colliding arm body, and [each held copy's
    points in the object's frame]."""
    plant, inspector = scene.plant, scene.world.scene_graph.model_inspector()
    arm = [(scene.arm_plant.GetBodyByName(body.name()), body_points(plant, inspector, body))
           for body in (plant.get_body(i) for i in plant.GetBodyIndices(scene.world.panda))
           if plant.GetCollisionGeometriesForBody(body)]
    return arm, [body_points(plant, inspector, copy) for copy in scene.world.held]


def largest_moves(scene: PlanningScene, points: tuple, configurations: list, holding) -> np.ndarray:
    """For each pair of consecutive configurations, the largest move of any collision point (`collision_points`)
    of the arm, and of the held object (`holding` = (index, X_HO) or None), in metres."""
    arm, copies = points
    previous, moves = None, []
    for q in configurations:
        scene.arm_plant.SetPositions(scene.arm_context, q)
        world = []
        for body, local in arm:
            X = scene.arm_plant.EvalBodyPoseInWorld(scene.arm_context, body)
            world.append(local @ X.rotation().matrix().T + X.translation())
            if holding is not None and body.index() == scene.arm_hand.index():
                X_WO = (X @ holding[1]).GetAsMatrix4()
                world.append(copies[holding[0]] @ X_WO[:3, :3].T + X_WO[:3, 3])
        world = np.vstack(world)
        if previous is not None:
            moves.append(float(np.max(np.linalg.norm(world - previous, axis=1))))
        previous = world
    return np.array(moves)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--limit", type=int, default=0, help="first N transitions per task (0: all)")
    parser.add_argument("--seed", type=int, default=5, help="of the pose noise (3 mm, 2 deg)")
    args = parser.parse_args()
    print(f"Largest move of any collision point between two checked configurations (pose noise seed {args.seed}); "
          f"today's rule keeps it within {1000 * GAP_M:.1f} mm")
    print("| task | transitions | paths | configurations now | before | ratio | largest move now: median / p99 / "
          "max mm | before: median / p99 / max mm | moves over the bound now | before |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for task in args.tasks.split(","):
        scene, rng = RecordingScene(task), np.random.default_rng(args.seed)
        points = collision_points(scene)
        cases = directed_transitions(task)[:args.limit or None]
        now, before = [], []
        for state, action in tqdm(cases, desc=task, unit="transition", file=sys.stderr):
            poses = [noisy(p, rng, 0.003, np.radians(2)) for p in poses_for_state(task, state)]
            scene.checked.clear()
            lower_action(scene, poses, action, scene.home)
            for path, holding in scene.checked:
                if len(path) > 1:
                    scene.set_objects(poses, holding)       # the held object's box, as when the path was checked
                    now.append(largest_moves(scene, points, scene.dense_samples(path), holding))
                    before.append(largest_moves(scene, points, samples_before(path), holding))
        a, b = 1000 * np.concatenate(now), 1000 * np.concatenate(before)
        figures = (lambda x: f"{np.median(x):.2f} / {np.percentile(x, 99):.2f} / {x.max():.2f}")
        print(f"| {task} | {len(cases)} | {len(now)} | {len(a) + len(now)} | {len(b) + len(before)} | "
              f"{(len(a) + len(now)) / (len(b) + len(before)):.2f} | {figures(a)} | {figures(b)} | "
              f"{np.mean(a > 1000 * GAP_M):.2%} | {np.mean(b > 1000 * GAP_M):.2%} |", flush=True)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    import os
    os._exit(code)      # skip OMPL's nanobind exit-time leak report
