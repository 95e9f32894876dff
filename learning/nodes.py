"""What each roadmap node looks like and which state the robot believes it is: `RUN/nodes.json` + `RUN/nodes/`.

Written into the run folder with the roadmap (`learning.run.write_run`), so a
run folder is enough to plan, draw storyboards and set up a simulation
without its dataset.  The believed state of a node is inferred from the
robot's action records and the task rules alone (`learning.node_states`):
no state label is read; a node the evidence does not settle is marked
undetermined (`believed_state` null).  The representative image of a node
is the member nearest its centre.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from core.defaults import APPEARANCE_IMAGES
from core.files import atomic_write_json
from scenes.images import write_png

THUMBNAIL_PX = 128
SIGNATURE_PX = 32


def signature(rgb: np.ndarray) -> np.ndarray:
    """A 32x32 grey thumbnail with its brightness and contrast normalised: the scene's layout, not its lighting."""
    import cv2
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32)
    small = cv2.resize(grey, (SIGNATURE_PX, SIGNATURE_PX), interpolation=cv2.INTER_AREA).ravel()
    small -= small.mean()
    return small / max(float(small.std()), 1e-6)


COLOUR_MIN_SATURATION = 120    # OpenCV's 0-255 HSV: the boxes' and the distractors' strong colours, not the walls
COLOUR_BINS = 18               # hue bins of 10 degrees


def colour_signature(rgb: np.ndarray) -> np.ndarray:
    """The hues of the strongly coloured pixels (the objects), as shares of the image, square-rooted.

    The layout signature is grey; this one tells a colour-swapped or recoloured picture from the scenes
    the model was trained on (greyscale, red and blue swapped, hues turned), which an encoder may map to
    another state with confidence.
    """
    import cv2
    small = cv2.resize(np.ascontiguousarray(rgb), (64, 64), interpolation=cv2.INTER_AREA)
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    strong = (hsv[:, :, 1] >= COLOUR_MIN_SATURATION) & (hsv[:, :, 2] >= 30)
    counts, _ = np.histogram(hsv[:, :, 0][strong], bins=COLOUR_BINS, range=(0, 180))
    return np.sqrt(counts / strong.size).astype(np.float32)


def signature_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mean squared difference between every row of a and every row of b, by one matrix product (no n x m x D array)."""
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    d = (a * a).mean(1)[:, None] + (b * b).mean(1)[None, :] - (2.0 / a.shape[1]) * (a @ b.T)
    return np.maximum(d, 0.0)


COLOUR_FLOOR_QUANTILE = 0.9     # an ordinary training picture's colour distance to its nearest neighbour


def layout_reach(signatures: np.ndarray) -> float:
    """The farthest any training image's layout lies from its nearest neighbour (leave one out)."""
    d = signature_distances(signatures, signatures)
    np.fill_diagonal(d, np.inf)
    return float(d.min(1).max())


def colour_reaches(colours: np.ndarray) -> tuple[float, float]:
    """Each training image's squared colour distance to its nearest neighbour (leave one out): the farthest,
    and the COLOUR_FLOOR_QUANTILE (an ordinary picture's)."""
    c = np.asarray(colours, np.float64)      # squared distances by one matrix product (no n x n x D array)
    square = (c * c).sum(1)
    d = np.maximum(square[:, None] + square[None, :] - 2.0 * (c @ c.T), 0.0)
    np.fill_diagonal(d, np.inf)
    nearest = d.min(1)
    return float(nearest.max()), float(np.quantile(nearest, COLOUR_FLOOR_QUANTILE))


def appearance_reaches(signatures: np.ndarray, colours: np.ndarray | None) -> dict:
    """The reaches of a run's training images: constants kept in appearance.npz, so that planning need not
    compare thousands of images with each other."""
    out = {"layout_reach": layout_reach(signatures)}
    if colours is not None:
        out["colour_reach"], out["colour_floor"] = colour_reaches(colours)
    return out


def save_appearance(folder: Path, signatures: np.ndarray, colours: np.ndarray) -> None:
    """FOLDER/appearance.npz: the signatures (layout as float16) and their reaches."""
    signatures = np.asarray(signatures).astype(np.float16)
    reaches = appearance_reaches(signatures.astype(np.float32), colours)
    np.savez_compressed(Path(folder) / "appearance.npz", signatures=signatures, colours=np.asarray(colours, np.float32),
                        **{k: np.float64(v) for k, v in reaches.items()})


def write_appearance(folder: Path, train_dir: Path, images: list[str], seed: int = 0) -> None:
    """FOLDER/appearance.npz: layout and colour signatures of a seeded sample of the training images."""
    import cv2
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(images), size=min(APPEARANCE_IMAGES, len(images)), replace=False)
    rgbs = [cv2.imread(str(train_dir / images[i]), cv2.IMREAD_COLOR)[:, :, ::-1] for i in sorted(pick)]
    save_appearance(folder, np.stack([signature(x) for x in rgbs]), np.stack([colour_signature(x) for x in rgbs]))


def write_nodes(folder: Path, roadmap, encodings: dict, train_dir: Path, task: str) -> dict:
    """FOLDER/nodes.json (believed state or null, members, representative) and one thumbnail a node.

    Called by `learning.run.write_run` inside the run's atomic write.
    """
    import cv2
    from learning.node_states import infer_node_states
    from learning.roadmap import distances
    folder, train_dir = Path(folder), Path(train_dir)
    images = [str(p) for p in encodings["images"]]
    believed = infer_node_states(roadmap.n_nodes, roadmap.edges, task)
    (folder / "nodes").mkdir(exist_ok=True)
    nodes = []
    for k in range(roadmap.n_nodes):
        members = np.flatnonzero(roadmap.labels == k)
        d = distances(encodings["z"][members], roadmap.centers[k:k + 1], roadmap.metric)[:, 0]
        rep = images[int(members[int(d.argmin())])]
        bgr = cv2.imread(str(train_dir / rep), cv2.IMREAD_COLOR)
        thumb = cv2.resize(bgr, (THUMBNAIL_PX, THUMBNAIL_PX), interpolation=cv2.INTER_AREA)[:, :, ::-1]
        write_png(folder / "nodes" / f"{k:04d}.png", np.ascontiguousarray(thumb))
        nodes.append({"node": k, "believed_state": believed[k], "determined": believed[k] is not None,
                      "members": int(len(members)), "image": f"nodes/{k:04d}.png"})
    doc = {"nodes": nodes, "source": "action records and task rules (no state labels)"}
    atomic_write_json(folder / "nodes.json", doc)
    return doc


def load_appearance(run: str | Path) -> tuple[np.ndarray, np.ndarray | None, dict]:
    """(layout signatures, colour signatures or None for a run written before they were kept, their reaches:
    {} for a run written before they were kept)."""
    with np.load(Path(run) / "appearance.npz", allow_pickle=False) as f:
        reaches = {k: float(f[k]) for k in ("layout_reach", "colour_reach", "colour_floor") if k in f}
        return (f["signatures"].astype(np.float32), (f["colours"].astype(np.float32) if "colours" in f else None),
                reaches)


def load_nodes(run: str | Path) -> list[dict]:
    return json.loads((Path(run) / "nodes.json").read_text())["nodes"]
