"""Which task `plan` recognises in renders of uniformly drawn states, seen through camera effects.

For each task: `--render` states drawn uniformly (a random view an image, the task's hardest variation, as
benchmarks/plan_success.py draws them), each as rendered and through every effect of
benchmarks/camera_effects.py (JPEG 70, noise, exposure, shift, roll, 640x480 and 1280x720 frames), written as
files and read as `plan` reads them.  Each image is recognised (pipeline/choose_run.decide_task) at every
candidate core.defaults.TASK_TIE in `--ties` and TASK_COLOUR_RATIO in `--ratios`: right, refused or
wrong.  Choose on val seeds; report on fresh ones.

    .venv/bin/python benchmarks/task_recognition.py [--render 1200] [--seed 4100] [--ties 1,1.25,1.5,2] [--ratios 1,1.2]
        [--tasks box_manipulation]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.camera_effects import EFFECTS, FRAMES, write     # noqa: E402
from core import defaults                                        # noqa: E402
from core.errors import Refused                                  # noqa: E402
from pipeline.choose_run import decide_task, load_planning_run, shipped_defaults, task_evidence  # noqa: E402
from pipeline.demo import HARDEST                                # noqa: E402
from pipeline.observation import read_observation               # noqa: E402
from scenes.observe import Renderer, render_seeded               # noqa: E402
from scenes.rules import get_task                                # noqa: E402


def observations(task: str, n: int, seed: int, tmp: Path):
    """(effect, which render, image as `plan` reads it) for n renders, one at a time (a 1280x720 frame is
    large)."""
    rng = np.random.default_rng(seed)
    rules, renderer = get_task(task), Renderer(task)
    for k in tqdm(range(n), desc=f"{task} renders x {len(EFFECTS)} effects", unit="state", file=sys.stderr):
        state = rules.states()[rng.integers(len(rules.states()))]
        view, shot = rules.views[rng.integers(len(rules.views))], seed * 10 + k
        base = render_seeded(renderer, state, view, shot, HARDEST[task]["distractors"])[0]
        for effect, change in EFFECTS.items():
            if effect in FRAMES:
                w, h = FRAMES[effect]
                rgb = render_seeded(renderer, state, view, shot, HARDEST[task]["distractors"], h, w)[0]
            else:
                rgb = base if change is None else change(base, rng)
            yield effect, f"{k} {state} {view}", read_observation(write(tmp / f"{effect}", rgb, effect), "start")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--render", type=int, default=1200, help="states a task")
    p.add_argument("--seed", type=int, default=4100, help="4100: val; 20000 on: fresh")
    p.add_argument("--ties", default=str(defaults.TASK_TIE))
    p.add_argument("--ratios", default=str(defaults.TASK_COLOUR_RATIO))
    p.add_argument("--tasks", help="only these tasks' renders (every shipped run still competes)")
    args = p.parse_args()
    runs = [load_planning_run(f) for f in shipped_defaults()]
    cases = [(float(t), float(r)) for t in args.ties.split(",") for r in args.ratios.split(",")]
    print(f"{args.render} renders a task, seed {args.seed}, shipped defaults; cells: right / refused / wrong\n")
    print("| task | effect | " + " | ".join(f"tie {t}, ratio {r}" for t, r in cases) + " |")
    print("|---|---|" + "---|" * len(cases))
    totals = np.zeros((len(cases), 3), int)
    with tempfile.TemporaryDirectory() as tmp:
        for run in [r for r in runs if not args.tasks or r.task in args.tasks.split(",")]:
            counts = {effect: np.zeros((len(cases), 3), int) for effect in EFFECTS}
            for effect, which, obs in observations(run.task, args.render, args.seed, Path(tmp)):
                evidence = task_evidence(obs, runs)          # once: the rule is cheap, the distances are not
                for c, case in enumerate(cases):
                    defaults.TASK_TIE, defaults.TASK_COLOUR_RATIO = case
                    try:
                        seen = decide_task(evidence, runs, "the image")
                        counts[effect][c, 0 if seen == run.task else 2] += 1
                        verdict = None if seen == run.task else f"read as {seen}"
                    except Refused as refusal:
                        counts[effect][c, 1] += 1
                        verdict = f"refused: {refusal}"[:90]
                    if verdict and c == 0:       # the first case's failures, with the evidence (to stderr)
                        colour = [x if x is None else round(x, 2) for x in evidence["colour"]]
                        print(f"  {run.task} {effect} image {which}: {verdict}; layout / nearest "
                              f"{np.round(evidence['layout'] / evidence['layout'].min(), 2)}, within spread "
                              f"{evidence['known'].astype(int)}, colour {colour}", file=sys.stderr)
            for effect, count in counts.items():
                totals += count
                print(f"| {run.task} | {effect} | " + " | ".join(" / ".join(map(str, row)) for row in count) + " |",
                      flush=True)
    print("| all | all | " + " | ".join(" / ".join(map(str, row)) for row in totals) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
