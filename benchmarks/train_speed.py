"""Training time, peak memory and encoding speed of the encoders (issue: learning).

On a 2500-tuple 256x256 dataset (collected here unless --data is given):
- PC-Siamese and CE-Siamese trained with their defaults: wall time (target <= 3.5 min, the paper's GPU figure);
- AE, beta-VAE, PC-AE, PC-VAE: time per epoch (the paper: 500 epochs ~ 2.5 h on a GTX 1080 Ti);
- peak resident memory of each training process (target < 4 GB);
- encoding speed, images/s, for every model;
- a quality check of the faster defaults: holdout 1-nearest-neighbour state accuracy (the ground-truth
  states are read here, for evaluation only) of the Siamese models, with `--compare` also at the
  paper's 100 epochs.

    .venv/bin/python benchmarks/train_speed.py [--data DIR] [--compare]
"""
import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from encoder_quality import nn_state_accuracy  # noqa: E402


def run_train(data, model, out, *extra):
    """Run `cli.py train` in its own process; returns (summary, wall s, peak RSS MB)."""
    cmd = [sys.executable, str(ROOT / "cli.py"), "train", "--data", str(data), "--model", model, "--out", str(out),
           "--force", "--json", *map(str, extra)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    peak = [0]

    def watch():
        p = psutil.Process(proc.pid)
        while proc.poll() is None:
            try:
                peak[0] = max(peak[0], p.memory_info().rss)
            except psutil.Error:
                break
            time.sleep(0.2)
    threading.Thread(target=watch, daemon=True).start()
    stdout, _ = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"training {model} failed (exit {proc.returncode})")
    return json.loads(stdout), time.perf_counter() - t0, peak[0] / 2**20


def nn_accuracy(run, data):
    """Share of holdout images whose nearest training encoding shows the same state."""
    from learning.dataset import load_images, load_pairs
    from learning.run import load_run
    from learning.models.encode import encode
    model, config = load_run(run)
    hold = load_pairs(data / "holdout")
    enc = np.load(Path(run) / "encodings.npz")
    z_hold = encode(model, load_images(hold, config["hyperparameters"]["image_size"]))
    return nn_state_accuracy(enc["z"], list(enc["images"]), z_hold, hold.paths, data)


def encode_speed(run, data, n=500):
    from learning.dataset import load_images, load_pairs
    from learning.run import load_run
    from learning.models.encode import encode
    model, config = load_run(run)
    pairs = load_pairs(data / "train")
    pairs.paths = pairs.paths[:n]
    images = load_images(pairs, config["hyperparameters"]["image_size"])
    encode(model, images[:8])
    t0 = time.perf_counter()
    encode(model, images)
    return len(images) / (time.perf_counter() - t0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--data", help="a collected dataset (DIR with train/ and holdout/)")
    p.add_argument("--compare", action="store_true", help="also train the Siamese models for the paper's 100 epochs")
    args = p.parse_args()
    work = Path(tempfile.mkdtemp(prefix="vtp-bench-"))
    data = Path(args.data) if args.data else work / "bm_ts"
    if not args.data:
        from learning.collect import CollectConfig, collect
        print("collecting box_manipulation (top, side), 2500 + 334 tuples at 256x256 ...", flush=True)
        collect(CollectConfig(task="box_manipulation", views=("top", "side"), pairs=2500, holdout=334, seed=11),
                data, workers=2, progress=False)
    rows = []
    for model in ("pc-siamese", "ce-siamese"):
        summary, wall, peak = run_train(data, model, work / model)
        acc = nn_accuracy(work / model, data)
        rows.append((model, f"{summary['epochs']} epochs", f"{summary['train_seconds']:.0f} s train, {wall:.0f} s in all",
                     f"{peak:.0f} MB", f"{acc:.3f}"))
        print(rows[-1], flush=True)
    if args.compare:
        for model in ("pc-siamese", "ce-siamese"):
            summary, wall, peak = run_train(data, model, work / f"{model}-100", "--epochs", 100)
            acc = nn_accuracy(work / f"{model}-100", data)
            rows.append((model + " (paper: 100 epochs)", "100 epochs", f"{summary['train_seconds']:.0f} s train",
                         f"{peak:.0f} MB", f"{acc:.3f}"))
            print(rows[-1], flush=True)
    for model in ("ae", "beta-vae", "pc-ae", "pc-vae"):
        summary, wall, peak = run_train(data, model, work / model, "--epochs", 1)
        rows.append((model, "1 epoch", f"{summary['train_seconds']:.0f} s per epoch", f"{peak:.0f} MB", "-"))
        print(rows[-1], flush=True)
    summary, wall, peak = run_train(data, "pca", work / "pca")
    rows.append(("pca", "fit", f"{summary['train_seconds']:.1f} s", f"{peak:.0f} MB", "-"))
    print("\n| model | budget | time | peak memory | holdout 1-NN state accuracy |\n|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print("\n| model | encoding speed (images/s, 64 px input, CPU) |\n|---|---|")
    for model in ("pca", "ae", "beta-vae", "pc-ae", "pc-vae", "pc-siamese", "ce-siamese"):
        print(f"| {model} | {encode_speed(work / model, data):.0f} |")
    print(f"\nruns and data in {work}")


if __name__ == "__main__":
    main()
