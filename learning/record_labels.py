"""Each training image's cell occupancy, read off the robot's own action records — no state labels.

The collecting robot records what it did between two pictures: an action
(pick cell a, place cell b) or nothing that changes the state (a similar
pair).  That is evidence about the cells:

- before an action cell a is occupied and cell b empty, after it the reverse;
- every other cell is the same in both pictures, and so is every cell of a
  similar pair (the task rules: an action moves one object).

Each (image, cell) is a variable; the second rule makes variables equal, the
first gives them values.  A group of equal variables takes the value its
evidence gives, or stays unknown (-1) when it has none or when its evidence
contradicts itself (a record that does not fit, e.g. a failed grasp).  On a
chained collection every cell is touched sooner or later, so most images end
with their whole occupancy known: the encoder learns which images show the
same state, and which surely do not, without anyone labelling one.
"""
from __future__ import annotations

import numpy as np

UNKNOWN = -1


def cell_labels(pairs: np.ndarray, actions: np.ndarray, n_images: int, n_cells: int) -> np.ndarray:
    """(n_images, n_cells) int8: 1 occupied, 0 empty, -1 unknown.

    pairs: (M, 3) image i, image j, s (1 similar, 0 action); actions: (M, 2) pick, place (-1 for similar).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    pairs, actions = np.asarray(pairs, dtype=np.int64), np.asarray(actions, dtype=np.int64)
    n_vars = n_images * n_cells
    cells = np.arange(n_cells)
    i, j = pairs[:, 0], pairs[:, 1]
    touched = (cells[None, :] == actions[:, :1]) | (cells[None, :] == actions[:, 1:2])    # (M, C)
    keep = ~touched                                           # similar pairs touch nothing (-1)
    rows = (i[:, None] * n_cells + cells[None, :])[keep]
    cols = (j[:, None] * n_cells + cells[None, :])[keep]
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n_vars, n_vars))
    _, group = connected_components(graph, directed=False)
    act = pairs[:, 2] == 0
    a, b = actions[act, 0], actions[act, 1]
    ia, ja = i[act], j[act]
    facts_var = np.concatenate([ia * n_cells + a, ia * n_cells + b, ja * n_cells + a, ja * n_cells + b])
    facts_val = np.concatenate([np.ones_like(a), np.zeros_like(a), np.zeros_like(a), np.ones_like(a)])
    n_groups = group.max() + 1 if n_vars else 0
    ones = np.bincount(group[facts_var], weights=facts_val, minlength=n_groups)
    total = np.bincount(group[facts_var], minlength=n_groups)
    value = np.full(n_groups, UNKNOWN, dtype=np.int8)
    value[(total > 0) & (ones == total)] = 1
    value[(total > 0) & (ones == 0)] = 0
    return value[group].reshape(n_images, n_cells)


def state_keys(labels: np.ndarray) -> np.ndarray:
    """One integer an image whose every cell is known (the occupancy as bits), -1 for the others."""
    bits = (labels == 1).astype(np.int64) << np.arange(labels.shape[1], dtype=np.int64)
    keys = bits.sum(axis=1)
    keys[(labels < 0).any(axis=1)] = UNKNOWN
    return keys


def summary(labels: np.ndarray) -> dict:
    """How much the records settle: for config.json and the training printout."""
    keys = state_keys(labels)
    known = keys >= 0
    return {"cells_known": float((labels >= 0).mean()) if labels.size else 0.0,
            "images_known": float(known.mean()) if len(keys) else 0.0,
            "states_seen": int(len(np.unique(keys[known])))}
