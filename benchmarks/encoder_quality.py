"""How well an encoder setting separates states: holdout 1-nearest-neighbour state accuracy.

Trains one model in-process on DIR/train and, for every DIR/holdout image, checks
whether its nearest training encoding shows the same state (ground truth read
here for evaluation only; chance is 1/#states).  Used to choose the faster
defaults and the Siamese changes the README lists.

    .venv/bin/python benchmarks/encoder_quality.py DIR MODEL [--image-size 64] [--epochs 40] [--set key=value ...]
    e.g. --set latent_relu=true --set tau=0.5
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from learning.config import TrainConfig                                            # noqa: E402
from learning.dataset import load_images, load_pairs, training_tuples              # noqa: E402
from learning.metrics import load_states                                            # noqa: E402
from learning.models.encode import encode                                           # noqa: E402
from learning.models.make import make_model                                        # noqa: E402
from learning.train import fit, pick_device                                         # noqa: E402


def nn_state_accuracy(z_train, train_paths, z_hold, hold_paths, data: Path) -> float:
    s_train, s_hold = load_states(data / "train"), load_states(data / "holdout")
    d = ((z_hold[:, None, :] - z_train[None, :, :]) ** 2).sum(-1)
    nearest = d.argmin(axis=1)
    return float(np.mean([s_hold[p] == s_train[train_paths[k]] for p, k in zip(hold_paths, nearest)]))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("data")
    p.add_argument("model")
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--epochs", type=int, default=40)
    p.add_argument("--augment", type=int, default=0)
    p.add_argument("--set", action="append", default=[], help="key=value of TrainConfig")
    args = p.parse_args()
    data = Path(args.data)
    kw = {}
    for item in args.set:
        key, value = item.split("=", 1)
        kw[key] = json.loads(value)
    train, hold = load_pairs(data / "train"), load_pairs(data / "holdout")
    cfg = TrainConfig(model=args.model, image_size=args.image_size, epochs=args.epochs, augment=args.augment,
                      **kw).resolved(train.meta.get("task", ""))
    images, held = load_images(train, cfg.image_size), load_images(hold, cfg.image_size)
    tuples = training_tuples(train.pairs, len(images), cfg.augment, seed=cfg.seed)
    model = make_model(cfg)
    t0 = time.perf_counter()
    curves = fit(model, images, tuples, cfg, pick_device("cpu"), progress=False)
    seconds = time.perf_counter() - t0
    acc = nn_state_accuracy(encode(model, images), train.paths, encode(model, held), hold.paths, data)
    print(f"{args.model} size {cfg.image_size} epochs {cfg.epochs} {kw or ''}: train {seconds:.0f} s, "
          f"final loss {curves[-1]['loss']:.3f}, holdout 1-NN state accuracy {acc:.3f}")


if __name__ == "__main__":
    main()
