"""Self-supervised dataset collection, as the paper's robot did it.

From the current state the "robot" either performs a random legal action
(an action pair) or swaps two objects (a similar pair: same state, a newly
rendered observation with new task-irrelevant factors).  Observations are
chained: the second image of one tuple is the first of the next, exactly as
a camera records a robot that acts between two pictures.

The whole episode (states, actions, views, per-image seeds) is planned up
front from the seed; workers only render.  So the dataset is the same for any
number of workers, and `--resume` continues it without losing or duplicating
a tuple.
"""
from __future__ import annotations

import json
import os
import resource
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from core import artefacts, defaults
from core.errors import BadInput
from core.defaults import HOLDOUT_SEED_OFFSET, P_ACTION, VAL_SEED_OFFSET
from core.files import atomic_write_json
from scenes.observe import FACTORS_OF_VARIATION
from scenes.layout import check_distractors
from scenes.rules import get_task
from learning.dataset import SPLITS

DATASET_VERSION = 1


class DatasetExists(BadInput):
    """The output folder already holds a dataset that `resume` would continue."""


@dataclass(frozen=True)
class CollectConfig:
    task: str
    views: tuple[str, ...]
    different_views: bool = False
    pairs: int = defaults.PAIRS
    holdout: int | None = None     # None: the task's default (core.defaults.HOLDOUT)
    val: int = 0                   # validation tuples (a split of its own seed: every choice is made on it)
    distractors: int = 0
    seed: int = 0
    size: int = defaults.IMAGE_PX

    def __post_init__(self):
        if self.holdout is None:
            object.__setattr__(self, "holdout", defaults.HOLDOUT.get(self.task, 0))

    def tuples(self, split: str) -> int:
        return {"train": self.pairs, "val": self.val, "holdout": self.holdout}[split]

    def identity(self, split: str) -> dict:
        """What must match for `--resume` to continue a split."""
        d = asdict(self)
        d["views"] = list(self.views)
        d["tuples"] = self.tuples(split)
        d.pop("pairs"), d.pop("holdout"), d.pop("val")
        d["seed"] = split_seed(self.seed, split)
        return d


@dataclass(frozen=True)
class Observation:
    index: int
    state: str
    view: str
    seed: int

    @property
    def path(self) -> str:
        return f"images/{self.index:06d}.png"


def split_seed(seed: int, split: str) -> int:
    """Each split its own episode: the holdout's seed as it always was, the validation split's another."""
    return {"train": seed, "holdout": seed + HOLDOUT_SEED_OFFSET, "val": seed + VAL_SEED_OFFSET}[split]


def validate(config: CollectConfig, workers: int = 1) -> None:
    from core import checks
    rules = get_task(config.task)
    if not config.views:
        raise BadInput("a dataset needs at least one view", "views")
    for view in config.views:
        checks.one_of(view, rules.views, "views", f"view of {config.task}")
    if len(set(config.views)) != len(config.views):
        raise BadInput("the views list one view twice", "views")
    if config.different_views and len(config.views) < 2:
        raise BadInput("different views within a tuple need at least two views", "different_views")
    checks.whole_at_least(config.pairs, 1, "pairs", "number of training tuples")
    checks.whole_at_least(config.holdout, 0, "holdout", "number of holdout tuples")
    checks.whole_at_least(config.val, 0, "val", "number of validation tuples")
    checks.whole_at_least(config.seed, 0, "seed", "seed")
    checks.workers(workers)
    check_distractors(config.task, config.distractors)
    checks.whole_between(config.size, 32, 1024, "size", "image size in pixels")


def plan_episode(config: CollectConfig, n_tuples: int, seed: int) -> tuple[list[Observation], list[dict]]:
    """The chained observations and the tuples (pairs.jsonl lines) of one split."""
    rules = get_task(config.task)
    rng = np.random.default_rng(seed)
    states = rules.states()
    state = states[int(rng.integers(len(states)))]

    def next_view(previous: str | None) -> str:
        choices = [v for v in config.views if not (config.different_views and v == previous)]
        return choices[int(rng.integers(len(choices)))]

    def image_seed(index: int) -> int:
        return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])

    obs = [Observation(0, state, next_view(None), image_seed(0))]
    tuples = []
    for t in range(n_tuples):
        if rng.uniform() < P_ACTION:
            legal = rules.legal_actions(state)
            action = legal[int(rng.integers(len(legal)))]
            new_state, s = rules.apply(state, action), 0
        else:
            action, new_state, s = None, state, 1
        o_i = obs[-1]
        o_j = Observation(t + 1, new_state, next_view(o_i.view), image_seed(t + 1))
        obs.append(o_j)
        tuples.append({"i": o_i.path, "j": o_j.path, "s": s, "state_i": o_i.state, "state_j": o_j.state,
                       "action": action.as_dict() if action else None, "view_i": o_i.view, "view_j": o_j.view})
        state = new_state
    return obs, tuples


