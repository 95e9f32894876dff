"""The paper's table for one dataset family, one model at a time, with per-model epochs and reuse.

`cli.py benchmark` trains every model with its default epochs (or one `--epochs` for all).  On this
2-core CPU the reconstruction models cannot train their 30 default epochs on the 10000-20000-tuple
datasets some families need, so this script lets each row say its epochs (`ae:3`), runs the jobs one
after the other in this process (one thread), and reuses a run folder (and its evaluation) whose
hyperparameters are exactly what the row asks for (where only the roadmap's settings differ, the roadmap is
rebuilt from the run's encodings, as `train` would have built it).  The table is `learning.benchmark`'s, so the same
columns, bold marks, CSV and t-SNE figure as `cli.py benchmark`.

    .venv/bin/python benchmarks/family_table.py --data DIR --out OUT [--models raw,pca,pc-siamese,ce-siamese,ae:3]
        [--augment N] [--seed 0] [--queries 1000] [--reuse-from PLAIN_OUT]

An augmented table (`--augment N`) reuses, for the models that never see augmented tuples (CE-Siamese, AE,
beta-VAE, PCA, raw: checked on the data, `learning.train.sees_augmented_tuples`), the plain table's runs
of the same data: `--reuse-from PLAIN_OUT` names that table's OUT.  Those runs are read, never changed.

DIR is a dataset folder that `cli.py collect` wrote (DIR/train, DIR/holdout); OUT gets runs/, table.md,
table.csv, tsne.png and rows.json.
"""
import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from learning.benchmark import tables, tsne_figure          # noqa: E402
from learning.config import TABLE_ROWS, TrainConfig         # noqa: E402


SHIPPABLE = ("pc-siamese", "ce-siamese")    # the rows a shipped default is chosen from (scripts/make_default_runs.sh)


def row_config(model: str, epochs, augment: int, seed: int, **kw) -> TrainConfig:
    """A row's training settings.  The table reads the roadmap alone; only the rows a shipped default can come
    from fit the occupancy head (`plan` and `evaluate --reader head` need it; on one core a head costs
    minutes)."""
    return TrainConfig(model=model, augment=augment, seed=seed, epochs=epochs, occupancy_head=model in SHIPPABLE,
                       **kw)


def wanted(model: str, epochs, augment: int, seed: int, task: str) -> dict:
    cfg = row_config(model, epochs, augment, seed).resolved(task).to_dict()
    cfg.pop("device")
    return cfg


ROADMAP_KEYS = ("min_cluster_size", "min_samples", "cluster_selection", "min_edge_support", "deterministic_actions",
                "radius_scale")


