"""Physics-simulated success over random transitions per task, with real-time factor and placement error.

Episodes of `--chain` random legal actions from random start states (seeded);
each action is lowered from the objects' simulated poses and simulated
before the next, and counts as a success when the simulated state is the one
the task rules expect.  An episode stops at its first failure.

    .venv/bin/python benchmarks/simulation.py [--transitions 50] [--chain 5] [--seed 0] [--tasks ...] [--robot fr3]
        [--baseline /path/to/old-checkout --repeats 1] [--versus --time-step 0.0075 --object-modulus 5e6]

`--versus --time-step S [--contact C] [--object-modulus PA]` simulates each action with the layout's physics
and with those settings, one after the other in this process, and prints both with the wall-time ratio: the
way to compare physics settings on this machine, whose speed drifts between processes.

`--baseline DIR` runs, task by task, this script and DIR's own copy of it (a checkout of the code before, with
its .venv) on the same episodes, each in a fresh process, one right after the other (the order alternating,
`--repeats` times each), and prints both codes' figures with the real-time factors' ratio.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
if __name__ == "__main__":     # as cli.py runs: on mimalloc where installed (VISUAL_TAMP_ALLOCATOR=system: not)
    from core.allocator import use_mimalloc
    use_mimalloc()

from scenes.layout import LAYOUTS, get_layout  # noqa: E402
from scenes.rules import TASKS, get_task    # noqa: E402
from tamp.execute import execute            # noqa: E402


def random_episode(task: str, rng, length: int):
    rules = get_task(task)
    states = rules.states()
    state = states[rng.integers(len(states))]
    start, actions = state, []
    for _ in range(length):
        legal = rules.legal_actions(state)
        action = legal[rng.integers(len(legal))]
        actions.append(action)
        state = rules.apply(state, action)
    return start, actions


def _with_physics(base, time_step: float, contact: str | None, modulus_pa: float = 0.0):
    """The layout `base` with candidate physics settings (0 / None: its own), measured before they go into
    scenes/layout.py."""
    import dataclasses
    return dataclasses.replace(base, sim_time_step_s=time_step or base.sim_time_step_s,
                               sim_contact_approximation=contact or base.sim_contact_approximation,
                               sim_object_modulus_pa=modulus_pa or base.sim_object_modulus_pa)


def _physics_label(physics) -> str:
    return (f"{physics.sim_time_step_s * 1000:g} ms, {physics.sim_contact_approximation}, "
            f"{physics.sim_object_modulus_pa / 1e6:g} MPa")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--transitions", type=int, default=50)
    parser.add_argument("--chain", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--robot", default="panda", help="the arm the trajectories are timed for (panda, fr3)")
    parser.add_argument("--time-step", type=float, default=0.0, help="physics step in s (0: each task's layout's)")
    parser.add_argument("--contact", choices=("lagged", "similar", "sap"),
                        help="SAP's contact approximation (default: each task's layout's)")
    parser.add_argument("--object-modulus", type=float, default=0.0,
                        help="the objects' hydroelastic modulus in Pa (0: each task's layout's)")
    parser.add_argument("--baseline", help="a checkout of the code before (with .venv): its figures beside these")
    parser.add_argument("--repeats", type=int, default=1, help="with --baseline: runs of each code a task")
    parser.add_argument("--versus", action="store_true",
                        help="the layout's physics against the one --time-step/--contact/--object-modulus give, in "
                             "this process: each action lowered once and simulated by both, alternating")
    args = parser.parse_args()
    if args.versus:
        if args.baseline or not (args.time_step or args.contact or args.object_modulus):
            parser.error("--versus compares the layout's physics with other settings (--time-step, --contact, "
                         "--object-modulus), without --baseline")
        return _versus(args)
    if args.baseline and args.object_modulus:
        parser.error("--baseline runs the old script with these flags, which lacks --object-modulus")
    if args.baseline:
        return _beside_baseline(Path(args.baseline).resolve(), args)
    print("| task | physics | transitions simulated | success | real-time factor | placement error median mm | "
          "max mm | wall s per transition |")
    print("|---|---|---|---|---|---|---|---|")
    for task in args.tasks.split(","):
        rng = np.random.default_rng(args.seed)
        LAYOUTS[task] = _with_physics(LAYOUTS[task], args.time_step, args.contact, args.object_modulus)
        done = ok = 0
        sim_time = sim_wall = 0.0
        errors, failures = [], []
        t0 = time.perf_counter()
        bar = tqdm(total=args.transitions, desc=task, unit="transition", file=sys.stderr)
        while done < args.transitions:
            start, actions = random_episode(task, rng, min(args.chain, args.transitions - done))
            result = execute(task, start, actions, None, html=False, log=lambda _: None, robot=args.robot)
            for verdict in result.verdicts:
                ok += verdict["success"]
                if verdict["placement_error_m"] is not None:
                    errors.append(verdict["placement_error_m"])
            attempted = max(len(result.verdicts), len(result.motions))
            for m, v in zip(result.motions, result.verdicts + [None] * len(result.motions)):
                if not m.ok:
                    failures.append(f"{start} {m.action}: motion: {m.reason}")
                elif v is not None and not v["success"]:
                    failures.append(f"{start} {m.action}: {v['reason']}")
            done += attempted
            sim_time += result.sim_time_s
            sim_wall += result.sim_wall_s
            bar.update(attempted)
        bar.close()
        wall = time.perf_counter() - t0
        e = [1000 * error for error in errors]
        print(f"| {task} | {_physics_label(get_layout(task))} | {done} | {100 * ok / done:.1f} % | "
              f"{sim_time / sim_wall:.2f} | "
              f"{_mm(np.median, e)} | {_mm(np.max, e)} | {wall / done:.1f} |", flush=True)
        for line in failures[:10]:
            print(f"  FAILED {task} {line}", file=sys.stderr)
    return 0


def _mm(statistic, errors: list) -> str:
    """A placement statistic in mm, or "-" when no moved object stood in a cell (every transition failed)."""
    return f"{statistic(errors):.1f}" if errors else "-"


def _versus(args) -> int:
    """Two physics settings on the same actions: each lowered once (from the layout's physics' outcome), both
    simulations reset to the same poses, run one after the other in alternating order.  This machine's speed
    drifts 10-50 % between runs minutes apart; action by action in one process, the drift falls on both."""
    from tamp.execute import planning_scene
    from tamp.lower import lower_action
    from tamp.scene import poses_for_state
    from tamp.asleep import sleeping_objects
    from tamp.simulate import SLEEP_MARGIN_M, Simulation, placement_error_m
    from tamp.timing import build_trajectory
    print("| task | physics | transitions | success | real-time factor | placement error median mm | max mm |")
    print("|---|---|---|---|---|---|---|")
    ratios = []
    for task in args.tasks.split(","):
        ours = LAYOUTS[task]
        theirs = _with_physics(ours, args.time_step, args.contact, args.object_modulus)
        sims = [Simulation(task)]
        LAYOUTS[task] = theirs                  # a world is built from the layout in place when it is made
        try:
            sims.append(Simulation(task))
        finally:
            LAYOUTS[task] = ours
        scene, rules, rng = planning_scene(task, args.robot), get_task(task), np.random.default_rng(args.seed)
        wall, sim_s, ok, errors = ([], []), [0.0, 0.0], [0, 0], ([], [])
        done = 0
        bar = tqdm(total=args.transitions, desc=task, unit="transition", file=sys.stderr)
        while done < args.transitions:
            start, actions = random_episode(task, rng, min(args.chain, args.transitions - done))
            sims[0].reset(poses_for_state(task, start), scene.home)
            sims[0].run(build_trajectory([], scene.home))
            state, q = start, scene.home
            for action in actions:
                want, poses = rules.apply(state, action), sims[0].read().poses()
                motion = lower_action(scene, poses, action, q)
                done += 1
                bar.update(1)
                if not motion.ok:
                    break
                asleep = sleeping_objects(scene, motion, poses, SLEEP_MARGIN_M)
                for i in ((0, 1) if done % 2 else (1, 0)):
                    sims[i].reset(poses, q)
                    t0 = time.perf_counter()
                    outcome = sims[i].run(motion.trajectory, asleep)
                    wall[i].append(time.perf_counter() - t0)
                    sim_s[i] += outcome.sim_time_s
                    ok[i] += outcome.state == want
                    moved = next(r for r in outcome.readings if r.index == motion.object_index)
                    if (error := placement_error_m(task, moved)) is not None:
                        errors[i].append(1000 * error)
                if sims[0].read().state != want:     # the episode goes on from the layout's physics' outcome
                    break
                state, q = want, motion.trajectory.q[-1]
        bar.close()
        for physics, i in ((ours, 0), (theirs, 1)):
            print(f"| {task} | {_physics_label(physics)}{' (layout)' if i == 0 else ''} | {done} | "
                  f"{100 * ok[i] / done:.1f} % | {sim_s[i] / sum(wall[i]):.2f} | {_mm(np.median, errors[i])} | "
                  f"{_mm(np.max, errors[i])} |", flush=True)
        ratios.append(f"{task} {sum(wall[1]) / sum(wall[0]):.2f} (per action, median "
                      f"{np.median(np.array(wall[1]) / np.array(wall[0])):.2f})")
    print("\nWall time of the other physics over the layout's, the same actions: " + "; ".join(ratios))
    return 0


def _beside_baseline(baseline: Path, args) -> int:
    """Per task, this script and the baseline's with the same flags (the same episodes: they are drawn from the
    seed), one right after the other; both codes' figures, the median over runs where repeated."""
    from benchmarks.baseline import alternating, run_script, table_row
    flags = [f"--transitions={args.transitions}", f"--chain={args.chain}", f"--seed={args.seed}",
             f"--robot={args.robot}"]
    flags += ([f"--time-step={args.time_step}"] if args.time_step else []) + \
        ([f"--contact={args.contact}"] if args.contact else []) + \
        ([f"--object-modulus={args.object_modulus}"] if args.object_modulus else [])
    codes = {"now": Path(__file__).resolve().parents[1], "before": baseline}
    tasks = args.tasks.split(",")
    rows = {(task, who): [] for task in tasks for who in codes}
    for task, _, who in alternating(tasks, args.repeats):
        rows[task, who].append(table_row(run_script(codes[who], "simulation.py", [*flags, f"--tasks={task}"]), task))
    print(f"Each task alone, this code and {baseline} (its own code, the same episodes), each in a fresh process, "
          f"one after the other, {args.repeats} run(s) each; median over runs:\n")
    print("| task | physics now | transitions | success now / before | real-time factor now / before | ratio | "
          "placement error median mm now / before | max mm now / before |")
    print("|---|---|---|---|---|---|---|---|")
    columns = {"success": 3, "rtf": 4, "median": 5, "max": 6}      # of the table `main` prints
    for task in tasks:
        now, old = ({name: float(np.median([float(r[k].rstrip(" %")) for r in rows[task, who]]))
                     for name, k in columns.items()} for who in codes)
        physics, transitions = rows[task, "now"][0][1:3]
        print(f"| {task} | {physics} | {transitions} | {now['success']:.1f} / {old['success']:.1f} % | "
              f"{now['rtf']:.2f} / {old['rtf']:.2f} | {now['rtf'] / old['rtf']:.2f} | "
              f"{now['median']:.1f} / {old['median']:.1f} | {now['max']:.1f} / {old['max']:.1f} |")
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    import os
    os._exit(code)      # skip OMPL's nanobind exit-time leak report
