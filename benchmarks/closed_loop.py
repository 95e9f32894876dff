"""Closed loop against open loop under injected perturbations, on the same start/goal pairs and fault seeds.

For each task: `--pairs` random start/goal pairs (rendered with the hardest
variation as plain PNGs without text chunks; the task is not named), each
planned twice on the shipped default — open loop (the first plan executed
blindly) and closed loop (re-observe, replan) — with
`--perturb` (someone moves an object after an action, at most
`--perturb-max` times) and `--slip`, seeded per pair so both modes face the
same first faults.  Success = the simulated end state is the true goal (the scorer's truth).

    .venv/bin/python benchmarks/closed_loop.py [--tasks ...] [--pairs 50] [--perturb 0.3] [--slip 0] [--seed 2000]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.plan_success import render             # noqa: E402
from pipeline.plan import PlanRefused, plan            # noqa: E402
from scenes.observe import Renderer                    # noqa: E402
from scenes.rules import TASKS, get_task               # noqa: E402
from tamp.episode import Disturbances                  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--pairs", type=int, default=50)
    parser.add_argument("--perturb", type=float, default=0.3)
    parser.add_argument("--perturb-max", type=int, default=1)
    parser.add_argument("--slip", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=2000)
    args = parser.parse_args()
    print(f"perturb {args.perturb} (at most {args.perturb_max} an episode), slip {args.slip}\n")
    print("| task | pairs | open loop reaches goal | closed loop reaches goal | perturbed episodes | "
          "mean replans (closed) | added wall s per replan |")
    print("|---|---|---|---|---|---|---|")
    for task in args.tasks.split(","):
        rng = np.random.default_rng(args.seed)
        states = get_task(task).states()
        renderer = Renderer(task)
        open_ok = closed_ok = perturbed = refused = 0
        replans, extra, failures = [], [], []
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            for k in tqdm(range(args.pairs), desc=task, unit="pair", file=sys.stderr):
                a, b = rng.choice(len(states), size=2, replace=False)
                s_png = render(renderer, task, states[a], args.seed * 10 + 2 * k, tmp / "s.png", rng)
                g_png = render(renderer, task, states[b], args.seed * 10 + 2 * k + 1, tmp / "g.png", rng)
                docs, walls = {}, {}
                try:
                    for mode in ("open", "closed"):
                        t = time.perf_counter()
                        faults = Disturbances(args.perturb, args.perturb_max, args.slip)
                        docs[mode] = plan(str(s_png), str(g_png), out=tmp / mode, html=False,
                                          seed=args.seed + k, closed_loop=mode == "closed", disturbances=faults,
                                          log=lambda _: None).as_dict()
                        walls[mode] = time.perf_counter() - t
                except PlanRefused:
                    refused += 1
                    continue
                # the scorer's truth: the task recognised and the simulated end is the true goal state
                right = {m: d["task"] == task and d["simulation"]["final_state"] == states[b] for m, d in docs.items()}
                open_ok += right["open"]
                closed_ok += right["closed"]
                if not right["closed"]:
                    failures.append(f"{states[a]} -> {states[b]}: {docs['closed'].get('stop_reason', '?')}")
                perturbed += bool(docs["closed"].get("perturbations"))
                n = docs["closed"]["replans"]
                replans.append(n)
                if n:
                    extra.append((walls["closed"] - walls["open"]) / n)
        done = args.pairs - refused
        print(f"| {task} | {done} | {100 * open_ok / max(done, 1):.1f} % | {100 * closed_ok / max(done, 1):.1f} % | "
              f"{perturbed} | {np.mean(replans) if replans else 0:.2f} | "
              f"{np.median(extra) if extra else float('nan'):.1f} |", flush=True)
        for line in failures:
            print(f"  closed loop failed, {task} {line}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    import os
    os._exit(code)
