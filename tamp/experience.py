"""What lowering found before, kept so that a fresh process starts from it: IK seeds and candidate paths.

The worlds are fixed and objects stand in discrete cells with small noise, so the grasp and place
configurations and the free moves between them repeat from transition to transition.
`scripts/build_motion_library.py` lowers every legal directed transition of a task from its nominal poses
and keeps, per (object, cell, grasp, waypoint, state), the configuration IK settled on at each waypoint of the
straight moves, and per (object, cells, grasp, move) the interior waypoints of each path RRT-Connect had to
find, a state's each. Lowering tries a stored
configuration as its first IK seed and the stored paths before RRT-Connect. Both are only starting points:
every answer is checked against the actual poses exactly as before, so a stale library costs time, never
safety.

The file is plain arrays (`np.load(allow_pickle=False)`), one per task and robot, with a fingerprint of what
it was built from; a library whose fingerprint differs from the current world's is not used.
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.files import atomic_write

LIBRARY_DIR = Path(__file__).resolve().parent / "library"
MAX_PATHS_PER_KEY = 3        # paths of other states tried before RRT-Connect (each failure costs a dense check)


def library_path(task: str, robot: str) -> Path:
    return LIBRARY_DIR / f"{task}-{robot}.npz"


def fingerprint(task: str, robot) -> str:
    """A hash of what the stored configurations depend on: the layout, the arm's range, the grasps, clearances."""
    from scenes.layout import get_layout
    from tamp import grasps, scene
    from tamp.grasps import grasps_for
    layout = get_layout(task)
    # The physics' settings (sim_*) do not move a stored configuration: a new step or stiffness keeps the library.
    planned = {k: v for k, v in dataclasses.asdict(layout).items() if not k.startswith("sim_")}
    world = {"layout": planned, "robot": [robot.name, robot.q_min, robot.q_max],
             "clearances": [scene.PADDING_M, scene.FINGER_PADDING_M, scene.TRANSFER_PADDING_M, scene.IK_DISTANCE_M,
                            scene.CARRY_TILT_MAX_DEG, grasps.TOP_APPROACH_M, grasps.FRONT_APPROACH_M,
                            grasps.SUPPORT_CLEAR_M, grasps.RELEASE_HEIGHT_M],
             "grasps": [[g.name, g.X_OT.GetAsMatrix34()] for index in range(len(layout.objects))
                        for g in grasps_for(task, index)]}
    text = json.dumps(_plain(world), sort_keys=True)      # numbers rounded: the same on every numpy and platform
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (float, np.floating)):
        return round(float(value), 9)
    if isinstance(value, np.integer):
        return int(value)
    return value


@dataclass
class MotionLibrary:
    """Seeds: (object, cell, grasp, waypoint, state) -> q.  Paths: (object, pick, place, grasp, move) ->
    [(state, interior waypoints)], one a state.

    Seeds are used in their own state only: in another one (other obstacles) the configuration settled on
    there made longer motions (+5 % on 100 shelf transitions, a probe) and no faster lowering."""
    seeds: dict = field(default_factory=dict)
    paths: dict = field(default_factory=dict)

    def seed(self, obj: int, cell: int, grasp: str, waypoint: str, state: str) -> list:
        q = self.seeds.get((obj, cell, grasp, waypoint, state))
        return [] if q is None else [q]

    def knows(self, obj: int, cell: int, grasp: str, state: str) -> bool:
        return (obj, cell, grasp, "grasp", state) in self.seeds

    def vias(self, obj: int, pick: int, place: int, grasp: str, move: str, state: str = "") -> list:
        """Interiors found in `state` first (the same obstacles: as short as a fresh plan), then up to
        MAX_PATHS_PER_KEY found in other states."""
        kept = self.paths.get((obj, pick, place, grasp, move), [])
        return ([p for s, p in kept if s == state] +
                [p for s, p in kept if s != state][:MAX_PATHS_PER_KEY])

    def found_in(self, obj: int, pick: int, place: int, grasp: str, move: str, state: str) -> bool:
        """A path was kept for this move in `state`: its direct edge collided there."""
        return any(s == state for s, _ in self.paths.get((obj, pick, place, grasp, move), []))

    def record_seed(self, key: tuple, q) -> None:
        self.seeds.setdefault(key, np.asarray(q, float).copy())

    def record_path(self, key: tuple, state: str, path) -> None:
        """Keep a path's interior waypoints (its ends come from each query) found in `state`."""
        interior = np.asarray(path[1:-1], float)
        kept = self.paths.setdefault(key, [])
        if len(interior) and not any(s == state for s, _ in kept):
            kept.append((state, interior))


def _key_text(key: tuple) -> str:
    return "|".join(str(k) for k in key)


def _key_from(text: str, int_fields: int) -> tuple:
    fields = text.split("|")
    return tuple(int(f) for f in fields[:int_fields]) + tuple(fields[int_fields:])


def save_library(library: MotionLibrary, path: Path, stamp: str) -> None:
    """Written to a temporary file and renamed: a half-written library never replaces a good one."""
    seed_keys = sorted(library.seeds)
    interiors = [((*k, state), p) for k in sorted(library.paths) for state, p in library.paths[k]]
    arrays = {
        "fingerprint": np.array(stamp),
        "seed_keys": np.array([_key_text(k) for k in seed_keys], dtype=str),
        "seed_q": np.array([library.seeds[k] for k in seed_keys], float).reshape(-1, 7),
        "path_keys": np.array([_key_text(k) for k, _ in interiors], dtype=str),
        "path_len": np.array([len(p) for _, p in interiors], int),
        "path_q": (np.concatenate([p for _, p in interiors]) if interiors else np.zeros((0, 7))),
    }
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write(path, buffer.getvalue())


def load_library(task: str, robot) -> MotionLibrary:
    """The stored library of `task` and `robot`, or an empty one (none stored, or built from another world)."""
    path = library_path(task, robot.name)
    if not path.exists():
        return MotionLibrary()
    with np.load(path, allow_pickle=False) as data:
        if str(data["fingerprint"]) != fingerprint(task, robot):
            logging.getLogger(__name__).warning("%s was built for another world or arm: not used", path.name)
            return MotionLibrary()
        # Each read of a member decompresses it again: every array once (the shelf's paths read one by one
        # took 0.4 s of every plan).
        arrays = {name: data[name] for name in ("seed_keys", "seed_q", "path_keys", "path_len", "path_q")}
    library = MotionLibrary()
    library.seeds = {_key_from(k, 2): q for k, q in zip(arrays["seed_keys"], arrays["seed_q"])}
    starts = np.concatenate([[0], np.cumsum(arrays["path_len"])])
    for k, a, b in zip(arrays["path_keys"], starts[:-1], starts[1:]):
        *key, state = _key_from(k, 3)
        library.paths.setdefault(tuple(key), []).append((state, arrays["path_q"][a:b]))
    return library
