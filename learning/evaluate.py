"""`cli.py evaluate`: a run folder's roadmap judged by the paper's metrics on a holdout dataset."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from learning.dataset import BadDataset, load_images, load_pairs
from learning.metrics import (clustering_scores, edge_correctness, load_states, node_states, planning_scores,
                              tsne_plot)
from learning.run import load_run, training_split


READERS = ("roadmap", "head")


def evaluate_run(run: str, data: str, queries: int = 1000, tsne: str | None = None, seed: int = 0,
                 split: str = "holdout", reader: str = "roadmap") -> dict:
    """The paper's metrics of a run on one split: `data` is the dataset folder (its `split` is taken) or a split.

    `reader`: how a query image becomes a node — "roadmap", its nearest node (the paper's); "head", as `plan`
    reads it (learning.reading.settle: the margin, and the run's occupancy head where it is sure)."""
    from core import checks
    from learning.roadmap import Roadmap
    checks.whole_at_least(queries, 1, "queries", "number of queries")
    checks.whole_at_least(seed, 0, "seed", "seed")
    checks.one_of(reader, READERS, "reader", "reader")
    if tsne:
        checks.output_file(tsne, (".png",), "tsne", "t-SNE image")
    run_path = Path(run)
    model, config = load_run(run_path)         # checks the run whole: roadmap, nodes, encodings, ...
    roadmap = Roadmap.load(run_path)
    data_path = Path(data)
    hold_dir = data_path / split if (data_path / split).exists() else data_path
    hold = load_pairs(hold_dir)
    task = config.get("task")
    if hold.meta.get("task") != task:
        raise BadDataset(f"the {split} set {hold_dir} is of task {hold.meta.get('task')}, the run of {task}")
    enc = np.load(run_path / "encodings.npz", allow_pickle=False)
    train_states = _training_states(training_split(run_path, config), data_path / "train", enc)
    scores = clustering_scores(enc["z"], roadmap.labels, train_states, roadmap.metric)
    truth = node_states(roadmap.labels, train_states, roadmap.n_nodes)
    from learning.nodes import load_nodes
    believed = [n["believed_state"] for n in load_nodes(run_path)]     # inferred without labels (nodes.json)
    scores.update({"nodes": roadmap.n_nodes, "edges": roadmap.n_edges,
                   "c_e": edge_correctness(roadmap, truth, task),
                   "nodes_determined": sum(b is not None for b in believed),
                   "nodes_determined_correct": sum(b is not None and b == s for b, s in zip(believed, truth))})
    from learning.models.encode import encode
    z_hold = encode(model, load_images(hold, config["hyperparameters"]["image_size"]))
    hold_states_by_path = load_states(hold_dir)
    ends = _head_ends(run_path, believed, hold, z_hold) if reader == "head" else None
    scores.update(planning_scores(roadmap, truth, z_hold, [hold_states_by_path[p] for p in hold.paths], task,
                                  queries, seed, ends), reader=reader)
    if tsne:
        tsne_plot(enc["z"], train_states, tsne, f"{config['model']} on {task}")
    return {"run": str(run), "model": config["model"], "task": task, **scores}


def _head_ends(run_path: Path, believed: list, hold, z_hold: np.ndarray) -> list:
    """Each holdout image settled as `plan` settles it, by the run's occupancy head."""
    from core.errors import BadInput
    from learning.reading import read_images, settled_readings
    from learning.run import load_planning_run
    run = load_planning_run(run_path)
    if run.occupancy is None:
        raise BadInput(f"run {run_path} has no occupancy head (train it with --occupancy-head on): "
                       f"--reader head needs one", "reader")
    images = load_images(hold, 256)
    return settled_readings(read_images(run, z_hold, list(images)), believed)


def _training_states(recorded: Path, beside: Path, enc) -> list[str]:
    """The true state of every training image (evaluation only): from the split the run was trained on,
    or, when that path is not on this machine, from DATA/train if that is the same split."""
    for train_dir in (recorded, beside):
        if not (train_dir / "pairs.jsonl").exists():
            continue
        states = load_states(train_dir)
        images = [str(p) for p in enc["images"]]
        if len(states) == len(images) and all(p in states for p in images):
            return [states[p] for p in images]
    raise BadDataset(f"the run's training split is not here ({recorded}) and {beside} is not it: give the dataset "
                     f"folder the run was trained on")