# -- workers ------------------------------------------------------------------------
_RENDERER = None


def _init_worker(task: str, single_thread: bool, worker_process: bool = False) -> None:
    global _RENDERER
    if worker_process:      # Ctrl-C is the parent's to handle: it stops the pool and says one line
        import signal
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if single_thread:
        os.environ["LP_NUM_THREADS"] = "0"    # Mesa's llvmpipe: one core per worker process
    from scenes.observe import Renderer
    _RENDERER = Renderer(task)


def _render_one(job) -> tuple[int, bool, int]:
    """Render and write one observation; returns (index, whether it rendered, peak RSS in kB)."""
    from scenes.images import write_png
    from scenes.observe import sample_factors
    obs, out_dir, task, distractors, size = job
    path = Path(out_dir) / obs.path
    rendered = not _image_whole(path, size)   # written atomically, but a user may delete or truncate one
    if rendered:
        factors = sample_factors(task, obs.state, obs.view, np.random.default_rng(obs.seed), distractors)
        rgb = _RENDERER.render(obs.state, factors, size)
        write_png(path, rgb, {"task": task, "state": obs.state, "view": obs.view, "seed": obs.seed,
                              "distractors": distractors})
    return obs.index, rendered, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _image_whole(path: Path, size: int) -> bool:
    """Whether an image on disk decodes to the dataset's size (a resume re-renders what does not)."""
    if not path.exists():
        return False
    import cv2
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    return image is not None and image.shape[:2] == (size, size)


# -- files --------------------------------------------------------------------------
def read_meta(split_dir: Path) -> dict | None:
    meta = split_dir / "meta.json"
    if not meta.exists():
        return None
    try:
        return json.loads(meta.read_text())
    except (OSError, ValueError):       # ValueError: not JSON, or not even text (UnicodeDecodeError)
        raise BadInput(f"{meta} is not a readable dataset meta.json") from None


def _complete_lines(pairs_path: Path) -> list[dict]:
    """The tuples already written; a partial last line (killed mid-write) is cut off."""
    if not pairs_path.exists():
        return []
    raw = pairs_path.read_bytes()
    end = raw.rfind(b"\n") + 1
    if end < len(raw):
        with open(pairs_path, "r+b") as f:
            f.truncate(end)
    return [json.loads(line) for line in raw[:end].decode().splitlines() if line.strip()]


def check_output(out: Path, config: CollectConfig, resume: bool) -> None:
    """Refuse an output folder we would clobber or cannot write, before writing anything."""
    if out.exists() and not out.is_dir():
        raise BadInput(f"output {out} exists and is a file, not a dataset folder: it is left as it is")
    for split in SPLITS:
        meta = read_meta(out / split)
        if meta is None:
            continue
        if not resume:
            raise DatasetExists(f"{out / split} already holds a dataset ({meta.get('task')}, seed {meta.get('seed')}); "
                           "resume it or choose another output folder")
        mine = config.identity(split)
        theirs = meta.get("identity", {})
        diff = [k for k in mine if theirs.get(k) != mine[k]]
        if diff:
            raise BadInput(f"{out / split} holds a different dataset ({', '.join(f'{k}: {theirs.get(k)!r} vs {mine[k]!r}' for k in diff)}); "
                           "choose another output folder")
    ours = any(read_meta(out / split) is not None for split in SPLITS)
    if out.exists() and not ours and any(p.name != ".collect.lock" for p in out.iterdir()):
        raise BadInput(f"output folder {out} exists, is not empty and holds no dataset of ours: it is left as it "
                       f"is; choose another")
    artefacts.check_writable(out, "output folder")
    _check_disk_space(out, config)


BYTES_PER_IMAGE_256 = 16_000    # a rendered 256x256 PNG is about 15 KB (BM_st: 300 MB for 20001 images)


def _check_disk_space(out: Path, config: CollectConfig) -> None:
    """Refuse a collection the disk cannot hold, before hours of rendering end in a full disk."""
    import shutil
    probe = artefacts.nearest_existing(out)
    images = sum(config.tuples(split) + 1 for split in SPLITS if config.tuples(split))
    need = images * BYTES_PER_IMAGE_256 * (config.size / 256) ** 2
    free = shutil.disk_usage(probe).free
    if need > free:
        raise BadInput(f"{images} images need about {need / 1e9:.1f} GB and {probe} has {free / 1e9:.1f} GB free: "
                       f"collect fewer tuples or choose another place")


