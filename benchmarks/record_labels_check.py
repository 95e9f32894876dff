"""How much of each training image the robot's action records settle, and whether it is right.

For each dataset split given: the share of (image, cell) occupancies `learning.record_labels` settles, the share
of images whose every cell is settled, the occupancies told apart, and the settled cells that disagree with the
true states of pairs.jsonl (read here for scoring only).

    .venv/bin/python benchmarks/record_labels_check.py DATA/train [DATA2/train ...]
"""
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from learning.dataset import load_pairs                              # noqa: E402
from learning.metrics import load_states                            # noqa: E402
from learning.record_labels import cell_labels, summary            # noqa: E402
from scenes.rules import get_task                                     # noqa: E402

print("| split | tuples | cells settled | images settled | occupancies told apart | settled cells wrong |")
print("|---|---|---|---|---|---|")
for split in sys.argv[1:]:
    pairs = load_pairs(split)
    truth = load_states(pairs.root)
    labels = cell_labels(pairs.pairs, pairs.actions, len(pairs.paths), get_task(pairs.meta["task"]).n_cells)
    true = np.array([[int(c) for c in truth[p]] for p in pairs.paths])
    known = labels >= 0
    s = summary(labels)
    print(f"| {split} | {len(pairs.pairs)} | {100 * s['cells_known']:.1f} % | {100 * s['images_known']:.1f} % | "
          f"{s['states_seen']} | {int((labels[known] != true[known]).sum())} |")
