"""`plan` over random start/goal pairs per task on the shipped defaults, as a user meets it.

For each task: `--pairs` start/goal pairs of random distinct states rendered
from fresh seeds with the hardest variation (random view; 5 distractors on
the shelf), written as plain PNGs (no text chunks) and planned without
naming the task: the planner sees pixels only, and recognising the task is
part of the figure.  The true states stay with this scorer.  The first
`--sim-pairs` pairs are planned with simulation, the rest without.
Success = the actions, applied to the true start by the task rules, are all
legal and reach the true goal (with simulation also: the verdict is
success).  Refusals: of the in-distribution pairs, and of `--junk` noise /
blank / other-task images (each must be refused).  Prints Markdown tables.

    .venv/bin/python benchmarks/plan_success.py [--tasks ...] [--pairs 400] [--sim-pairs 100] [--junk 30] [--seed 7000]
        [--without-head]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.demo import HARDEST                     # noqa: E402
from pipeline.plan import PlanRefused, plan          # noqa: E402
from scenes.images import write_png                  # noqa: E402
from scenes.observe import Renderer, render_seeded   # noqa: E402
from scenes.rules import TASKS, get_task, reaches   # noqa: E402


def render_rgb(renderer, task, state, seed, rng):
    """`state` from a random view of the task's hardest variation, as the benchmark's pairs are drawn."""
    view = get_task(task).views[rng.integers(len(get_task(task).views))]
    return render_seeded(renderer, state, view, seed, HARDEST[task]["distractors"])[0]


def uniform_renders(task: str, n: int, seed: int) -> tuple[list, list]:
    """n renders of states drawn uniformly (each from a random view), and the states: a val set drawn as the
    benchmark draws its pairs (a split collected by random actions visits some states far more than others)."""
    rng = np.random.default_rng(seed)
    every = get_task(task).states()
    renderer = Renderer(task)
    states = [every[k] for k in rng.integers(len(every), size=n)]
    return [render_rgb(renderer, task, s, seed * 10 + k, rng) for k, s in enumerate(states)], states


def render(renderer, task, state, seed, path, rng):
    """A plain PNG of `state` from a random view: no text chunks (the planner gets pixels only)."""
    write_png(path, render_rgb(renderer, task, state, seed, rng))
    return path


def junk_images(folder: Path, task: str, n: int, rng) -> list[Path]:
    from PIL import Image
    others = [t for t in TASKS if t != task]
    paths = []
    for k in range(n):
        path = folder / f"junk{k}.png"
        kind = k % 3
        if kind == 0:
            Image.fromarray(rng.integers(0, 256, (256, 256, 3), dtype=np.uint8)).save(path)
        elif kind == 1:
            Image.fromarray(np.full((256, 256, 3), int(rng.integers(0, 256)), np.uint8)).save(path)
        else:
            other = others[k % len(others)]
            states = get_task(other).states()
            render(Renderer(other), other, states[rng.integers(len(states))], 50000 + k, path, rng)
        paths.append(path)
    return paths


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--pairs", type=int, default=400)
    parser.add_argument("--sim-pairs", type=int, default=100)
    parser.add_argument("--junk", type=int, default=30)
    parser.add_argument("--seed", type=int, default=7000, help="7000 on: seeds no setting was chosen on")
    parser.add_argument("--without-head", action="store_true",
                        help="read images by the margin alone, as before the occupancy head (the figure beside)")
    args = parser.parse_args()
    if args.without_head:
        from core import defaults
        defaults.MIN_CELL_CONFIDENCE = float("inf")      # the head is never sure: pipeline.plan.settle's old rule
    t0 = time.perf_counter()
    subprocess.run([sys.executable, str(ROOT / "cli.py"), "tasks"], capture_output=True, check=True)
    startup = time.perf_counter() - t0
    rows = []
    quiet = (lambda _: None)
    for task in args.tasks.split(","):
        rng = np.random.default_rng(args.seed)
        states = get_task(task).states()
        renderer = Renderer(task)
        ok = refused = sim_ok = sim_n = recognised = 0
        plan_s, sim_s, lengths, sim_lengths, failures = [], [], [], [], []
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            bar = tqdm(range(args.pairs), desc=f"{task} plan", unit="pair", file=sys.stderr)
            for k in bar:
                # running figures, so that a cut-short run still tells them
                bar.set_postfix(ok=ok, refused=refused, sim=f"{sim_ok}/{sim_n}",
                                sim_s=f"{np.median(sim_s):.1f}" if sim_s else "-", refresh=False)
                a, b = rng.choice(len(states), size=2, replace=False)
                s_png = render(renderer, task, states[a], args.seed * 10 + 2 * k, tmp / "s.png", rng)
                g_png = render(renderer, task, states[b], args.seed * 10 + 2 * k + 1, tmp / "g.png", rng)
                simulate = k < args.sim_pairs
                t = time.perf_counter()
                try:
                    doc = plan(str(s_png), str(g_png), out=tmp / "out", sim=simulate, html=False,
                               log=quiet).as_dict()
                except PlanRefused as e:
                    refused += 1
                    failures.append(f"refused {states[a]} -> {states[b]}: {e}")
                    continue
                dt = time.perf_counter() - t
                recognised += doc["task"] == task
                good = doc["task"] == task and reaches(task, states[a], states[b], doc["actions"])
                ok += good
                if not good:
                    failures.append(f"wrong plan {states[a]} -> {states[b]}: {doc['actions']}")
                if simulate:
                    sim_n += 1
                    success = good and doc["verdict"] == "success"
                    sim_ok += success
                    sim_s.append(dt)
                    sim_lengths.append(len(doc["actions"]))
                    if good and not success:
                        failures.append(f"simulation {states[a]} -> {states[b]}: "
                                        f"{doc['stop_reason']} {[p['why'] for p in doc['paths_tried']]}")
                else:
                    plan_s.append(dt)
                    lengths.append(len(doc["actions"]))
            junk = junk_images(tmp, task, args.junk, rng)
            junk_refused = 0
            for k, path in enumerate(junk):
                start = render(renderer, task, states[k % len(states)], 90000 + k, tmp / "js.png", rng)
                try:
                    plan(str(start), str(path), out=tmp / "out", sim=False, log=quiet)
                except PlanRefused:
                    junk_refused += 1
        median_len = int(np.median(lengths)) if lengths else 0
        at_median = [t for t, n in zip(plan_s, lengths) if n == median_len] or plan_s
        sim_median_len = int(np.median(sim_lengths)) if sim_lengths else 0
        sim_at_median = [t for t, n in zip(sim_s, sim_lengths) if n == sim_median_len] or sim_s
        rows.append((task, args.pairs, ok, refused, recognised, sim_n, sim_ok, args.junk, junk_refused, median_len,
                     float(np.median(at_median)) if at_median else float("nan"), sim_median_len,
                     float(np.median(sim_at_median)) if sim_at_median else float("nan")))
        for line in failures[:8]:
            print(f"  {task}: {line}", file=sys.stderr)
    print("| task | pairs | plan success (rules) | refused | task recognised (of planned) | simulated | sim success | "
          "junk refused | median length | s per plan, no sim | median length (sim) | s per plan with sim |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (task, n, ok, ref, rec, sn, sok, nj, jr, ml, ts, sml, tss) in rows:
        print(f"| {task} | {n} | {100 * ok / n:.1f} % | {100 * ref / n:.1f} % | {100 * rec / max(n - ref, 1):.1f} % | {sn} | "
              f"{100 * sok / max(sn, 1):.1f} % | {100 * jr / max(nj, 1):.0f} % | {ml} | {ts:.2f} | {sml} | {tss:.1f} |")
    print(f"\nprocess start-up (`cli.py tasks`): {startup:.2f} s")
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    import os
    os._exit(code)
