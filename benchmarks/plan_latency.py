"""`plan` as a user meets it: the whole process, timed from outside, with and without the simulation.

Fresh pairs a task (each task's hardest variation, random views, no text chunks), each planned by a new
`cli.py plan` process, with `--no-sim --json` and then with the simulation (`--no-html --json`). Prints per
task the median wall time, and for the simulated plans the target (a quarter of the simulated motion plus
1 s), beside the same commands run by `--baseline DIR` (a checkout of the code before, with its own
.venv) on the same images in the same run.

    .venv/bin/python benchmarks/plan_latency.py [--pairs 5] [--seed 16000] [--baseline /tmp/old] [--repeats 1]
        [--tasks ...]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.baseline import alternating        # noqa: E402
from benchmarks.plan_success import render          # noqa: E402
from scenes.observe import Renderer                 # noqa: E402
from scenes.rules import TASKS, get_task, reaches   # noqa: E402


def timed_plan(code: Path, start: Path, goal: Path, out: Path, sim: bool) -> tuple[float, dict | None]:
    """Wall seconds of one whole `plan` process of the checkout `code`, and its plan.json (None: refused)."""
    args = [str(code / ".venv/bin/python"), str(code / "cli.py"), "plan", "--start", str(start), "--goal",
            str(goal), "--out", str(out), "--json"] + (["--no-html"] if sim else ["--no-sim"])
    t0 = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, cwd=code)
    wall = time.perf_counter() - t0
    try:
        return wall, json.loads(proc.stdout) if proc.returncode in (0, 3) else None
    except ValueError:
        return wall, None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--seed", type=int, default=16000)
    parser.add_argument("--baseline", help="a checkout of the code before (with .venv), timed on the same images")
    parser.add_argument("--repeats", type=int, default=1, help="runs of each code a pair (with --baseline: "
                        "the codes one after the other, the first alternating)")
    args = parser.parse_args()
    codes = {"now": ROOT} | ({"before": Path(args.baseline).resolve()} if args.baseline else {})
    order = list(alternating(list(range(args.pairs)), args.repeats))
    rows = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for task in args.tasks.split(","):
            rng = np.random.default_rng(args.seed)
            states = get_task(task).states()
            renderer = Renderer(task)
            times = {(who, sim): [] for who in codes for sim in (False, True)}
            motion, correct = [], 0
            for k in tqdm(range(args.pairs), desc=task, unit="pair", file=sys.stderr):
                a, b = rng.choice(len(states), size=2, replace=False)
                start = render(renderer, task, states[a], args.seed * 10 + 2 * k, tmp / f"{task}{k}s.png", rng)
                goal = render(renderer, task, states[b], args.seed * 10 + 2 * k + 1, tmp / f"{task}{k}g.png", rng)
                for _, r, who in (step for step in order if step[0] == k and step[2] in codes):
                    for sim in (False, True):
                        wall, doc = timed_plan(codes[who], start, goal, tmp / f"{who}{task}{k}{r}{sim}", sim)
                        times[who, sim].append(wall)
                        if who == "now" and sim and doc is not None:
                            motion.append(sum(m["duration_s"] for m in doc["motion"]))
                            correct += reaches(task, states[a], states[b], doc["actions"]) and doc["verdict"] == "success"
            rows.append((task, times, motion, correct))
    beside = ", the codes one after the other (the first alternating)" if args.baseline else ""
    print(f"{args.pairs} pairs a task (seed {args.seed}), {args.repeats} run(s) of each code a pair, one process "
          f"each{beside}; median wall seconds")
    print("| task | --no-sim now | before | ratio | target | with simulation now | before | ratio | "
          "target (motion / 4 + 1 s) | simulated motion s | plans correct |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for task, times, motion, correct in rows:
        med = {key: float(np.median(v)) for key, v in times.items()}
        before = (lambda sim: med.get(("before", sim), float("nan")))
        target = float(np.median(motion)) / 4 + 1 if motion else float("nan")
        print(f"| {task} | {med['now', False]:.2f} | {before(False):.2f} | {med['now', False] / before(False):.2f} | "
              f"0.60 | {med['now', True]:.2f} | {before(True):.2f} | {med['now', True] / before(True):.2f} | "
              f"{target:.2f} | {np.median(motion) if motion else float('nan'):.1f} | {correct}/{len(times['now', True])} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
