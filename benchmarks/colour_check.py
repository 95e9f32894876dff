"""The colour check of `plan` (pipeline/choose_run.check_colours) on a dataset split: what it refuses.

For each RUN=SPLIT pair: the first `--images` images of the split, as they are and as a camera or a
careless user would change them; prints the share refused per change.  Camera changes (JPEG 70, noise,
0.8 exposure) should pass, colour changes (greyscale, red and blue swapped, hue turned 30 degrees) should
be refused.  Choose the check's settings on a val split; report on a holdout.  `--margins` prints the shares
at each candidate core.defaults.COLOUR_MARGIN; `--render N --seed S` reads N renders of uniformly drawn states
of the run's task (its hardest variation, as benchmarks/plan_success.py draws them) instead of a split.

    .venv/bin/python benchmarks/colour_check.py models/box_manipulation=DATA/bm/val [...] [--images 120]
        [--margins 1.15,1.3,1.5]
    .venv/bin/python benchmarks/colour_check.py models/box_stacking=- --render 3000 --seed 4100
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.plan_success import uniform_renders                 # noqa: E402
from core import defaults                                            # noqa: E402
from core.errors import Refused                                      # noqa: E402
from learning.dataset import load_pairs                              # noqa: E402
from pipeline.choose_run import check_colours, load_planning_run     # noqa: E402
from pipeline.observation import Observation                         # noqa: E402


def _hue(rgb, degrees):
    import cv2
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    hsv[:, :, 0] = (hsv[:, :, 0].astype(int) + degrees // 2) % 180
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def _jpeg(rgb):
    import cv2
    _, buffer = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 70])
    return np.ascontiguousarray(cv2.imdecode(buffer, cv2.IMREAD_COLOR)[:, :, ::-1])


CHANGES = {
    "as rendered": lambda x: x,
    "JPEG 70": _jpeg,
    "noise sigma 8": lambda x: np.clip(x + np.random.default_rng(1).normal(0, 8, x.shape), 0, 255).astype(np.uint8),
    "exposure 0.8": lambda x: np.clip(x * 0.8, 0, 255).astype(np.uint8),
    "greyscale": lambda x: np.repeat((x @ [0.299, 0.587, 0.114]).astype(np.uint8)[:, :, None], 3, 2),
    "red-blue swapped": lambda x: np.ascontiguousarray(x[:, :, ::-1]),
    "hue +30": lambda x: _hue(x, 30),
    "hue -30": lambda x: _hue(x, -30),
    "inverted": lambda x: 255 - x,
    "green dropped": lambda x: np.ascontiguousarray(x * np.array([1, 0, 1], np.uint8)),
}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("pairs", nargs="+", help="RUN=SPLIT_FOLDER")
    p.add_argument("--images", type=int, default=120)
    p.add_argument("--margins", default=str(defaults.COLOUR_MARGIN))
    p.add_argument("--render", type=int, default=0, help="N renders of uniformly drawn states instead of the split")
    p.add_argument("--seed", type=int, default=4100)
    args = p.parse_args()
    margins = [float(m) for m in args.margins.split(",")]
    print("| run | images | margin | " + " | ".join(CHANGES) + " |")
    print("|---|---|---|" + "---|" * len(CHANGES))
    for pair in args.pairs:
        run_path, split = pair.split("=", 1)
        run = load_planning_run(run_path)
        images = uniform_renders(run.task, args.render, args.seed)[0] if args.render else _split(split, args.images)
        refused = {m: dict.fromkeys(CHANGES, 0) for m in margins}
        for rgb in tqdm(images, desc=run.task, unit="image", file=sys.stderr):
            for change, f in CHANGES.items():
                seen = Observation("image", np.ascontiguousarray(f(rgb)))
                for margin in margins:
                    defaults.COLOUR_MARGIN = margin
                    try:
                        check_colours(seen, run, "start")
                    except Refused:
                        refused[margin][change] += 1
        source = f"{len(images)} renders (seed {args.seed})" if args.render else f"{len(images)} of {split}"
        for margin in margins:
            print(f"| {Path(run_path).name} | {source} | {margin} | "
                  + " | ".join(f"{100 * refused[margin][c] / len(images):.1f} %" for c in CHANGES) + " |", flush=True)
    return 0


def _split(split: str, n: int) -> list:
    import cv2
    return [np.ascontiguousarray(cv2.imread(str(Path(split) / name), cv2.IMREAD_COLOR)[:, :, ::-1])
            for name in load_pairs(split).paths[:n]]


if __name__ == "__main__":
    sys.exit(main())
