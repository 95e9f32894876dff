"""Why a run plans badly: the encoder's ceiling, and the roadmap's settings tried on the same encodings.

For a trained run it prints
  * holdout 1-NN state accuracy (nearest training encoding, the model's metric): what the encoder allows;
  * for each roadmap setting (HDBSCAN m, min_samples, selection method): |V|, |E|, c_e, noise share,
    the share of holdout images whose nearest node shows their state ("node acc"), and % any / % all /
    refused / unreachable over the same queries `cli.py evaluate` draws.
Ground truth is read here for evaluation only.

    .venv/bin/python benchmarks/roadmap_sweep.py RUN DATA [--m 5,3,2] [--min-samples 0,1,2] [--selection eom,leaf]
        [--support 1,2] [--deterministic 1,0] [--radius-scale 2,2.5,3] [--split val|holdout] [--worst N]

`--gap-fraction F,..` tries a refusal radius of at least F x the distance from a node to its nearest other
node (F = 0.5: accept any image nearer its node than half-way to the next one), which does not shrink
when longer training draws the training images together; not the roadmap's rule, a what-if.

`--worst N` lists the N holdout images farthest from their nearest node of the run's own roadmap, in units
of that node's refusal radius (> 1: refused) and of its spread (the radius over the scale: the 95th percentile
of its members' distances, at least the median node's), with their state, view and whether the node shows it.
"""
import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from learning.dataset import load_images, load_pairs                                   # noqa: E402
from learning.metrics import edge_correctness, load_states, node_states, planning_scores  # noqa: E402
from learning.roadmap import Roadmap, distances                                        # noqa: E402
from learning.run import load_run, training_split                                                     # noqa: E402
from learning.models.encode import encode                                              # noqa: E402


