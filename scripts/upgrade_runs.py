"""Bring run folders written by an older `train` up to what planning reads fast, and sign them again.

Adds what `train` now writes itself: encoder.onnx (the encoder for OpenCV's DNN module: planning then
never imports torch) and the appearance reaches in appearance.npz (so that planning need not compare
thousands of training images with each other).  The shipped defaults were upgraded with
    .venv/bin/python scripts/upgrade_runs.py models/box_manipulation models/box_stacking models/shelf_arrangement
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learning.models.encode import ONNX_FILE, export_onnx           # noqa: E402
from learning.nodes import load_appearance, save_appearance         # noqa: E402
from learning.run import load_run, write_manifest                   # noqa: E402


def upgrade(folder: Path) -> list[str]:
    """What was added to the run folder (after checking it is ours and unchanged)."""
    model, config = load_run(folder)
    added = []
    if not (folder / ONNX_FILE).exists() and export_onnx(model, config["hyperparameters"]["image_size"],
                                                        folder / ONNX_FILE):
        added.append(ONNX_FILE)
    signatures, colours, reaches = load_appearance(folder)
    if not reaches and colours is not None:
        save_appearance(folder, signatures, colours)
        added.append("appearance reaches")
    if added:
        write_manifest(folder)
    return added


def main(folders: list[str]) -> int:
    for folder in folders:
        added = upgrade(Path(folder))
        print(f"{folder}: " + (f"added {', '.join(added)}; manifest signed again" if added else "up to date"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
