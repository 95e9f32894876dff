"""The colour check of `plan` (pipeline/choose_run.check_colours) on a dataset split: what it refuses.

For each RUN=SPLIT pair: the first `--images` images of the split, as they are and as a camera or a
careless user would change them; prints the share refused per change.  Camera changes (JPEG 70, noise,
0.8 exposure) should pass, colour changes (greyscale, red and blue swapped, hue turned 30 degrees) should
be refused.  Choose the check's settings on a val split; report on a holdout.

    .venv/bin/python benchmarks/colour_check.py models/box_manipulation=DATA/bm/val [...] [--images 120]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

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
}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("pairs", nargs="+", help="RUN=SPLIT_FOLDER")
    p.add_argument("--images", type=int, default=120)
    args = p.parse_args()
    import cv2
    print("| run | split | images | " + " | ".join(CHANGES) + " |")
    print("|---|---|---|" + "---|" * len(CHANGES))
    for pair in args.pairs:
        run_path, split = pair.split("=", 1)
        run = load_planning_run(run_path)
        data = load_pairs(split)
        paths = data.paths[:args.images]
        refused = dict.fromkeys(CHANGES, 0)
        for name in paths:
            rgb = np.ascontiguousarray(cv2.imread(str(Path(split) / name), cv2.IMREAD_COLOR)[:, :, ::-1])
            for change, f in CHANGES.items():
                try:
                    check_colours(Observation(name, np.ascontiguousarray(f(rgb))), run, "start")
                except Refused:
                    refused[change] += 1
        print(f"| {Path(run_path).name} | {split} | {len(paths)} | "
              + " | ".join(f"{100 * refused[c] / len(paths):.0f} %" for c in CHANGES) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