def nearest_ratio(points: np.ndarray, roadmap, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """Each point's distance to its nearest node over that node's radius (> 1: refused), and that node."""
    d = distances(points, roadmap.centers, metric)
    k = d.argmin(axis=1)
    return d[np.arange(len(k)), k] / roadmap.radius[k], k


def nearest_gap(roadmap) -> np.ndarray:
    """Each node's distance to its nearest other node."""
    gaps = distances(roadmap.centers, roadmap.centers, roadmap.metric)
    np.fill_diagonal(gaps, np.inf)
    return gaps.min(axis=1)


def print_worst(roadmap, z_hold, hold, hold_states, train_states, hold_dir: Path, n: int) -> None:
    views = {}
    with open(hold_dir / "pairs.jsonl") as f:
        for line in f:
            row = json.loads(line)
            views[row["i"]], views[row["j"]] = row.get("view_i"), row.get("view_j")
    truth = node_states(roadmap.labels, train_states, roadmap.n_nodes)
    ratio, k = nearest_ratio(z_hold, roadmap, roadmap.metric)
    print(f"run's roadmap: median node radius {np.median(roadmap.radius / nearest_gap(roadmap)):.3f} of the distance to "
          f"the nearest other node; holdout distance in radii p99 {np.percentile(ratio, 99):.2f}, max {ratio.max():.2f}")
    print(f"holdout images farthest from their nearest node (run's roadmap, radius scale {roadmap.radius_scale}):")
    for i in np.argsort(-ratio)[:n]:
        path = hold.paths[i]
        print(f"  {path}: {ratio[i]:.2f} radii ({ratio[i] * roadmap.radius_scale:.2f} x its spread) "
              f"from node {k[i]}, state {hold_states[i]}, view {views.get(path)}, "
              f"node shows it: {truth[k[i]] == hold_states[i]}")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("data")
    p.add_argument("--m", default="5")
    p.add_argument("--min-samples", default="0", help="0: HDBSCAN's default (= m)")
    p.add_argument("--selection", default="eom")
    p.add_argument("--support", default="1", help="minimum action pairs an edge needs")
    p.add_argument("--deterministic", default="1", help="1, 0 or 1,0: one target per node and action")
    p.add_argument("--radius-scale", default="", help="comma-separated refusal radius scales (default: the roadmap's)")
    p.add_argument("--foreign", help="a dataset folder of another task: its images should be refused")
    p.add_argument("--queries", type=int, default=1000)
    p.add_argument("--gap-fraction", default="", help="comma-separated F: radius at least F x the nearest node gap")
    p.add_argument("--worst", type=int, default=0, help="list the N holdout images farthest from their node")
    p.add_argument("--split", default="holdout", choices=("val", "holdout"),
                   help="the split measured on: val to choose a setting, holdout to report it (images of that split "
                        "are called 'holdout' in the printout either way)")
    p.add_argument("--train", help="the run's training split, for its true states (default: DATA/train, else the "
                                   "path the run was trained from)")
    args = p.parse_args()
    run, data = Path(args.run), Path(args.data)
    model, config = load_run(run)
    task = config["task"]
    enc = np.load(run / "encodings.npz", allow_pickle=False)
    z, pairs, actions = enc["z"], enc["pairs"], enc["actions"]
    record_keys = enc["record_keys"] if "record_keys" in enc.files else None
    train_dir = Path(args.train) if args.train else (data / "train" if (data / "train").exists() else training_split(run, config))
    s_train = load_states(train_dir)
    train_states = [s_train[q] for q in enc["images"]]
    hold = load_pairs(data / args.split)
    z_hold = encode(model, load_images(hold, config["hyperparameters"]["image_size"]))
    s_hold = load_states(data / args.split)
    hold_states = [s_hold[q] for q in hold.paths]
    metric = Roadmap.load(run).metric
    nn = distances(z_hold, z, metric).argmin(axis=1)
    acc = np.mean([hold_states[k] == train_states[n] for k, n in enumerate(nn)])
    print(f"{config['model']} ({metric}): holdout 1-NN state accuracy {acc:.3f} over {len(z_hold)} images, "
          f"{len(set(train_states))} train states, {len(set(hold_states))} holdout states")
    if args.worst:
        print_worst(Roadmap.load(run), z_hold, hold, hold_states, train_states, data / args.split, args.worst)
    foreign = None
    if args.foreign:
        fdir = Path(args.foreign) / "holdout" if (Path(args.foreign) / "holdout").exists() else Path(args.foreign) / "train"
        foreign = encode(model, load_images(load_pairs(fdir), config["hyperparameters"]["image_size"]))
    print("m  ms sel  sup det  |V|  |E|   c_e  noise  node_acc  refused_img  %any  %all  refused  unreach  fit_s")
    for m in [int(x) for x in args.m.split(",")]:
        for ms in [int(x) for x in args.min_samples.split(",")]:
            for sel, sup, det in [(a, int(b), bool(int(c))) for a in args.selection.split(",")
                                  for b in args.support.split(",") for c in args.deterministic.split(",")]:
                t0 = time.perf_counter()
                rm = Roadmap.fit(z, pairs, actions, m, metric, min_samples=ms or None, selection=sel,
                                  min_support=sup, deterministic=det, record_keys=record_keys)
                fit_s = time.perf_counter() - t0
                if rm.n_nodes == 0:
                    print(f"{m:<2} {ms:<2} {sel:<4} {sup:<3}  {int(det)}  no clusters (all noise)", flush=True)
                    continue
                truth = node_states(rm.labels, train_states, rm.n_nodes)
                ratio, k = nearest_ratio(z_hold, rm, metric)
                node_acc = np.mean([truth[n] == s for n, s in zip(k, hold_states)])
                refused_img = np.mean(ratio > 1)
                ps = planning_scores(rm, truth, z_hold, hold_states, task, args.queries, 0)
                print(f"{m:<2} {ms:<2} {sel:<4} {sup:<3}  {int(det)}  {rm.n_nodes:>4} {rm.n_edges:>4} {edge_correctness(rm, truth, task):5.2f} "
                      f"{(rm.labels < 0).mean():6.2f} {node_acc:9.3f} {refused_img:12.3f} {ps['pct_any']:5.1f} "
                      f"{ps['pct_all']:5.1f} {ps['pct_refused']:8.1f} {ps['pct_unreachable']:8.1f} {fit_s:6.2f}",
                      flush=True)
                line = (f"      holdout distance/radius of the nearest node: median {np.median(ratio):.2f}, "
                        f"p99 {np.percentile(ratio, 99):.2f}, max {ratio.max():.2f}")
                if foreign is not None:
                    fratio, _ = nearest_ratio(foreign, rm, metric)
                    line += (f"; foreign images: min {fratio.min():.2f}, p5 {np.percentile(fratio, 5):.2f}, "
                             f"median {np.median(fratio):.2f} (refused at scale 1: {np.mean(fratio > 1):.3f})")
                print(line, flush=True)
                for fraction in [float(x) for x in args.gap_fraction.split(",") if x]:
                    rg = dataclasses.replace(rm, radius=np.maximum(rm.radius, fraction * nearest_gap(rm)))
                    ps = planning_scores(rg, truth, z_hold, hold_states, task, args.queries, 0)
                    text = (f"      radius >= {fraction} x nearest node gap: % any {ps['pct_any']:.1f}, refused "
                            f"{ps['pct_refused']:.1f} %, holdout images refused {np.mean(nearest_ratio(z_hold, rg, metric)[0] > 1):.3f}")
                    if foreign is not None:
                        text += f", foreign images refused {np.mean(nearest_ratio(foreign, rg, metric)[0] > 1):.3f}"
                    print(text, flush=True)
                for scale in [float(x) for x in args.radius_scale.split(",") if x]:
                    rs = Roadmap.fit(z, pairs, actions, m, metric, min_samples=ms or None, selection=sel,
                                     min_support=sup, deterministic=det, radius_scale=scale, record_keys=record_keys)
                    ps = planning_scores(rs, truth, z_hold, hold_states, task, args.queries, 0)
                    scaled, _ = nearest_ratio(z_hold, rs, metric)
                    text = (f"      radius scale {scale}: % any {ps['pct_any']:.1f}, refused {ps['pct_refused']:.1f} %, "
                            f"holdout images refused {np.mean(scaled > 1):.3f}")
                    if foreign is not None:
                        text += f", foreign images refused {np.mean(nearest_ratio(foreign, rs, metric)[0] > 1):.3f}"
                    print(text, flush=True)


if __name__ == "__main__":
    main()
