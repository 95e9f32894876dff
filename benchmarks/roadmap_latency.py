"""Roadmap build time and query latency on a synthetic 1000-node roadmap (target: < 10 ms a query).

Synthetic latent data with known structure: `--nodes` states, each a blob of `--per` encodings in 12-D
(unit-normalised for the cosine metric of CE-Siamese), states on a 3-D lattice (default; like the box
worlds' graphs, up to 6 transitions a state) or a ring lattice of `--degree` (long paths), `--support`
action pairs per transition.  It times
`Roadmap.fit` (HDBSCAN + edges) and `Roadmap.plan` (nearest node, refusal check, all shortest paths) over
`--queries` random start/goal encodings, and checks that the roadmap found the nodes it should.

    .venv/bin/python benchmarks/roadmap_latency.py [--nodes 1000] [--per 10] [--queries 1000] [--metric cosine]
"""
import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from learning.roadmap import Plan, Roadmap        # noqa: E402


def transitions(nodes: int, graph: str, degree: int) -> list[tuple[int, int]]:
    """Unordered state pairs one action apart: a 3-D lattice (like the box worlds' graphs) or a ring lattice."""
    if graph == "grid":
        side = round(nodes ** (1 / 3))
        if side ** 3 != nodes:
            raise SystemExit(f"--graph grid needs a cube number of nodes, not {nodes}")
        idx = lambda x, y, w: (x * side + y) * side + w          # noqa: E731
        out = []
        for x in range(side):
            for y in range(side):
                for w in range(side):
                    for dx, dy, dw in ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
                        if x + dx < side and y + dy < side and w + dw < side:
                            out.append((idx(x, y, w), idx(x + dx, y + dy, w + dw)))
        return out
    return [(s, (s + step) % nodes) for s in range(nodes) for step in range(1, degree // 2 + 1)]


def synthetic(nodes: int, per: int, edges: list, support: int, dim: int, metric: str, seed: int):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 1, (nodes, dim))
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    spread = 0.01
    z = np.repeat(centres, per, axis=0) + rng.normal(0, spread, (nodes * per, dim))
    if metric != "cosine":
        z *= 10
        centres = centres * 10
    pairs, actions = [], []
    for s in range(nodes):
        for a, b in zip(range(s * per, (s + 1) * per - 1), range(s * per + 1, (s + 1) * per)):
            pairs.append((a, b, 1))
            actions.append((-1, -1))
    for s, t in edges:
        for k in range(support):
            pairs.append((s * per + k % per, t * per + (k + 1) % per, 0))
            actions.append((s, t))
    return z, np.array(pairs), np.array(actions), centres


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--nodes", type=int, default=1000)
    p.add_argument("--per", type=int, default=10, help="encodings a state")
    p.add_argument("--graph", default="grid", choices=["grid", "ring"],
                   help="grid: 3-D lattice, up to 6 transitions a state; ring: ring lattice of --degree")
    p.add_argument("--degree", type=int, default=6, help="transitions a state (ring)")
    p.add_argument("--support", type=int, default=3, help="action pairs a transition")
    p.add_argument("--dim", type=int, default=12)
    p.add_argument("--metric", default="cosine", choices=["cosine", "l1", "l2"])
    p.add_argument("--queries", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    edges = transitions(args.nodes, args.graph, args.degree)
    z, pairs, actions, centres = synthetic(args.nodes, args.per, edges, args.support, args.dim, args.metric, args.seed)
    t0 = time.perf_counter()
    rm = Roadmap.fit(z, pairs, actions, metric=args.metric)
    build = time.perf_counter() - t0
    print(f"roadmap of {len(z)} encodings, {len(pairs)} tuples ({args.metric}): built in {build:.2f} s -> "
          f"{rm.n_nodes} nodes (expected {args.nodes}), {rm.n_edges} edges "
          f"(expected {len(edges)}), noise {np.mean(rm.labels < 0):.3f}")
    rng = np.random.default_rng(args.seed + 1)
    jitter = 0.005 if args.metric == "cosine" else 0.05
    starts = centres[rng.integers(args.nodes, size=args.queries)] + rng.normal(0, jitter, (args.queries, args.dim))
    goals = centres[rng.integers(args.nodes, size=args.queries)] + rng.normal(0, jitter, (args.queries, args.dim))
    rm.plan(starts[0], goals[0])                     # first call builds the cached adjacency lists
    times, planned, paths = [], 0, 0
    for a, b in zip(starts, goals):
        t0 = time.perf_counter()
        plan = rm.plan(a, b)
        times.append(time.perf_counter() - t0)
        if isinstance(plan, Plan):
            planned += 1
            paths += len(plan.paths)
    ms = sorted(1e3 * t for t in times)
    print(f"{args.queries} queries: median {statistics.median(ms):.2f} ms, p95 {ms[int(0.95 * len(ms)) - 1]:.2f} ms, "
          f"max {ms[-1]:.2f} ms, mean {statistics.fmean(ms):.2f} ms; planned {planned}, "
          f"{paths / max(planned, 1):.1f} shortest paths a query (capped at 100)")


if __name__ == "__main__":
    main()
