"""Reading a dataset that `collect` wrote, for training: images and tuples, never states.

Ground-truth states sit in `pairs.jsonl` for evaluation only; this loader
does not even parse them, so no model can learn from them by accident.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core import artefacts
from core.errors import BadInput

SPLITS = ("train", "val", "holdout")     # val: where settings are chosen; holdout: where figures are measured


class BadDataset(artefacts.BadArtefact):
    """A folder that is not (or not a complete) dataset; the message says why."""


@dataclass
class PairData:
    """One split: unique images and the tuples between them (indices into `paths`)."""
    root: Path
    meta: dict
    paths: list[str]
    pairs: np.ndarray       # (M, 3) int64: index of o_i, index of o_j, s
    actions: np.ndarray     # (M, 2) int64: pick, place the robot did (-1, -1 for similar pairs)


def dataset_root(split_dir: Path) -> tuple[Path, str]:
    """(the dataset folder, the split's prefix in its manifest) of a split folder DIR/SPLIT."""
    return (split_dir.parent, f"{split_dir.name}/") if split_dir.name in SPLITS else (split_dir, "")


def check_whole(split_dir: str | Path, allow_incomplete: bool = False) -> None:
    """The dataset's files are those `collect` wrote when it finished (DIR/manifest.json), unchanged: every
    split's, since a command that reads one split may read the others' labels too (evaluate)."""
    folder, prefix = dataset_root(Path(split_dir))
    if artefacts.kind_of(folder) == "dataset":
        artefacts.check_manifest(folder, "dataset", required=(f"{prefix}pairs.jsonl",))
    elif not allow_incomplete:
        raise BadDataset(f"dataset {folder} is incomplete: it has no dataset {artefacts.MANIFEST} (its collection "
                         f"stopped before the end, or an older version wrote it); resume the collection to finish "
                         f"and verify it, or train on it knowingly")


def load_pairs(split_dir: str | Path, allow_incomplete: bool = False) -> PairData:
    """One split, after checking it is whole (`allow_incomplete`: a stopped collection's tuples so far)."""
    root = Path(split_dir)
    if not root.is_dir():
        raise BadDataset(f"dataset {root} does not exist")
    meta_path, pairs_path = root / "meta.json", root / "pairs.jsonl"
    if not meta_path.exists() or not pairs_path.exists():
        hint = " (pass DIR/train or DIR, not an image folder)" if (root / "train").exists() else ""
        raise BadDataset(f"{root} is not a dataset: it has no meta.json and pairs.jsonl{hint}")
    try:
        meta = json.loads(meta_path.read_text())
        lines = pairs_path.read_text().splitlines()
    except ValueError:                  # not JSON, or not even text (UnicodeDecodeError)
        raise BadDataset(f"{meta_path} or {pairs_path.name} is not valid JSON text") from None
    index: dict[str, int] = {}
    rows, actions = [], []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            t = json.loads(line)
            i, j, s = t["i"], t["j"], int(t["s"])
            act = t.get("action")
            actions.append((int(act["pick"]), int(act["place"])) if act else (-1, -1))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            raise BadDataset(f"{pairs_path}:{n} is not a tuple line") from None
        if s not in (0, 1):
            raise BadDataset(f"{pairs_path}:{n}: s must be 0 or 1")
        rows.append((index.setdefault(i, len(index)), index.setdefault(j, len(index)), s))
    if not rows:
        raise BadDataset(f"dataset {root} is empty: pairs.jsonl has no tuples")
    check_whole(root, allow_incomplete)
    paths = list(index)
    missing = [p for p in paths if not (root / p).exists()]
    if missing:
        raise BadDataset(f"dataset {root} is incomplete: {len(missing)} images are missing, e.g. {missing[0]}")
    return PairData(root, meta, paths, np.asarray(rows, dtype=np.int64), np.asarray(actions, dtype=np.int64))


def resolve_split(data: str | Path) -> Path:
    """`--data DIR` may name the dataset folder (we take DIR/train) or a split."""
    data = Path(data)
    return data / "train" if (data / "train" / "meta.json").exists() else data


def load_images(data: PairData, size: int, progress: bool = False) -> np.ndarray:
    """All images, decoded and resized to size x size, as one uint8 array (N, size, size, 3)."""
    import cv2
    from tqdm import tqdm
    check_image_sizes(data)
    out = np.empty((len(data.paths), size, size, 3), dtype=np.uint8)
    for k, rel in enumerate(tqdm(data.paths, desc="loading images", unit="img", disable=not progress)):
        bgr = cv2.imread(str(data.root / rel), cv2.IMREAD_COLOR)
        if bgr is None:
            raise BadDataset(f"{data.root / rel} is not a readable image")
        if bgr.shape[:2] != (size, size):
            bgr = cv2.resize(bgr, (size, size), interpolation=cv2.INTER_AREA)
        out[k] = bgr[:, :, ::-1]
    return out


def check_image_sizes(data: PairData) -> tuple[int, int]:
    """All images one size (read from the PNG headers only, before any decoding)."""
    from PIL import Image, UnidentifiedImageError
    first = None
    for rel in data.paths:
        try:
            with Image.open(data.root / rel) as im:
                size = im.size
        except (OSError, UnidentifiedImageError):
            raise BadDataset(f"{data.root / rel} is not a readable image") from None
        if first is None:
            first = size
        elif size != first:
            raise BadDataset(f"images of mixed sizes: {rel} is {size[0]}x{size[1]}, the first was {first[0]}x{first[1]}")
    return first


def training_tuples(pairs: np.ndarray, n_images: int, augment: int = 0, reverse: bool = True,
                    seed: int = 0) -> np.ndarray:
    """The tuples the encoder trains on: (i, j, s, augmented) rows.

    As the paper: every action pair (o_i, o_j, 0) also adds (o_j, o_i, 0); with
    `augment` n, every similar pair (o_i, o_j, 1) adds n tuples (o_i, o_k, 0)
    with o_k drawn at random from the training observations.  Augmented rows
    train the encoder only, never the roadmap (their flag is 1).
    """
    base = np.column_stack([pairs, np.zeros(len(pairs), dtype=np.int64)])
    parts = [base]
    if reverse:
        actions = base[base[:, 2] == 0]
        parts.append(actions[:, [1, 0, 2, 3]])
    if augment:
        rng = np.random.default_rng(seed)
        similar = base[base[:, 2] == 1]
        i = np.repeat(similar[:, 0], augment)
        k = rng.integers(0, n_images, size=len(i))
        parts.append(np.column_stack([i, k, np.zeros_like(i), np.ones_like(i)]))
    return np.concatenate(parts)
