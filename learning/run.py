"""The run folder: what `train` writes and everything downstream loads.

    RUN/config.json          format marker, every hyperparameter, versions, git revision, weights hash
    RUN/weights.safetensors  the model's tensors (safetensors: no pickles anywhere)
    RUN/meta.json            a copy of the training dataset's meta.json
    RUN/curves.csv, curves.png
    RUN/encodings.npz        z of every training image, the (non-augmented) tuples and their actions
    RUN/roadmap.json, .npz   the Latent Space Roadmap built on those encodings (learning/roadmap.py)

The folder is written under a temporary name and renamed at the end, so a run
folder either is complete or does not exist.  Loading checks the format
marker and the weights' SHA-256, so a file that is not ours, or was changed,
is refused instead of loaded.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
from pathlib import Path

import numpy as np

from learning.config import TrainConfig

RUN_FORMAT = "visual-tamp-run"
RUN_VERSION = 1


class BadRun(ValueError):
    """A run folder that is not ours, incomplete, or tampered with."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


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


def write_run(out: Path, model, cfg: TrainConfig, dataset_meta: dict, data_path: str, curves: list[dict],
              encodings: dict, force: bool = False, extra: dict | None = None, roadmap=None) -> Path:
    from safetensors.numpy import save_file
    out = Path(out)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        tensors = {k: np.ascontiguousarray(v) for k, v in model_tensors(model).items()}
        save_file(tensors, str(tmp / "weights.safetensors"), metadata={"format": RUN_FORMAT, "model": cfg.model})
        keys = sorted({k for r in curves for k in r})
        (tmp / "curves.csv").write_text(",".join(keys) + "\n" + "\n".join(
            ",".join(f"{r.get(k, '')}" for k in keys) for r in curves) + "\n")
        _plot_curves(curves, tmp / "curves.png", f"{cfg.model} on {dataset_meta.get('task')}")
        (tmp / "meta.json").write_text(json.dumps(dataset_meta, indent=2) + "\n")
        np.savez(tmp / "encodings.npz", **encodings)
        if roadmap is not None:
            roadmap.save(tmp)
        config = {"format": RUN_FORMAT, "version": RUN_VERSION, "model": cfg.model, "task": dataset_meta.get("task"),
                  "hyperparameters": cfg.to_dict(), "model_state": model.extra_state() if hasattr(model, "extra_state") else {},
                  "data": str(data_path), "versions": versions(), "git_revision": git_revision(),
                  "weights_sha256": _sha256(tmp / "weights.safetensors"), **(extra or {})}
        (tmp / "config.json").write_text(json.dumps(config, indent=2) + "\n")
        if out.exists():
            if not force:
                raise BadRun(f"run folder {out} exists; pass --force to replace it")
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old)
        else:
            os.replace(tmp, out)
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
    except (OSError, json.JSONDecodeError):
        raise BadRun(f"{run} is not a run folder of ours (no readable config.json)") from None
    if not isinstance(config, dict) or config.get("format") != RUN_FORMAT:
        raise BadRun(f"{run} is not a run folder of ours (config.json lacks the {RUN_FORMAT} marker)")
    return config


def load_run(run: str | Path):
    """(model, config dict) of a run folder, after checking it is ours and unchanged."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file
    from learning.train import make_model
    run = Path(run)
    config = read_config(run)
    weights = run / "weights.safetensors"
    if not weights.exists():
        raise BadRun(f"{run} has no weights.safetensors")
    if _sha256(weights) != config.get("weights_sha256"):
        raise BadRun(f"{weights} does not match its recorded SHA-256: the model file was changed or replaced")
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
