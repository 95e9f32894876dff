"""Collection throughput and worker memory (issue: worlds and data).

Collects a fresh dataset with N workers at 256x256 into a temporary folder and
prints images/s (world building excluded and included), the ratio to the
renderer-only limit of ~130 frames/s on two cores (15 ms a frame), and the
peak resident memory of a worker.

    .venv/bin/python benchmarks/collect_throughput.py [--task T] [--views V] [--pairs N] [--workers W]
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from learning.collect import CollectConfig, collect  # noqa: E402

RENDER_LIMIT = 130.0   # frames/s: ~15 ms a frame on each of two cores


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="box_manipulation")
    p.add_argument("--views", default="top,side")
    p.add_argument("--distractors", type=int, default=0)
    p.add_argument("--pairs", type=int, default=1500)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    config = CollectConfig(task=args.task, views=tuple(args.views.split(",")), pairs=args.pairs, holdout=0,
                           distractors=args.distractors, seed=123)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = collect(config, Path(tmp) / "d", workers=args.workers, progress=False)
        total = time.perf_counter() - t0
    train = summary["splits"]["train"]
    rate = train["images_per_s"]
    print(f"task {args.task}  views {args.views}  distractors {args.distractors}  workers {args.workers}  size 256")
    print(f"images rendered:              {train['images_rendered']}")
    print(f"throughput (collection loop): {rate:.1f} images/s  (target >= 60)")
    print(f"throughput (incl. start-up):  {train['images_rendered'] / total:.1f} images/s  ({total:.1f} s in all)")
    print(f"ratio to the render limit:    {rate / RENDER_LIMIT:.2f}  (limit {RENDER_LIMIT:.0f} frames/s)")
    print(f"peak memory per worker:       {summary['peak_worker_rss_mb']:.0f} MB  (target < 1536 MB)")


if __name__ == "__main__":
    main()