def _lock(out: Path):
    """Refuse a second collect writing into the same folder at the same time."""
    import fcntl
    handle = open(out / ".collect.lock", "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise BadInput(f"another collect is writing into {out} right now; wait for it or stop it first") from None
    return handle


def _meta(config: CollectConfig, split: str, tuples: list[dict], complete: bool) -> dict:
    from scenes.world import light_rigs
    n_action = sum(1 for t in tuples if t["s"] == 0)
    return {
        "version": DATASET_VERSION,
        "task": config.task,
        "split": split,
        "views": list(config.views),
        "different_views": config.different_views,
        "seed": split_seed(config.seed, split),
        "image_size": [config.size, config.size],
        "distractors": config.distractors,
        "p_action": P_ACTION,
        "factors_of_variation": FACTORS_OF_VARIATION,
        "light_rigs": light_rigs(),
        "counts": {"tuples": len(tuples), "action_pairs": n_action, "similar_pairs": len(tuples) - n_action,
                   "images": len(tuples) + 1 if tuples else 0},
        "complete": complete,
        "identity": config.identity(split),
    }


def collect(config: CollectConfig, out: str | Path, workers: int = 1, resume: bool = False,
            progress: bool = True) -> dict:
    """Collect the train and holdout splits into `out`; returns a summary with throughput."""
    import time

    from tqdm import tqdm
    validate(config, workers)
    out = Path(out)
    check_output(out, config, resume)
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock(out)   # held until this process ends
    (out / artefacts.MANIFEST).unlink(missing_ok=True)     # changing from here on: whole again at the end
    summary = {"splits": {}, "workers": workers, "peak_worker_rss_mb": 0.0}
    pool = None
    if workers > 1:
        import multiprocessing as mp
        pool = mp.get_context("spawn").Pool(workers, _init_worker,
                                               (config.task, os.environ.get("VTP_LP_SINGLE", "1") == "1", True))
    else:
        _init_worker(config.task, False)
    try:
        for split in SPLITS:
            n = config.tuples(split)
            if n == 0:
                continue
            split_dir = out / split
            (split_dir / "images").mkdir(parents=True, exist_ok=True)
            obs, tuples = plan_episode(config, n, split_seed(config.seed, split))
            pairs_path = split_dir / "pairs.jsonl"
            done = _complete_lines(pairs_path)
            if done != tuples[:len(done)]:
                raise BadInput(f"{pairs_path} does not match the dataset this configuration describes; choose another output folder")
            atomic_write_json(split_dir / "meta.json", _meta(config, split, tuples[:len(done)], False))
            todo = obs[len(done):]    # image len(done) closes the first missing tuple
            # On resume every earlier image is checked too (workers re-render a missing or broken one).
            checked = obs if any((split_dir / "images").iterdir()) else todo
            jobs = [(o, str(split_dir), config.task, config.distractors, config.size) for o in checked]
            t0 = time.perf_counter()
            bar = tqdm(total=len(obs), initial=len(obs) - len(checked), desc=f"{config.task} {split}", unit="img",
                       disable=not progress, dynamic_ncols=True)
            results = pool.imap(_render_one, jobs, chunksize=4) if pool else map(_render_one, jobs)
            n_rendered = 0
            with open(pairs_path, "a") as pairs_file:
                for index, rendered, rss_kb in results:
                    n_rendered += rendered
                    summary["peak_worker_rss_mb"] = max(summary["peak_worker_rss_mb"], rss_kb / 1024)
                    if index - 1 >= len(done):    # image k closes tuple k-1
                        pairs_file.write(json.dumps(tuples[index - 1]) + "\n")
                        pairs_file.flush()
                    bar.update(1)
            bar.close()
            elapsed = time.perf_counter() - t0
            atomic_write_json(split_dir / "meta.json", _meta(config, split, tuples, True))
            summary["splits"][split] = {"tuples": len(tuples), "images_rendered": n_rendered,
                                        "seconds": elapsed, "images_per_s": n_rendered / elapsed if elapsed else 0.0}
    except BaseException:
        if pool:
            pool.terminate()    # interrupted: what is on disk is complete, --resume continues it
        raise
    if pool:
        pool.close()
        pool.join()
    artefacts.write_manifest(out, "dataset")    # last: the dataset is whole, and loading can tell
    lock.close()
    return summary
