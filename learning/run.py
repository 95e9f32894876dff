"""The run folder, this module's alone: every file of a run is written here and loaded back from here.

    RUN/config.json          format marker, every hyperparameter, versions, git revision, weights hash
    RUN/weights.safetensors  the model's tensors (safetensors: no pickles anywhere)
    RUN/meta.json            a copy of the training dataset's meta.json
    RUN/curves.csv, curves.png
    RUN/encodings.npz        z of every training image, the (non-augmented) tuples and their actions
    RUN/roadmap.json, .npz   the Latent Space Roadmap built on those encodings (learning/roadmap.py)
    RUN/nodes.json, nodes/   each node's believed state and thumbnail (learning/nodes.py)
    RUN/appearance.npz       layout and colour signatures of training images, to recognise a picture's task
    RUN/manifest.json        the SHA-256 of every other file (written last; checked on loading)

The folder is written under a temporary name and renamed at the end, so a run
folder either is complete or does not exist; any run `train` or `benchmark`
makes can plan.  A run stays as it was trained: what later executions learn
(repairs) is kept beside it, in `RUN.repairs.json`.  Loading checks the format
marker, that every file is there and each one's SHA-256 in manifest.json, so a
file that is not ours, or was changed, is refused instead of loaded.
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core import artefacts
from core.errors import BadInput
from learning.config import TrainConfig

RUN_FORMAT = "visual-tamp-run"
RUN_VERSION = 1


class BadRun(artefacts.BadArtefact):
    """A run folder that is not ours, incomplete, or tampered with."""


def versions() -> dict:
    import sklearn
    import torch
    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__,
            "scikit-learn": sklearn.__version__}


def git_revision() -> str | None:
    try:
        root = Path(__file__).resolve().parents[1]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain"], capture_output=True, text=True, timeout=5)
        return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "") if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def model_tensors(model) -> dict:
    """Name -> numpy array of everything that defines the trained model."""
    if model.net is None:
        return dict(model.tensors())
    return {k: v.detach().cpu().numpy() for k, v in model.net.state_dict().items()}


def _plot_curves(curves: list[dict], path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    keys = [k for k in curves[0] if k not in ("epoch", "seconds", "d_m")]
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3), squeeze=False)
    epochs = [r["epoch"] for r in curves]
    for ax, key in zip(axes[0], keys):
        ax.plot(epochs, [r.get(key, np.nan) for r in curves])
        ax.set_title(key)
        ax.set_xlabel("epoch")
        if all(r.get(key, 1) > 0 for r in curves):
            ax.set_yscale("log")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_manifest(run: str | Path) -> dict:
    """RUN/manifest.json: the SHA-256 of every file of the run, so that loading notices any change."""
    return artefacts.write_manifest(run, "run")


RUN_FILES = ("config.json", "weights.safetensors", "meta.json", "roadmap.json", "roadmap.npz", "nodes.json",
             "appearance.npz", "encodings.npz", "curves.csv")


def repairs_path(run: str | Path) -> Path:
    """Where what executions learn about a run is kept: beside the run folder, never inside it."""
    run = Path(run)
    return run.parent / f"{run.name}.repairs.json"


def check_run_output(out: str | Path, force: bool, inputs: tuple = ()) -> None:
    """Refuse, before any work, an output that would destroy what this tool did not make.

    An existing folder is replaced only when it is a run folder of ours and `force` is set; anything else
    (a file, a folder of the user's, a dataset) is left untouched.  An output inside an input is refused.
    """
    artefacts.check_output_folder(out, "run", replace=force, inputs=inputs, what="run folder")


def write_run(out: Path, model, cfg: TrainConfig, dataset_meta: dict, data_path: str, curves: list[dict],
              encodings: dict, roadmap, force: bool = False, extra: dict | None = None, occupancy=None) -> Path:
    """Write every file of a run under a temporary name, then rename it into place whole."""
    from safetensors.numpy import save_file
    from learning.models.encode import ONNX_FILE, export_onnx
    from learning.nodes import write_appearance, write_nodes
    out = Path(out)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        tensors = {k: np.ascontiguousarray(v) for k, v in model_tensors(model).items()}
        save_file(tensors, str(tmp / "weights.safetensors"), metadata={"format": RUN_FORMAT, "model": cfg.model})
        export_onnx(model, cfg.image_size, tmp / ONNX_FILE)
        if occupancy is not None:
            occupancy.save(tmp)
        keys = sorted({k for r in curves for k in r})
        (tmp / "curves.csv").write_text(",".join(keys) + "\n" + "\n".join(
            ",".join(f"{r.get(k, '')}" for k in keys) for r in curves) + "\n")
        _plot_curves(curves, tmp / "curves.png", f"{cfg.model} on {dataset_meta.get('task')}")
        (tmp / "meta.json").write_text(json.dumps(dataset_meta, indent=2) + "\n")
        np.savez(tmp / "encodings.npz", **encodings)
        roadmap.save(tmp)
        write_nodes(tmp, roadmap, encodings, Path(data_path), dataset_meta.get("task"))
        write_appearance(tmp, Path(data_path), [str(p) for p in encodings["images"]])
        config = {"format": RUN_FORMAT, "version": RUN_VERSION, "model": cfg.model, "task": dataset_meta.get("task"),
                  "hyperparameters": cfg.to_dict(), "model_state": model.extra_state() if hasattr(model, "extra_state") else {},
                  "data": os.path.relpath(Path(data_path).resolve(), out.resolve().parent / out.name), "versions": versions(), "git_revision": git_revision(),
                  "weights_sha256": artefacts.sha256(tmp / "weights.safetensors"), **(extra or {})}
        (tmp / "config.json").write_text(json.dumps(config, indent=2) + "\n")
        write_manifest(tmp)                     # last: it covers every other file
        check_run_output(out, force)            # again: it may have changed while training
        artefacts.replace_folder(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def read_config(run: Path) -> dict:
    run = Path(run)
    path = run / "config.json"
    if not run.is_dir():
        raise BadRun(f"run folder {run} does not exist")
    try:
        config = json.loads(path.read_text())
    except (OSError, ValueError):       # ValueError: not JSON, or not even text (UnicodeDecodeError)
        raise BadRun(f"{run} is not a run folder of ours (no readable config.json)") from None
    if not isinstance(config, dict) or config.get("format") != RUN_FORMAT:
        raise BadRun(f"{run} is not a run folder of ours (config.json lacks the {RUN_FORMAT} marker)")
    return config


def training_split(run: str | Path, config: dict) -> Path:
    """Where the run's training split was when it was trained (config.json keeps it relative to the run)."""
    return Path(run) / config["data"]


def checked_config(run: str | Path) -> tuple[dict, dict]:
    """(config.json, the manifest's file digests) of a run folder, after checking it is ours, complete and
    unchanged."""
    run = Path(run)
    config = read_config(run)
    missing = [name for name in RUN_FILES if not (run / name).exists()]
    if missing:
        raise BadRun(f"run {run} is incomplete: it has no {', '.join(missing)}")
    manifest = artefacts.check_manifest(run, "run", RUN_FILES)   # every file, the weights included, unchanged
    return config, manifest["files"]


def load_run(run: str | Path):
    """(model, config dict) of a run folder, after checking it is ours and unchanged."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file
    from learning.models.make import make_model
    run = Path(run)
    config, _ = checked_config(run)
    weights = run / "weights.safetensors"
    try:
        tensors = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as e:
        raise BadRun(f"{weights} is not a readable safetensors file: {e}") from None
    cfg = TrainConfig.from_dict(config["hyperparameters"])
    model = make_model(cfg, seeded=False)      # the weights are loaded below
    try:
        if model.net is None:
            model.load_tensors(tensors)
        else:
            import torch
            model.net.load_state_dict({k: torch.from_numpy(v) for k, v in tensors.items()})
            model.net.eval()
    except (KeyError, RuntimeError) as e:
        raise BadRun(f"{weights} does not fit a {cfg.model} model: {str(e).splitlines()[0]}") from None
    if hasattr(model, "load_extra_state"):
        model.load_extra_state(config.get("model_state", {}))
    return model, config


@dataclass
class Run:
    """A loaded run: what planning needs, with the encoding of camera images beside the model."""
    path: Path
    task: str
    model: object
    config: dict
    roadmap: object
    nodes: list                             # nodes.json entries (believed state, image)
    appearance: np.ndarray                  # signatures of training images (learning.nodes), to recognise the task
    distractors: int = 0                    # as in its training data: what the camera checks render
    appearance_reach: float | None = None   # from appearance.npz (an older run's: filled on first use)
    colours: np.ndarray | None = None       # colour signatures of the same images (None: an older run)
    colour_reach: tuple | None = None       # (farthest, floor), as appearance_reach (pipeline.choose_run)
    occupancy: object | None = None         # the per-cell occupancy reader (learning/occupancy.py); None: an older run

    def encode(self, rgbs: list[np.ndarray]) -> np.ndarray:
        """Square uint8 images of any size -> their encodings, resized as the training images were."""
        from learning.models.encode import encode, model_input
        size = self.config["hyperparameters"]["image_size"]
        return encode(self.model, np.stack([model_input(rgb, size) for rgb in rgbs]))

    def locate(self, rgb: np.ndarray) -> tuple[int | None, float]:
        """The roadmap node an image lands in (None beyond the nearest node's radius) and its distance."""
        node, dist = self.roadmap.nearest(self.encode([rgb])[0])
        return (node if node >= 0 and dist <= self.roadmap.radius[node] else None), dist


def load_planning_run(run: str | Path) -> Run:
    """Everything of a run folder that planning uses, checked complete."""
    from learning.models.encode import ONNX_FILE, OnnxEncoder
    from learning.nodes import load_appearance, load_nodes
    from learning.roadmap import Roadmap
    run = Path(run)
    config, signed = checked_config(run)
    if ONNX_FILE in signed:
        try:
            model = OnnxEncoder(run / ONNX_FILE)        # no torch: the exported encoder (signed like the weights)
        except Exception as error:      # OpenCV's own error type: the file is not a network it reads
            raise BadRun(f"{run / ONNX_FILE} is not a readable ONNX encoder: {str(error).splitlines()[0]}") from None
    else:
        model, config = load_run(run)
    try:
        roadmap = Roadmap.load(run)
        nodes = load_nodes(run)
        appearance, colours, reaches = load_appearance(run)
        meta = json.loads((run / "meta.json").read_text())
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as error:
        raise BadRun(f"run {run} has an unreadable roadmap, nodes, appearance or meta file: {error}") from None
    if len(nodes) != roadmap.n_nodes:
        raise BadRun(f"run {run}: nodes.json describes {len(nodes)} nodes, its roadmap has {roadmap.n_nodes}")
    colour_reach = (reaches["colour_reach"], reaches["colour_floor"]) if "colour_reach" in reaches else None
    return Run(run, config["task"], model, config, roadmap, nodes, appearance,
               distractors=int(meta.get("distractors", 0) or 0), colours=colours,
               appearance_reach=reaches.get("layout_reach"), colour_reach=colour_reach,
               occupancy=_occupancy_reader(run, config, signed))


def _occupancy_reader(run: Path, config: dict, signed: dict):
    """The run's exported occupancy head (signed like the weights), or None for a run trained without one."""
    from learning.occupancy import ONNX_FILE, OnnxOccupancy
    if ONNX_FILE not in signed:
        return None
    try:
        return OnnxOccupancy(run / ONNX_FILE, int(config["occupancy_head"]["image_size"]))
    except (KeyError, TypeError, ValueError):
        raise BadRun(f"run {run}: config.json does not describe its occupancy head") from None
    except Exception as error:      # OpenCV's own error type: the file is not a network it reads
        raise BadRun(f"{run / ONNX_FILE} is not a readable ONNX network: {str(error).splitlines()[0]}") from None
