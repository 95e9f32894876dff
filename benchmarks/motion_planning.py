"""Motion planning over EVERY legal directed transition of each task: success rate and planning time.

Each transition is lowered from its state's nominal object poses with the arm
at home (grasp choice, IK, RRT-Connect where a direct edge collides, timing).
Prints a Markdown table; cuRobo's GPU planner reports a 0.031 s median, and
we print our ratio to it.

    .venv/bin/python benchmarks/motion_planning.py [--tasks box_manipulation,...] [--limit N] [--csv FILE]
        [--pose-noise-mm 3 --yaw-noise-deg 2 --seed 0] [--shuffle-objects] [--no-library]
        [--baseline /path/to/old-checkout]

`--baseline DIR` runs, task by task, this script and DIR's own copy of it (a checkout of the code before,
with its .venv) on the same transitions and poses, each in a fresh process, one right after the other (the
order alternating, `--repeats` times each), and prints both codes' figures with their ratios and the median
of the per-transition ratios: this machine's speed drifts by 10-50 % between runs minutes apart.
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
if __name__ == "__main__":     # as cli.py runs: on mimalloc where installed (VISUAL_TAMP_ALLOCATOR=system: not)
    from core.allocator import use_mimalloc
    use_mimalloc()

from scenes.rules import TASKS, get_task          # noqa: E402
from tamp.lower import lower_action               # noqa: E402
from tamp.scene import ObjectPose, PlanningScene, poses_for_state   # noqa: E402

CUROBO_MEDIAN_S = 0.031


def noisy(pose: ObjectPose, rng, planar_m: float, yaw_rad: float) -> ObjectPose:
    """`pose` moved by up to `planar_m` in x and y and turned by up to `yaw_rad` (uniform)."""
    if planar_m <= 0 and yaw_rad <= 0:
        return pose
    dx, dy = rng.uniform(-planar_m, planar_m, 2)
    return ObjectPose(pose.index, (pose.xyz[0] + dx, pose.xyz[1] + dy, pose.xyz[2]),
                      pose.yaw + rng.uniform(-yaw_rad, yaw_rad))


def directed_transitions(task: str) -> list:
    return get_task(task).legal_moves()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--limit", type=int, default=0, help="first N transitions per task (0: all)")
    parser.add_argument("--csv", help="write one row per transition here")
    parser.add_argument("--pose-noise-mm", type=float, default=0.0,
                        help="each object off its nominal pose by up to this (uniform, planar), as the simulation "
                             "leaves them (placement error median 2-3 mm, max ~10 mm)")
    parser.add_argument("--yaw-noise-deg", type=float, default=0.0, help="and turned by up to this")
    parser.add_argument("--seed", type=int, default=0, help="of the pose noise")
    parser.add_argument("--shuffle-objects", action="store_true",
                        help="each transition with the objects in random cells (not in cell order, as the motion "
                             "library was built): arrangements a plan meets after its first action")
    parser.add_argument("--no-library", action="store_true", help="plan from scratch (tamp.experience unused)")
    parser.add_argument("--baseline", help="a checkout of the code before (with .venv): its figures beside these")
    parser.add_argument("--repeats", type=int, default=1, help="with --baseline: runs of each code a task")
    args = parser.parse_args()
    if args.baseline and (args.shuffle_objects or args.no_library):
        parser.error("--baseline runs the old script with these flags, which it lacks: leave out "
                     "--shuffle-objects and --no-library")
    if args.baseline:
        return _beside_baseline(Path(args.baseline).resolve(), args)
    rng = np.random.default_rng(args.seed)
    rows, summary = [], []
    for task in args.tasks.split(","):
        cases = directed_transitions(task)
        if args.limit:
            cases = cases[:args.limit]
        t0 = time.perf_counter()
        scene = PlanningScene(task, use_library=not args.no_library)
        setup_s = time.perf_counter() - t0
        times, ok, rrt, library, failures = [], 0, 0, 0, []
        for state, action in tqdm(cases, desc=task, unit="transition", file=sys.stderr):
            order = rng.permutation(state.count("1")) if args.shuffle_objects else None
            poses = [noisy(p, rng, args.pose_noise_mm / 1000, np.radians(args.yaw_noise_deg))
                     for p in poses_for_state(task, state, order)]
            motion = lower_action(scene, poses, action, scene.home)
            times.append(motion.planning_s)
            ok += motion.ok
            rrt += any(s[1] == "rrt_connect" for s in motion.segments)
            library += any(s[1] == "library" for s in motion.segments)
            if not motion.ok:
                failures.append(f"{state} {action}: {motion.reason}")
            rows.append({"task": task, "state": state, "action": str(action), "ok": motion.ok,
                         "planning_s": round(motion.planning_s, 4), "duration_s": round(motion.duration_s, 3),
                         "grasp": motion.grasp, "reason": motion.reason})
        t = np.array(times)
        summary.append((task, len(cases), ok, rrt, library, float(np.median(t)), float(np.percentile(t, 95)),
                        float(t.max()), setup_s))
        for line in failures[:10]:
            print(f"  FAILED {task} {line}", file=sys.stderr)
    print("| task | directed transitions | motion success | with RRT-Connect | with a library path | median s | "
          "p95 s | max s | median / cuRobo 0.031 s | checker set-up s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for task, n, ok, rrt, library, med, p95, mx, setup in summary:
        print(f"| {task} | {n} | {100 * ok / n:.1f} % | {rrt} | {library} | {med:.3f} | {p95:.3f} | {mx:.3f} | "
              f"{med / CUROBO_MEDIAN_S:.1f}x | {setup:.2f} |")
    if args.csv:
        _write_csv(args.csv, rows)
    return 0


def _write_csv(path, rows: list) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _figures(rows: list, task: str) -> tuple:
    t = np.array([float(r["planning_s"]) for r in rows if r["task"] == task])
    ok = np.mean([str(r["ok"]) == "True" for r in rows if r["task"] == task])
    motion = np.mean([float(r["duration_s"]) for r in rows if r["task"] == task])
    return float(np.median(t)), float(np.percentile(t, 95)), float(t.max()), 100 * float(ok), float(motion)


def _beside_baseline(baseline: Path, args) -> int:
    """Per task, this script and the baseline's, each in a fresh process with the same flags, one right after
    the other; both codes' figures (over all their runs) and the ratios, and the per-transition ratio."""
    import tempfile
    from benchmarks.baseline import alternating, run_script
    flags = [f"--pose-noise-mm={args.pose_noise_mm}", f"--yaw-noise-deg={args.yaw_noise_deg}", f"--seed={args.seed}"]
    flags += [f"--limit={args.limit}"] if args.limit else []
    codes = {"now": Path(__file__).resolve().parents[1], "before": baseline}
    runs = {"now": [], "before": []}
    tasks = args.tasks.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        for task, r, who in alternating(tasks, args.repeats):   # each task alone: its noise is drawn per task
            out = Path(tmp) / f"{who}-{task}-{r}.csv"
            run_script(codes[who], "motion_planning.py", [*flags, f"--tasks={task}", "--csv", str(out)])
            with open(out, newline="") as f:
                runs[who].append(list(csv.DictReader(f)))
    if args.csv:
        _write_csv(args.csv, [row for rows in runs["now"] for row in rows])
    print(f"Each task alone, this code and {baseline} (its own code, the same transitions and poses), each in "
          f"a fresh process, one after the other, {args.repeats} run(s) each:\n")
    print("| task | median s now | before | ratio | p95 s now | before | ratio | max s now | before | ratio | "
          "per-transition ratio, median | success now / before | mean motion s now / before |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for task in tasks:
        now = [row for rows in runs["now"] for row in rows if row["task"] == task]
        old = [row for rows in runs["before"] for row in rows if row["task"] == task]
        a, b = _figures(now, task), _figures(old, task)
        cells = [f"{a[k]:.3f} | {b[k]:.3f} | {a[k] / b[k]:.2f}" for k in range(3)]
        paired = np.median([float(x["planning_s"]) / float(y["planning_s"]) for x, y in zip(now, old)
                            if float(y["planning_s"]) > 0])
        print(f"| {task} | " + " | ".join(cells) + f" | {paired:.2f} | {a[3]:.1f} / {b[3]:.1f} % | "
              f"{a[4]:.2f} / {b[4]:.2f} |")
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    import os
    os._exit(code)      # skip OMPL's nanobind exit-time leak report
