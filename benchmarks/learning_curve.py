"""How little data suffices: % any on the holdout against training tuples, per family, at the defaults.

For each family and size N, `cli.py collect --pairs N --val 0 --seed SEED` (the holdout is the same for every
N: its own seed and the paper's size), `cli.py train --model MODEL` with the defaults of this commit (chosen
on the val splits of the budget tables), `cli.py evaluate` on the holdout (1000 queries).  One run a point
(seed 0).  Finished points are reused, so a stopped run resumes.  Writes OUT/learning_curve.md, .csv and .png.
`--readers roadmap,head` also reads each point's queries as `plan` does (`evaluate --reader head`: the run's
occupancy head, which `train` fits; runs trained before it get one from scripts/add_occupancy_heads.py).

    .venv/bin/python benchmarks/learning_curve.py --data DIR --out OUT [--families bs_f,sa_5d,bm_st]
        [--sizes 500,1000,2500,5000] [--model ce-siamese] [--seed 31] [--readers roadmap,head]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from learning.families import FAMILIES         # noqa: E402


def cli(*args) -> dict:
    done = subprocess.run([sys.executable, str(ROOT / "cli.py"), *map(str, args), "--json"], capture_output=True,
                          text=True, env={**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")})
    if done.returncode != 0:
        raise SystemExit(f"cli.py {' '.join(map(str, args))} failed: {done.stderr.strip().splitlines()[-1:]}")
    return json.loads(done.stdout)


def point(data: Path, family: str, n: int, model: str, seed: int) -> dict:
    folder = data / f"{family}_{n}"
    result = folder / f"{model}_holdout.json"
    if result.exists():
        return json.loads(result.read_text())
    cli("collect", *FAMILIES[family], "--pairs", n, "--val", 0, "--seed", seed, "--resume", "--workers", 2,
        "--out", folder / "data")
    train = cli("train", "--data", folder / "data", "--model", model, "--force", "--out", folder / model)
    scores = cli("evaluate", "--run", folder / model, "--data", folder / "data", "--split", "holdout")
    doc = {"family": family, "tuples": n, "model": model, "train_seconds": train["train_seconds"], **scores}
    result.write_text(json.dumps(doc))
    return doc


def head_point(data: Path, family: str, n: int, model: str, roadmap: dict) -> dict | None:
    """The same point's holdout queries read by `plan`'s rule (the run's occupancy head); None for a run
    without a head (the point is left out of that reader's line, and its cell reads "-")."""
    from learning.occupancy import ONNX_FILE
    folder = data / f"{family}_{n}"
    result = folder / f"{model}_holdout_head.json"
    if not result.exists():
        if not (folder / model / ONNX_FILE).exists():
            return None
        scores = cli("evaluate", "--run", folder / model, "--data", folder / "data", "--split", "holdout",
                     "--reader", "head")
        result.write_text(json.dumps({**roadmap, **scores}))
    return json.loads(result.read_text())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--families", default="bs_f,sa_5d,bm_st")
    p.add_argument("--sizes", default="500,1000,2500,5000")
    p.add_argument("--model", default="ce-siamese")
    p.add_argument("--seed", type=int, default=31)
    p.add_argument("--readers", default="roadmap", help="roadmap (the paper's) and/or head (as `plan` reads)")
    args = p.parse_args()
    readers = args.readers.split(",")
    data, out = Path(args.data), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    families, sizes = args.families.split(","), [int(x) for x in args.sizes.split(",")]
    rows = []
    for family in families:
        for n in sizes:
            r = point(data, family, n, args.model, args.seed)
            rows += [{**r, "reader": "roadmap"}] if "roadmap" in readers else []
            head = head_point(data, family, n, args.model, r) if "head" in readers else None
            rows += [{**head, "reader": "head"}] if head is not None else []
            print(f"{family} {n}: % any {r['pct_any']:.1f} (refused {r['pct_refused']:.1f}), |V| {r['nodes']}, "
                  f"train {r['train_seconds']:.0f} s", file=sys.stderr, flush=True)
    by = {(r["family"], r["tuples"], r["reader"]): r for r in rows}
    md = [f"{args.model}, defaults of this commit, seed {args.seed}; % any on each family's holdout "
          f"(1000 queries), one run a point; reader: roadmap = the nearest node (the paper's), head = as `plan` "
          f"reads (the occupancy head)", "",
          "| family | reader | " + " | ".join(f"{n} tuples" for n in sizes) + " |", "|---" * (len(sizes) + 2) + "|"]
    md += [f"| {f} | {reader} | " + " | ".join(f"{by[(f, n, reader)]['pct_any']:.1f}" if (f, n, reader) in by else "-"
                                             for n in sizes) + " |" for f in families for reader in readers]
    (out / "learning_curve.md").write_text("\n".join(md) + "\n")
    (out / "learning_curve.csv").write_text(
        "family,tuples,reader,pct_any,pct_refused,nodes,edges,train_seconds\n" + "".join(
            f"{r['family']},{r['tuples']},{r['reader']},{r['pct_any']},{r['pct_refused']},{r['nodes']},{r['edges']},"
            f"{r['train_seconds']:.1f}\n" for r in rows))
    import matplotlib
    import matplotlib.ticker
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, f in enumerate(families):
        for reader in readers:
            read = [n for n in sizes if (f, n, reader) in by]
            ax.plot(read, [by[(f, n, reader)]["pct_any"] for n in read], marker="o", color=f"C{k}",
                    ls="-" if reader == "roadmap" else "--", label=f if len(readers) == 1 else f"{f}, {reader}")
    ax.axhline(99, color="grey", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())       # no 2x10^3 labels between ours
    ax.set_xticks(sizes, [str(n) for n in sizes])
    ax.set_xlabel("training tuples")
    ax.set_ylabel("% any (holdout)")
    ax.set_title(f"{args.model}: how little data suffices")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png", dpi=120)
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
