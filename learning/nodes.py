"""What each roadmap node looks like and which state the robot believes it is: `RUN/nodes.json` + `RUN/nodes/`.

Written by `train` after the roadmap, so a run folder is enough to plan,
draw storyboards and set up a simulation without its dataset.  The
believed state of a node is the state most of its members were recorded in
by the collecting robot's log; the roadmap search never reads it — it only
seeds a simulation when the start image carries no state, and labels
reports.  The representative image of a node is the member nearest its centre.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from scenes.files import atomic_write_json
from scenes.images import write_png

THUMBNAIL_PX = 128


def describe_nodes(run: str | Path, data: str | Path) -> dict:
    """Write nodes.json (believed state, members, share agreeing, representative) and one thumbnail a node."""
    import cv2
    from learning.metrics import load_states
    from learning.roadmap import Roadmap, distances
    run, data = Path(run), Path(data)
    roadmap = Roadmap.load(run)
    enc = np.load(run / "encodings.npz", allow_pickle=False)
    images = [str(p) for p in enc["images"]]
    train_dir = data / "train" if (data / "train").exists() else data
    states = load_states(train_dir)
    folder = run / "nodes"
    folder.mkdir(exist_ok=True)
    nodes = []
    for k in range(roadmap.n_nodes):
        members = np.flatnonzero(roadmap.labels == k)
        votes = Counter(states[images[i]] for i in members)
        state, count = votes.most_common(1)[0]
        d = distances(enc["z"][members], roadmap.centers[k:k + 1], roadmap.metric)[:, 0]
        rep = images[int(members[int(d.argmin())])]
        bgr = cv2.imread(str(train_dir / rep), cv2.IMREAD_COLOR)
        thumb = cv2.resize(bgr, (THUMBNAIL_PX, THUMBNAIL_PX), interpolation=cv2.INTER_AREA)[:, :, ::-1]
        write_png(folder / f"{k:04d}.png", np.ascontiguousarray(thumb))
        nodes.append({"node": k, "believed_state": state, "members": int(len(members)),
                      "agreement": round(count / len(members), 4), "image": f"nodes/{k:04d}.png"})
    doc = {"nodes": nodes}
    atomic_write_json(run / "nodes.json", doc)
    return doc


def load_nodes(run: str | Path) -> list[dict]:
    path = Path(run) / "nodes.json"
    if not path.exists():
        return []
    return json.loads(path.read_text())["nodes"]
