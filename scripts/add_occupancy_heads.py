"""Give run folders trained before the occupancy head one, trained as `train` now trains it, and sign them again.

The head learns each cell's occupancy from the record labels of the run's own training images
(learning/occupancy.py; no state labels).  A run keeps its training split's path relative to itself;
where that split has moved, name it.  The shipped defaults got theirs with
    .venv/bin/python scripts/add_occupancy_heads.py models/box_manipulation DATA/bm_st/train
    (and models/box_stacking DATA/bs_d/train, models/shelf_arrangement DATA/sa_5d/train; DATA as
    scripts/make_default_runs.sh collects it)
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learning.dataset import load_pairs, resolve_split   # noqa: E402
from learning.run import checked_config, training_split, write_manifest   # noqa: E402
from learning.train import fit_occupancy_head, pick_device, record_cell_labels   # noqa: E402


def add_head(run: Path, split: Path | None) -> dict:
    config, _ = checked_config(run)                     # ours, whole and unchanged
    split = resolve_split(str(split or training_split(run, config)))
    pairs = load_pairs(split)
    if pairs.meta.get("task") != config["task"]:
        raise SystemExit(f"{split} is of task {pairs.meta.get('task')}, the run of {config['task']}")
    recorded = np.load(run / "encodings.npz", allow_pickle=False)["images"]
    if list(recorded) != list(pairs.paths):
        raise SystemExit(f"{split} is not the split {run} was trained on (its images differ)")
    labels = record_cell_labels(pairs)
    seed = int(config["hyperparameters"]["seed"])
    head, info = fit_occupancy_head(pairs, labels, seed, pick_device(config["hyperparameters"]["device"]))
    head.save(run)
    config["hyperparameters"]["occupancy_head"] = True
    config["occupancy_head"] = info
    (run / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    write_manifest(run)
    return info


def main(argv: list[str]) -> int:
    if len(argv) not in (1, 2):
        sys.exit(__doc__)
    info = add_head(Path(argv[0]), Path(argv[1]) if len(argv) == 2 else None)
    print(f"{argv[0]}: occupancy head trained in {info['train_seconds']:.0f} s; manifest signed again")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
