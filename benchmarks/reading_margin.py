"""Choose how `plan` settles an image's node on a validation split, under camera effects.

For every image of the split and each camera effect of `benchmarks/camera_effects.py` that applies to a
square image (JPEG 70, noise 4, exposure 0.8x / 1.2x, shift up to 6 px, roll 2 degrees), the run reads the
image: its nearest roadmap node, and the margin 1 - d(nearest) / d(second nearest).  For each candidate
floor it prints the share of images accepted with the wrong node's state (a wrong plan in the making) and
the share refused.  Where the run has an occupancy head, a second table does the same for `plan`'s own
rule (`pipeline.plan.settle`: the margin, and the head's cells where it is sure) at each candidate cell
confidence and head reach (`--reaches`, core.defaults.CELLS_RADIUS_REACH), the margin floor fixed at `--margin`.  The true states come from the split's pairs.jsonl and
serve the scoring only.  With `--render N` the images are instead N renders of states drawn uniformly, from
the task's hardest variation, as `benchmarks/plan_success.py` draws its pairs (seeds from `--seed`; DATA is
then ignored): a split collected by random actions visits some states far more than others.

    .venv/bin/python benchmarks/reading_margin.py RUN DATA [--split val] [--floors 0,0.1,0.2,0.3,0.4,0.5]
        [--render N --seed S]
        [--confidences 0.5,0.8,0.9] [--reaches 2] [--margin 0.3]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.camera_effects import EFFECTS      # noqa: E402
from benchmarks.plan_success import uniform_renders   # noqa: E402
from learning.dataset import load_images, load_pairs   # noqa: E402
from learning.metrics import load_states                # noqa: E402
from learning.run import load_planning_run           # noqa: E402
from learning.reading import read_images            # noqa: E402


def jpeg(rgb, rng):
    import cv2
    ok, data = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 70])
    return cv2.imdecode(data, cv2.IMREAD_COLOR)[:, :, ::-1]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("data")
    p.add_argument("--split", default="val")
    p.add_argument("--floors", default="0,0.1,0.2,0.3,0.4,0.5")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--render", type=int, default=0, help="N renders of uniformly drawn states instead of the split")
    p.add_argument("--confidences", default="0.5,0.8,0.9")
    p.add_argument("--reaches", default="2")
    p.add_argument("--margin", type=float, default=0.3)
    args = p.parse_args()
    run = load_planning_run(args.run)
    images, states = uniform_renders(run.task, args.render, args.seed) if args.render else _split(Path(args.data) / args.split)
    believed = [n["believed_state"] for n in run.nodes]
    effects = {"none": None, "jpeg70": jpeg, **{name: f for name, f in EFFECTS.items() if f is not None}}
    floors = [float(x) for x in args.floors.split(",")]
    rng = np.random.default_rng(args.seed)
    print(f"{run.task}, {f'seed {args.seed} renders' if args.render else args.split}: {len(images)} images; per effect and floor: wrong-and-accepted % / refused %")
    print("| effect | " + " | ".join(f"floor {f}" for f in floors) + " |")
    print("|---" * (len(floors) + 1) + "|")
    confidences = [(float(c), float(r)) for c in args.confidences.split(",") for r in args.reaches.split(",")]
    ruled = {c: [] for c in confidences}
    for name, change in effects.items():
        seen = np.stack([change(rgb, rng) if change else rgb for rgb in images])
        z = run.encode(list(seen))
        nodes = [run.roadmap.nearest(zk) for zk in z]
        margins = np.array([run.roadmap.margin(zk) for zk in z])
        far = np.array([d > run.roadmap.radius[k] for k, d in nodes])
        right = np.array([believed[k] == s for (k, _), s in zip(nodes, states)])
        cells = []
        for floor in floors:
            refused = far | (margins < floor)
            cells.append(f"{100 * np.mean(~refused & ~right):.2f} / {100 * np.mean(refused):.1f}")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
        if run.occupancy is not None:
            readings = read_images(run, z, list(seen))
            for confidence in confidences:
                ruled[confidence].append((name, _score_rule(readings, believed, states, confidence, args.margin)))
    if run.occupancy is not None:
        print(f"\nplan's rule (pipeline.plan.settle), margin floor {args.margin}: wrong-and-accepted % / refused %")
        print("| effect | " + " | ".join(f"confidence {c}, reach {r}" for c, r in confidences) + " | ")
        print("|---" * (len(confidences) + 1) + "|")
        for k, (name, _) in enumerate(ruled[confidences[0]]):
            print(f"| {name} | " + " | ".join(f"{ruled[c][k][1][0]:.2f} / {ruled[c][k][1][1]:.2f}" for c in confidences)
                  + " |")
        print("| all | " + " | ".join(f"{np.mean([r[1][0] for r in ruled[c]]):.3f} / "
                                      f"{np.mean([r[1][1] for r in ruled[c]]):.2f}" for c in confidences) + " |")
    return 0


def _split(split: Path) -> tuple:
    pairs = load_pairs(split)
    truth = load_states(split)
    return load_images(pairs, 256), [truth[q] for q in pairs.paths]


def _score_rule(readings: list, believed: list, states: list, confidence: tuple, margin: float) -> tuple:
    from core import defaults
    from learning.reading import settled_readings
    (defaults.MIN_CELL_CONFIDENCE, defaults.CELLS_RADIUS_REACH), defaults.MIN_READING_MARGIN = confidence, margin
    wrong = refused = 0
    for read, state in zip(settled_readings(readings, believed), states):
        if read is None or read["distance"] > read["radius"] * read.get("reach", 1.0):
            refused += 1
        elif believed[read["node"]] != state:
            wrong += 1
    return 100 * wrong / len(states), 100 * refused / len(states)


if __name__ == "__main__":
    sys.exit(main())
