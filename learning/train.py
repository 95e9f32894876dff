"""The one training loop every network shares: dataset folder -> trained model -> run folder.

Models differ only in their `loss` (see learning/models/*.py); batching,
seeding, devices, progress and curves live here once.
"""
from __future__ import annotations

import time

import numpy as np

from core.errors import BadInput
from learning.config import TrainConfig

# torch and the models are imported where they are used: `train_run` checks the dataset and the output
# folder first, so that a bad input is refused at once, not after `import torch` (~2 s).


def pick_device(name: str):
    import torch
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise BadInput("no CUDA device here")
    return torch.device(name)


def sees_augmented_tuples(cfg: TrainConfig, pairs: np.ndarray, n_images: int) -> bool:
    """Whether `cfg.augment` changes what this model trains on.

    Augmented tuples are dissimilar pairs, which only the action-pair models
    use: CE-Siamese (similar pairs only), AE and beta-VAE (images) and PCA or
    raw pixels train on exactly the same data with or without them, so one
    run serves the plain and the augmented table (`benchmarks/family_table.py`).
    """
    from learning.dataset import training_tuples
    from learning.models.make import make_model
    if not cfg.augment:
        return False
    model = make_model(cfg, seeded=False)
    if model.net is None:                                      # PCA, raw pixels: fit on the images
        return False
    plain = model.select_tuples(training_tuples(pairs, n_images, 0, reverse=True, seed=cfg.seed))
    augmented = model.select_tuples(training_tuples(pairs, n_images, cfg.augment, reverse=True, seed=cfg.seed))
    return not np.array_equal(plain, augmented)


def fit(model, images: np.ndarray, tuples: np.ndarray, cfg: TrainConfig, device, progress: bool = True,
        cell_labels: np.ndarray | None = None) -> list[dict]:
    """Train `model` on (i, j, s, augmented) tuples over `images`; returns one curve row per epoch.

    `cell_labels` (`learning.record_labels`) go to a model that asks for them (`uses_cell_labels`)."""
    import torch
    from learning.models.autoencoder import mean_action_distance
    from learning.models.encode import encode, to_tensor
    from learning.models.make import seed_everything
    from tqdm import tqdm
    seed_everything(cfg.seed)
    if model.net is None:                                      # PCA: one closed-form fit
        t0 = time.perf_counter()
        info = model.fit(images)
        return [{"epoch": 1, "loss": 1.0 - info["explained_variance_ratio"], "seconds": time.perf_counter() - t0}]
    model.net.to(device)
    optimiser = torch.optim.Adam(model.net.parameters(), lr=cfg.lr)
    rng = np.random.default_rng(cfg.seed)
    rows = model.select_tuples(tuples)
    if len(rows) == 0:
        raise BadInput("the dataset has no tuples this model can learn from (CE-Siamese needs similar pairs)")
    curves = []
    bar = tqdm(range(cfg.epochs), desc=f"train {cfg.model}", unit="epoch", disable=not progress, dynamic_ncols=True)
    for epoch in bar:
        t0 = time.perf_counter()
        model.on_epoch_start(epoch, lambda: mean_action_distance(encode(model, images, device), tuples))
        model.net.train()
        order = rng.permutation(len(rows))
        sums: dict[str, float] = {}
        n_batches = 0
        for k in range(0, len(order), cfg.batch_size):
            batch = rows[order[k:k + cfg.batch_size]]
            if len(batch) < 2:
                continue                     # BatchNorm and NT-Xent need two
            x_i = to_tensor(images[batch[:, 0]], device)
            x_j = to_tensor(images[batch[:, 1]], device)
            s = torch.from_numpy(batch[:, 2]).to(device)
            labels = {}
            if cell_labels is not None and getattr(model, "uses_cell_labels", False):
                labels = {"l_i": torch.from_numpy(cell_labels[batch[:, 0]]).to(device),
                          "l_j": torch.from_numpy(cell_labels[batch[:, 1]]).to(device)}
            loss, parts = model.loss(x_i, x_j, s, epoch, **labels)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            for name, value in {"loss": loss.item(), **parts}.items():
                sums[name] = sums.get(name, 0.0) + value
            n_batches += 1
        row = {"epoch": epoch + 1, **{k: v / max(n_batches, 1) for k, v in sums.items()},
               "seconds": time.perf_counter() - t0}
        if getattr(model, "d_m", None) is not None:
            row["d_m"] = model.d_m
        curves.append(row)
        bar.set_postfix(loss=f"{row.get('loss', float('nan')):.4g}")
    model.net.cpu()
    return curves


def record_cell_labels(pairs) -> np.ndarray:
    """Each image's cells as the collection's action records settle them (learning/record_labels.py)."""
    from learning.record_labels import cell_labels
    from scenes.rules import get_task
    return cell_labels(pairs.pairs, pairs.actions, len(pairs.paths), get_task(pairs.meta["task"]).n_cells)


