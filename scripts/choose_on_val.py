"""Choose one of several candidate runs on the validation split, and copy it to OUT.

    .venv/bin/python scripts/choose_on_val.py --data DATA --runs RUN_A RUN_B ... --out OUT

Every candidate is evaluated on DATA/val with the paper's planning metric (% any, then % all); the best is
copied to OUT (under a temporary name, then renamed), with the table of the choice in OUT.choice.md beside
it.  The holdout is never read here: it is for the figures reported after the choice.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from learning.evaluate import evaluate_run      # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="dataset folder with a val split (collect --val M)")
    parser.add_argument("--runs", nargs="+", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--queries", type=int, default=1000)
    args = parser.parse_args()
    if not (Path(args.data) / "val" / "meta.json").exists():
        print(f"error: {args.data} has no val split (collect it with --val M)", file=sys.stderr)
        return 2
    rows = []
    for run in args.runs:
        r = evaluate_run(run, args.data, args.queries, split="val")
        rows.append((r["pct_any"], r["pct_all"], run, r))
        print(f"{run}: val % any {r['pct_any']:.1f}, % all {r['pct_all']:.1f}, nodes {r['nodes']}", file=sys.stderr)
    best = max(rows, key=lambda row: (row[0], row[1]))
    out = Path(args.out)
    tmp = out.parent / f".{out.name}.choosing-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(best[2], tmp)
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)
    table = ["| run | val % any | val % all | nodes | chosen |", "|---|---|---|---|---|"]
    table += [f"| {run} | {a:.1f} | {al:.1f} | {r['nodes']} | {'yes' if run == best[2] else ''} |"
              for a, al, run, r in rows]
    (out.parent / f"{out.name}.choice.md").write_text("\n".join(table) + "\n")
    print("\n".join(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
