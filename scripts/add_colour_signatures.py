"""Give a run written before colour signatures were kept (appearance.npz without `colours`) its colour
signatures, from images of its training split or, when those are gone, of a fresh collection with the same
settings; the layout signatures stay as they are.  The run's manifest is signed again.

    .venv/bin/python scripts/add_colour_signatures.py RUN TRAIN_SPLIT
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from learning.dataset import load_pairs      # noqa: E402
from learning.nodes import colour_signature  # noqa: E402
from learning.run import load_run, write_manifest   # noqa: E402


def main() -> int:
    run, split = Path(sys.argv[1]), Path(sys.argv[2])
    load_run(run)                                             # whole and ours before we touch it
    data = load_pairs(split)
    mine, theirs = json.loads((run / "meta.json").read_text()), data.meta
    same = [k for k in ("task", "views", "different_views", "distractors", "image_size") if mine.get(k) != theirs.get(k)]
    if same:
        raise SystemExit(f"{split} is not collected with the run's settings: {', '.join(same)} differ")
    import cv2
    with np.load(run / "appearance.npz", allow_pickle=False) as f:
        arrays = dict(f)
    rng = np.random.default_rng(0)
    pick = sorted(rng.choice(len(data.paths), size=min(len(arrays["signatures"]), len(data.paths)), replace=False))
    arrays["colours"] = np.stack([colour_signature(cv2.imread(str(split / data.paths[i]))[:, :, ::-1]) for i in pick])
    np.savez_compressed(run / "appearance.npz", **arrays)
    write_manifest(run)
    print(f"{run}: {len(pick)} colour signatures from {split}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