def fit_occupancy_head(pairs, labels: np.ndarray, seed: int, device, progress: bool = True):
    """The per-cell occupancy reader of a run (learning/occupancy.py), trained on the record labels of its
    training images; (the head, what config.json says of it)."""
    from core import defaults
    from learning.dataset import load_images
    from learning.occupancy import OccupancyHead
    t0 = time.perf_counter()
    images = load_images(pairs, defaults.OCCUPANCY_IMAGE_PX, progress=progress)
    head = OccupancyHead(labels.shape[1], seed=seed, device=device).fit(images, labels, progress)
    return head, {**head.settings(), "train_seconds": time.perf_counter() - t0}


def _check_memory(n_images: int, size: int) -> None:
    """Refuse, before loading, a training set the memory cannot hold (all images are decoded at once)."""
    import os
    need = n_images * size * size * 3 * 5      # the uint8 images, and a float32 copy as the models see them
    try:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):
        return
    if need > 0.8 * free:
        raise BadInput(f"{n_images} images of {size}x{size} px need {need / 1e9:.1f} GB in memory and "
                       f"{free / 1e9:.1f} GB are free: choose a smaller input size", "image_size")


def train_run(data: str, cfg: TrainConfig, out: str, force: bool = False, progress: bool = True,
              allow_incomplete: bool = False) -> dict:
    """Dataset folder -> trained model -> complete run folder.  Returns a summary."""
    from pathlib import Path

    from learning.dataset import load_images, load_pairs, resolve_split, training_tuples
    from learning.run import check_run_output, write_run
    cfg.check()
    split = resolve_split(data)
    pairs = load_pairs(split, allow_incomplete)     # first: is it a whole dataset at all
    check_run_output(out, force, inputs=(split.parent if split.name == "train" else split, split))
    _check_memory(len(pairs.paths), cfg.image_size)
    cfg = cfg.resolved(pairs.meta.get("task", ""))
    cfg.check()
    from learning.models.encode import encode
    from learning.models.make import make_model
    device = pick_device(cfg.device)
    t0 = time.perf_counter()
    images = load_images(pairs, cfg.image_size, progress=progress)
    t_load = time.perf_counter() - t0
    tuples = training_tuples(pairs.pairs, len(images), cfg.augment, reverse=True, seed=cfg.seed)
    model = make_model(cfg)
    extra = {}
    labels = None
    if cfg.record_labels or cfg.cluster_selection == "records" or cfg.occupancy_head:
        from learning import record_labels
        labels = record_cell_labels(pairs)
        extra["record_labels"] = record_labels.summary(labels)
    t0 = time.perf_counter()
    curves = fit(model, images, tuples, cfg, device, progress, cell_labels=labels if cfg.record_labels else None)
    t_train = time.perf_counter() - t0
    head = None
    if cfg.occupancy_head and labels is not None:
        head, extra["occupancy_head"] = fit_occupancy_head(pairs, labels, cfg.seed, device, progress)
    z = encode(model, images, device)
    actions = pairs.actions
    encodings = {"z": z, "images": np.array(pairs.paths), "pairs": pairs.pairs, "actions": actions}
    if labels is not None:
        from learning.record_labels import state_keys
        encodings["record_keys"] = state_keys(labels)
    extra |= {"train_seconds": t_train, "load_seconds": t_load, "device": str(device),
             "tuples": {"dataset": int(len(pairs.pairs)), "training": int(len(tuples)),
                        "augmented": int(tuples[:, 3].sum())}}
    from learning.roadmap import Roadmap, collapsed, metric_for
    t0 = time.perf_counter()
    roadmap = Roadmap.fit(z, pairs.pairs, actions, cfg.min_cluster_size, metric_for(cfg.model),
                          min_samples=cfg.min_samples, selection=cfg.cluster_selection,
                          min_support=cfg.min_edge_support, deterministic=cfg.deterministic_actions,
                          radius_scale=cfg.radius_scale, record_keys=encodings.get("record_keys"))
    extra["roadmap"] = {"nodes": roadmap.n_nodes, "edges": roadmap.n_edges, "seconds": time.perf_counter() - t0,
                        "noise_share": float((roadmap.labels < 0).mean())}
    seen = extra.get("record_labels", {}).get("states_seen")
    if collapsed(roadmap.n_nodes, seen):
        import sys
        extra["roadmap"]["collapsed"] = True
        print(f"warning: the roadmap has {roadmap.n_nodes} nodes for the {seen} states the action records tell "
              f"apart: the encoder or the clustering merged states (plans from this run will be wrong); try "
              f"--cluster-selection records", file=sys.stderr)
    write_run(Path(out), model, cfg, pairs.meta, str(split), curves, encodings, force=force, extra=extra,
              roadmap=roadmap, occupancy=head)
    return {"run": str(out), "model": cfg.model, "epochs": cfg.epochs, "train_seconds": t_train,
            "final_loss": curves[-1].get("loss"), "roadmap": extra["roadmap"], **extra["tuples"]}

