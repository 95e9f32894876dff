"""Build the motion library of each task and arm (tamp.experience): seeds and paths lowering found before.

Lowers every legal directed transition of the task from its nominal poses (objects in cell order), and
`--shuffled N` more with the objects in random cells, with no library, and keeps what each successful lowering
settled on: the grasp and place configurations (of up to four IK answers, the one whose free moves are
direct edges most often: `lower_action(choose=True)`), the middle of each straight move that took two edges,
and the interior waypoints of the paths RRT-Connect found.

    .venv/bin/python scripts/build_motion_library.py [--tasks box_manipulation,...] [--robots panda,fr3]
        [--shuffled 0] [--seed 0]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scenes.robots import ROBOTS, get_robot            # noqa: E402
from scenes.rules import TASKS, get_task               # noqa: E402
from tamp.experience import MotionLibrary, fingerprint, library_path, save_library   # noqa: E402
from tamp.lower import PICK_SIDE, STRAIGHT_MOVES, lower_action, middle_waypoint   # noqa: E402
from tamp.scene import PlanningScene, poses_for_state  # noqa: E402


def record(library: MotionLibrary, motion, action, state: str) -> None:
    """What one successful lowering settled on, under the keys lowering looks up."""
    obj, grasp = motion.object_index, motion.grasp
    paths = {name: path for name, _, path, _ in motion.segments}
    # every waypoint of the straight moves, from their paths in execution order
    ends = {"pregrasp": paths["approach"][0], "grasp": paths["approach"][-1], "clear": paths["lift_off"][-1],
            "lift": paths["lift"][-1], "preplace": paths["lower"][0], "place_high": paths["set_down"][0],
            "place": paths["set_down"][-1], "retreat": paths["retreat"][-1]}
    for waypoint, q in ends.items():
        library.record_seed((obj, action.pick if waypoint in PICK_SIDE else action.place, grasp, waypoint, state), q)
    # the middle of a straight move that took two edges, keyed like the waypoint lowering chains it out to
    for name, (_, far, _) in STRAIGHT_MOVES.items():
        if len(paths[name]) == 3:
            side = action.pick if far in PICK_SIDE else action.place
            library.record_seed((obj, side, grasp, middle_waypoint(name), state), paths[name][1])
    for name, method, path, _ in motion.segments:
        if method == "rrt_connect":
            library.record_path((obj, action.pick, action.place, grasp, name), state, path)


def build(task: str, robot_name: str, shuffled: int, seed: int) -> tuple[MotionLibrary, int, int]:
    robot = get_robot(robot_name)
    scene = PlanningScene(task, robot, use_library=False)
    rules = get_task(task)
    cases = [(s, a, None) for s, a in rules.legal_moves()]
    rng = np.random.default_rng(seed)
    for k in rng.choice(len(cases), size=shuffled, replace=True) if shuffled else []:
        state, action, _ = cases[k]
        cases.append((state, action, rng.permutation(state.count("1"))))
    library, failed = MotionLibrary(), 0
    for state, action, order in tqdm(cases, desc=f"{task} {robot_name}", unit="transition", file=sys.stderr):
        motion = lower_action(scene, poses_for_state(task, state, order), action, scene.home, choose=True)
        if motion.ok:
            record(library, motion, action, state)
        else:
            failed += 1
    save_library(library, library_path(task, robot_name), fingerprint(task, robot))
    return library, len(cases), failed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--shuffled", type=int, default=0, help="transitions with the objects in random cells")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for task in args.tasks.split(","):
        for robot in args.robots.split(","):
            library, n, failed = build(task, robot, args.shuffled, args.seed)
            paths = sum(len(v) for v in library.paths.values())
            print(f"{task} {robot}: {n} transitions lowered ({failed} failed), {len(library.seeds)} seeds, "
                  f"{paths} paths -> {library_path(task, robot)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
