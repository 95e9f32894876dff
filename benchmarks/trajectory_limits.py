"""Every legal directed transition of every task, timed for each robot and checked as libfranka would check it.

Each transition is lowered from its state's nominal poses with the arm at
home (as `benchmarks/motion_planning.py` does), its 1 kHz export and its ROS 2
goals (interpolated at 1 kHz as joint_trajectory_controller does) go through
`tamp.trajectory_check`, and the samples' distance from the collision-checked
path is measured.  Today's motion time comes from a CSV of
`motion_planning.py --csv` made before the jerk-limited timing (the velocity
trapezoid at 100 Hz), per transition; the ratio is new / today.  With
`--toppra N` the first N transitions a task are also timed by TOPP-RA on the
same curves, for comparison (needs `pip install -e .[bench]`).

    .venv/bin/python benchmarks/trajectory_limits.py [--robots panda,fr3] [--tasks ...] [--limit N]
        [--before benchmarks/results/trajectory/durations_before.csv] [--toppra 30] [--csv FILE]
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.motion_planning import directed_transitions     # noqa: E402
from scenes.robots import get_robot                             # noqa: E402
from scenes.rules import TASKS                                  # noqa: E402
from tamp.export import ros_steps                               # noqa: E402
from tamp.lower import lower_action                             # noqa: E402
from tamp.scene import PlanningScene, poses_for_state           # noqa: E402
from tamp.timing import SAMPLE_DT                               # noqa: E402
from tamp.trajectory_check import (LIMITS, Motion, check_motions, derivatives,   # noqa: E402
                                   motion_of_joint_trajectory)

HERE = Path(__file__).resolve().parent


def on_path_error(motion) -> float:
    """Largest per-joint distance of the timed samples from the checked path of their segment."""
    traj, worst = motion.trajectory, 0.0
    spans = {name: (t0, t1) for name, t0, t1 in traj.segments}
    for name, _, path, _ in motion.segments:
        if path is None:
            continue
        t0, t1 = spans[name]
        q = traj.q[int(round(t0 / SAMPLE_DT)):int(round(t1 / SAMPLE_DT)) + 1]
        P = np.asarray(path)
        d = np.diff(P, axis=0)
        best = np.full(len(q), np.inf)
        for p0, dk in zip(P[:-1], d):
            s = np.clip((q - p0) @ dk / max(dk @ dk, 1e-300), 0, 1)
            best = np.minimum(best, np.abs(q - (p0 + s[:, None] * dk)).max(axis=1))
        worst = max(worst, float(best.max()))
    return worst


def toppra_duration_and_jerk(motion, robot, share=0.9):
    """TOPP-RA (velocity and acceleration limits) over the same curves: total time and worst jerk ratio at 1 kHz."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    from tamp.timing import path_curves
    ta.setup_logging("WARNING")
    v = share * robot.limits("v")
    a = share * robot.limits("a")
    total, worst_jerk = 0.0, 0.0
    for _, _, path, _ in motion.segments:
        if path is None:
            continue
        for curve in path_curves(path):
            points = curve.points if len(curve.points) > 2 else np.array([curve.points[0],
                                                                          curve.points.mean(axis=0),
                                                                          curve.points[1]])
            knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
            spline = ta.SplineInterpolator(knots, points, bc_type="natural")
            instance = algo.TOPPRA([constraint.JointVelocityConstraint(np.column_stack([-v, v])),
                                    constraint.JointAccelerationConstraint(np.column_stack([-a, a]))],
                                   spline, parametrizer="ParametrizeConstAccel")
            timed = instance.compute_trajectory(0, 0)
            if timed is None:
                return None, None
            ts = np.arange(0, timed.duration + SAMPLE_DT / 2, SAMPLE_DT)
            _, _, j = derivatives(timed(ts))
            worst_jerk = max(worst_jerk, float(np.max(np.abs(j) / robot.limits("j"))))
            total += timed.duration
    return total, worst_jerk


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="panda,fr3")
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--limit", type=int, default=0, help="first N transitions a task (0: all)")
    parser.add_argument("--before", default=str(HERE / "results/trajectory/durations_before.csv"),
                        help="motion_planning.py --csv of the timing before (per transition duration_s)")
    parser.add_argument("--toppra", type=int, default=0, help="also time the first N a task with TOPP-RA")
    parser.add_argument("--csv", help="one row per transition and robot")
    args = parser.parse_args()
    before = {}
    if Path(args.before).is_file():
        with open(args.before) as f:
            before = {(r["task"], r["state"], r["action"]): float(r["duration_s"]) for r in csv.DictReader(f)
                      if r["ok"] == "True"}
    rows, table = [], []
    for robot_name in args.robots.split(","):
        robot = get_robot(robot_name)
        for task in args.tasks.split(","):
            cases = directed_transitions(task)[:args.limit or None]
            scene = PlanningScene(task, robot)
            worst = {name: 0.0 for name in LIMITS}
            worst_ros = {name: 0.0 for name in LIMITS}
            lowered = passed = ros_passed = 0
            margins, errors, durations, ratios, toppra = [], [], [], [], []
            for n, (state, action) in enumerate(tqdm(cases, desc=f"{robot_name} {task}", unit="transition",
                                                     file=sys.stderr)):
                motion = lower_action(scene, poses_for_state(task, state), action, scene.home)
                row = {"robot": robot_name, "task": task, "state": state, "action": str(action), "ok": motion.ok}
                if motion.ok:
                    lowered += 1
                    traj = motion.trajectory
                    report = check_motions([Motion("samples", traj.q, traj.v[[0, -1]], traj.a[[0, -1]],
                                                   list(robot.joint_names))], robot)
                    ros = ros_steps(motion, robot)
                    ros_report = check_motions([motion_of_joint_trajectory(s["goal"]["trajectory"], f"step {k}")
                                                for k, s in enumerate(ros["steps"])
                                                if s["kind"] == "follow_joint_trajectory"], robot)
                    passed += report.ok
                    ros_passed += ros_report.ok
                    for name in LIMITS:
                        worst[name] = max(worst[name], float(report.worst[name].max()))
                        worst_ros[name] = max(worst_ros[name], float(ros_report.worst[name].max()))
                    margins.append(report.min_position_margin_rad)
                    errors.append(on_path_error(motion))
                    durations.append(motion.duration_s)
                    key = (task, state, str(action))
                    if key in before:
                        ratios.append(motion.duration_s / before[key])
                    if n < args.toppra:
                        toppra.append(toppra_duration_and_jerk(motion, robot))
                    row.update(passed=report.ok, ros_passed=ros_report.ok, duration_s=round(motion.duration_s, 3),
                               before_s=before.get(key), min_margin_rad=round(margins[-1], 4),
                               on_path_error_rad=float(f"{errors[-1]:.3g}"),
                               **{f"worst_{k}": round(float(report.worst[k].max()), 4) for k in LIMITS})
                else:
                    row.update(reason=motion.reason)
                rows.append(row)
            entry = {"robot": robot_name, "task": task, "transitions": len(cases), "lowered": lowered,
                     "passed": passed, "ros_passed": ros_passed, "worst": worst, "worst_ros": worst_ros,
                     "min_margin": min(margins) if margins else float("nan"),
                     "on_path": max(errors) if errors else float("nan"),
                     "median_s": float(np.median(durations)) if durations else float("nan"),
                     "before_median_s": float(np.median([before[(task, r["state"], r["action"])] for r in rows
                                                         if r["robot"] == robot_name and r["task"] == task
                                                         and r["ok"] and (task, r["state"], r["action"]) in before]))
                     if ratios else float("nan"),
                     "ratio": float(np.median(ratios)) if ratios else float("nan"),
                     "toppra": [t for t in toppra if t[0] is not None]}
            table.append(entry)
    print("| robot | task | transitions | lowered | 1 kHz exports passing | worst v / a / j ratio | ROS 2 goals "
          "passing | worst v / a / j ratio (controller's quintic) | nearest position limit rad | max on-path error rad "
          "| median motion s (today) | new / today, median |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for e in table:
        w, r = e["worst"], e["worst_ros"]
        print(f"| {e['robot']} | {e['task']} | {e['transitions']} | {e['lowered']} | "
              f"{100 * e['passed'] / max(e['lowered'], 1):.1f} % | "
              f"{w['velocity']:.3f} / {w['acceleration']:.3f} / {w['jerk']:.3f} | "
              f"{100 * e['ros_passed'] / max(e['lowered'], 1):.1f} % | "
              f"{r['velocity']:.3f} / {r['acceleration']:.3f} / {r['jerk']:.3f} | {e['min_margin']:.3f} | "
              f"{e['on_path']:.2g} | {e['median_s']:.2f} ({e['before_median_s']:.2f}) | {e['ratio']:.3f} |")
    if any(e["toppra"] for e in table):
        print("\n| robot | task | transitions | TOPP-RA / Ruckig motion time, median | "
              "TOPP-RA worst jerk / limit at 1 kHz |")
        print("|---|---|---|---|---|")
        for e in table:
            if e["toppra"]:
                ours = [r["duration_s"] for r in rows if r["robot"] == e["robot"] and r["task"] == e["task"]
                        and r["ok"]][:len(e["toppra"])]
                from tamp.timing import GRIPPER_S, SETTLE_S
                arm = [o - 2 * (GRIPPER_S + SETTLE_S) for o in ours]
                ratio = np.median([t[0] / x for t, x in zip(e["toppra"], arm)])
                print(f"| {e['robot']} | {e['task']} | {len(e['toppra'])} | {ratio:.3f} | "
                      f"{max(t[1] for t in e['toppra']):.1f} |")
    if args.csv:
        keys = sorted({k for r in rows for k in r}, key=lambda k: list(rows[0]).index(k) if k in rows[0] else 99)
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=keys)
            writer.writeheader()
            writer.writerows(rows)
    failed = sum(e["lowered"] - e["passed"] + e["lowered"] - e["ros_passed"] for e in table)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
