"""`plan --no-sim` on hidden pairs seen through camera effects the training never saw, as a user meets it.

For each task: `--pairs` start/goal pairs of random distinct states from fresh seeds, with the task's
hardest variation (a random view an image; 5 distractors on the shelf).  Every pair is planned once per
effect, the effect applied to both images, written as plain image files (no text chunks), planned without
naming the task.  Effects: none; JPEG quality 70 (a .jpg file); Gaussian sensor noise of 4 grey levels;
exposure 0.8x and 1.2x; a shift of up to 6 px (each axis drawn in [-6, 6], the border repeated); a roll of
2 degrees either way; and 640x480 and 1280x720 frames of the same scene (`render --width W --height H`:
the same vertical field of view, so a wider frame shows more at the sides).  Correct = the task is
recognised and the actions, applied by the rules to the true start, reach the true goal; refused = the
planner said it cannot tell (exit 2); wrong = any other plan: the figure that must stay near zero.

    .venv/bin/python benchmarks/camera_effects.py [--tasks ...] [--pairs 40] [--seed 12000] [--out FILE.md]
"""
from __future__ import annotations

import argparse
import re
import sys
from collections import Counter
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

FRAMES = {"640x480": (640, 480), "1280x720": (1280, 720)}


def _warp(rgb: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    import cv2
    h, w = rgb.shape[:2]
    return cv2.warpAffine(rgb, matrix, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def shift(rgb, rng):
    dx, dy = rng.integers(-6, 7, size=2)
    return _warp(rgb, np.float32([[1, 0, dx], [0, 1, dy]]))


def roll(rgb, rng):
    import cv2
    h, w = rgb.shape[:2]
    return _warp(rgb, cv2.getRotationMatrix2D((w / 2, h / 2), float(rng.choice([-2.0, 2.0])), 1.0))


def scale(factor):
    return lambda rgb, rng: np.clip(rgb.astype(np.float32) * factor + 0.5, 0, 255).astype(np.uint8)


def noise(rgb, rng):
    return np.clip(rgb.astype(np.float32) + rng.normal(0, 4.0, rgb.shape) + 0.5, 0, 255).astype(np.uint8)


EFFECTS = {"none": None, "jpeg70": None, "noise4": noise, "exposure0.8": scale(0.8), "exposure1.2": scale(1.2),
           "shift6": shift, "roll2": roll, "640x480": None, "1280x720": None}


def write(path: Path, rgb: np.ndarray, effect: str) -> Path:
    if effect == "jpeg70":
        import cv2
        path = path.with_suffix(".jpg")
        cv2.imwrite(str(path), rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 70])
        return path
    write_png(path, rgb)
    return path


def _reason(message: str) -> str:
    """A refusal's kind: its message without the image's path and the figures."""
    text = re.sub(r"\S*/\S+", "FILE", message)
    return re.sub(r"[-+]?\d[\d.e-]*", "N", text)[:110]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--pairs", type=int, default=40, help="pairs a task, each planned under every effect")
    parser.add_argument("--seed", type=int, default=12000, help="12000 on: seeds no setting was chosen on")
    parser.add_argument("--out", help="also write the Markdown tables here")
    args = parser.parse_args()
    counts = {}                          # (task, effect) -> [correct, refused, wrong]
    reasons = Counter()
    failures = []
    quiet = (lambda _: None)
    t0 = time.perf_counter()
    for task in args.tasks.split(","):
        rng = np.random.default_rng(args.seed)
        rules = get_task(task)
        states, views = rules.states(), rules.views
        renderer = Renderer(task)
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            for k in tqdm(range(args.pairs), desc=f"{task} pairs x {len(EFFECTS)} effects", unit="pair",
                          file=sys.stderr):
                a, b = rng.choice(len(states), size=2, replace=False)
                shots = [(states[i], views[rng.integers(len(views))], args.seed * 10 + 2 * k + n)
                         for n, i in enumerate((a, b))]
                base = [render_seeded(renderer, s, v, seed, HARDEST[task]["distractors"])[0] for s, v, seed in shots]
                for effect, change in EFFECTS.items():
                    paths = []
                    for n, ((state, view, seed), rgb) in enumerate(zip(shots, base)):
                        if effect in FRAMES:
                            w, h = FRAMES[effect]
                            rgb = render_seeded(renderer, state, view, seed, HARDEST[task]["distractors"], h, w)[0]
                        elif change is not None:
                            rgb = change(rgb, rng)
                        paths.append(write(tmp / f"{'sg'[n]}", rgb, effect))
                    cell = counts.setdefault((task, effect), [0, 0, 0])
                    try:
                        doc = plan(str(paths[0]), str(paths[1]), out=tmp / "out", sim=False, html=False,
                                   log=quiet).as_dict()
                    except PlanRefused as refusal:
                        cell[1] += 1
                        reasons[_reason(str(refusal))] += 1
                        continue
                    if doc["task"] == task and reaches(task, states[a], states[b], doc["actions"]):
                        cell[0] += 1
                    else:
                        cell[2] += 1
                        failures.append(f"{task} {effect}: {states[a]} -> {states[b]} planned {doc['task']} "
                                        f"{doc['actions']} (confidence {doc.get('confidence')})")
    lines = [f"{sum(map(sum, counts.values()))} plans: {args.pairs} pairs a task x {len(EFFECTS)} effects, seed "
             f"{args.seed}, shipped defaults, `plan --no-sim`, {time.perf_counter() - t0:.0f} s", "",
             "| effect | plans | correct | refused | wrong |", "|---|---|---|---|---|"]
    for effect in EFFECTS:
        c = np.sum([v for (t, e), v in counts.items() if e == effect], axis=0)
        n = max(int(c.sum()), 1)
        lines.append(f"| {effect} | {int(c.sum())} | {100 * c[0] / n:.1f} % | {100 * c[1] / n:.1f} % | "
                     f"{100 * c[2] / n:.1f} % |")
    total = np.sum(list(counts.values()), axis=0)
    n = max(int(total.sum()), 1)
    lines.append(f"| **all** | {int(total.sum())} | {100 * total[0] / n:.1f} % | {100 * total[1] / n:.1f} % | "
                 f"{100 * total[2] / n:.2f} % |")
    lines += ["", "| task | " + " | ".join(EFFECTS) + " |", "|---" * (len(EFFECTS) + 1) + "|"]
    for task in args.tasks.split(","):
        row = []
        for effect in EFFECTS:
            c = counts.get((task, effect), [0, 0, 0])
            row.append(f"{c[0]}/{c[1]}/{c[2]}")
        lines.append(f"| {task} | " + " | ".join(row) + " |")
    lines += ["", "(per task: correct/refused/wrong)"]
    lines += ["", "Refusals by reason:", ""] + [f"- {n} x {why}" for why, n in reasons.most_common(12)]
    if failures:
        lines += ["", "Wrong plans:", ""] + [f"- {f}" for f in failures[:30]]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        from core.files import atomic_write
        atomic_write(Path(args.out), text.encode())
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    import os
    os._exit(code)
