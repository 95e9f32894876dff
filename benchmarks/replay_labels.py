"""A shipped run's training labels without its images, for evaluation: replay the collection episode.

`collect` plans its whole episode (states, actions, views, seeds) from the seed before rendering, so the
training split's pairs.jsonl — with its true states, which only scorers read — can be rebuilt without
rendering 20000 images.  Checked against the run: the same number of action pairs and the same (i, j, s)
rows as its encodings.npz.  Writes OUT/train/pairs.jsonl, for `roadmap_sweep.py ... --train OUT/train`.

    .venv/bin/python benchmarks/replay_labels.py RUN --seed 11 --views top,side [--different-views]
        [--distractors 5] --out OUT
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from learning.collect import CollectConfig, plan_episode, split_seed       # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--seed", type=int, required=True, help="the dataset's collect --seed")
    p.add_argument("--views", required=True)
    p.add_argument("--different-views", action="store_true")
    p.add_argument("--distractors", type=int, default=0)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    run = Path(args.run)
    meta = json.loads((run / "meta.json").read_text())
    cfg = CollectConfig(task=meta["task"], views=tuple(args.views.split(",")), different_views=args.different_views,
                        pairs=meta["counts"]["tuples"], distractors=args.distractors, seed=args.seed)
    _, tuples = plan_episode(cfg, cfg.pairs, split_seed(args.seed, "train"))
    n_action = sum(t["s"] == 0 for t in tuples)
    enc = np.load(run / "encodings.npz", allow_pickle=False)
    index = {str(q): k for k, q in enumerate(enc["images"])}
    same = n_action == meta["counts"]["action_pairs"] and len(tuples) == len(enc["pairs"]) and all(
        index.get(t["i"]) == i and index.get(t["j"]) == j and t["s"] == s for t, (i, j, s) in zip(tuples, enc["pairs"]))
    if not same:
        print("error: the replayed episode does not match the run (other seed, views or settings?)", file=sys.stderr)
        return 2
    out = Path(args.out) / "train"
    out.mkdir(parents=True, exist_ok=True)
    (out / "pairs.jsonl").write_text("".join(json.dumps(t) + "\n" for t in tuples))
    print(f"{meta['task']}: {len(tuples)} tuples ({n_action} action pairs) replayed, matching {run}; {out / 'pairs.jsonl'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