def reusable(run: Path, hyper: dict, data: Path, augment_blind: bool = False) -> str | None:
    """"same": the run is what the row asks for; "roadmap": the same model, only the roadmap's settings differ
    (the roadmap is rebuilt from the run's encodings); None: train again.  `augment_blind`: the model trains
    on the same tuples whatever `augment` is, so a run that differs only there is the same run."""
    try:
        config = json.loads((run / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    have = dict(config.get("hyperparameters", {}))
    have.pop("device", None)
    if Path(config.get("data", "")).resolve() != (data / "train").resolve():
        return None
    if augment_blind:
        have["augment"] = hyper.get("augment")
    if have == hyper:
        return "same"
    model_keys = set(have) | set(hyper)
    if all(have.get(k) == hyper.get(k) for k in model_keys - set(ROADMAP_KEYS)):
        return "roadmap"
    return None


def rebuild_roadmap(run: Path, hyper: dict) -> None:
    """Refit the run's roadmap from its encodings with the row's roadmap settings; config.json says so."""
    import numpy as np
    from learning.roadmap import Roadmap, metric_for
    from core.files import atomic_write_json
    config = json.loads((run / "config.json").read_text())
    enc = np.load(run / "encodings.npz", allow_pickle=False)
    t0 = time.perf_counter()
    rm = Roadmap.fit(enc["z"], enc["pairs"], enc["actions"], hyper["min_cluster_size"], metric_for(config["model"]),
                     min_samples=hyper["min_samples"], selection=hyper["cluster_selection"],
                     min_support=hyper["min_edge_support"], deterministic=hyper["deterministic_actions"],
                     radius_scale=hyper["radius_scale"],
                     record_keys=enc["record_keys"] if "record_keys" in enc.files else None)
    rm.save(run)
    config["hyperparameters"].update({k: hyper[k] for k in ROADMAP_KEYS})
    config["roadmap"] = {"nodes": rm.n_nodes, "edges": rm.n_edges, "seconds": time.perf_counter() - t0,
                         "noise_share": float((rm.labels < 0).mean()), "rebuilt": True}
    atomic_write_json(run / "config.json", config)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--data", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--models", default=",".join(TABLE_ROWS), help="comma-separated, each MODEL or MODEL:EPOCHS")
    p.add_argument("--augment", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--queries", type=int, default=1000)
    p.add_argument("--reuse-from", help="a plain table's OUT whose runs serve the models blind to --augment")
    args = p.parse_args()
    import torch
    torch.set_num_threads(1)
    from learning.dataset import load_pairs
    from learning.evaluate import evaluate_run
    from learning.train import sees_augmented_tuples, train_run
    data, out = Path(args.data), Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    train_pairs = load_pairs(data / "train")
    task = train_pairs.meta["task"]
    rows, models = [], []
    for item in args.models.split(","):
        model, _, ep = item.partition(":")
        epochs = int(ep) if ep else None
        run = out / "runs" / model
        hyper = wanted(model, epochs, args.augment, args.seed, task)
        t0 = time.perf_counter()
        plain = Path(args.reuse_from) / "runs" / model if args.reuse_from else None
        reuse = reusable(run, hyper, data)
        if (reuse is None and plain is not None and args.augment > 0
                and reusable(plain, hyper, data, augment_blind=True) == "same"
                and not sees_augmented_tuples(
                    row_config(model, epochs, args.augment, args.seed).resolved(task),
                    train_pairs.pairs, len(train_pairs.paths))):
            print(f"{model}: never sees augmented tuples; reusing the plain table's {plain}", file=sys.stderr, flush=True)
            run, reuse = plain, "plain"
        if reuse == "same":
            print(f"{model}: reusing {run}", file=sys.stderr, flush=True)
        elif reuse == "roadmap":
            print(f"{model}: reusing {run}, rebuilding its roadmap", file=sys.stderr, flush=True)
            rebuild_roadmap(run, hyper)
        elif reuse is None:
            cfg = row_config(model, epochs, args.augment, args.seed, device="cpu")
            train_run(str(data), cfg, str(run), force=True, progress=False)
        config = json.loads((run / "config.json").read_text())
        key = {"weights": config.get("weights_sha256"), "data": str(data.resolve()), "queries": args.queries,
               "seed": args.seed, "roadmap": config.get("roadmap")}
        cache = run.parent / f"{model}_eval.json"
        cached = json.loads(cache.read_text()) if cache.exists() else {}
        figure = run.parent / f"{model}_tsne.png"
        if cached.get("key") == key and figure.exists():
            result = cached["result"]
        else:
            result = evaluate_run(str(run), str(data), args.queries, tsne=str(out / "runs" / f"{model}_tsne.png"),
                                  seed=args.seed)
            (out / "runs" / f"{model}_eval.json").write_text(json.dumps({"key": key, "result": result}))
            figure = out / "runs" / f"{model}_tsne.png"
        if figure.parent != out / "runs":                 # a plain table's run: its figure joins this one
            shutil.copyfile(figure, out / "runs" / figure.name)
        result = {**result, "train_seconds": config.get("train_seconds"), "epochs": config["hyperparameters"]["epochs"]}
        rows.append(result)
        models.append(model)
        print(f"{model}: {config['hyperparameters']['epochs']} epochs, train {config.get('train_seconds', 0):.0f} s; "
              f"|V| {result['nodes']} |E| {result['edges']} c_e {result['c_e']:.2f} % any {result['pct_any']:.1f} "
              f"(refused {result['pct_refused']:.1f}, noise {result['noise_share']:.2f}) "
              f"[{time.perf_counter() - t0:.0f} s]", file=sys.stderr, flush=True)
    md, csv_text = tables(rows, task)
    (out / "table.md").write_text(md)
    (out / "table.csv").write_text(csv_text)
    (out / "rows.json").write_text(json.dumps(rows, indent=1))
    tsne_figure(out, models)
    print(md)


if __name__ == "__main__":
    main()
