"""The paper's clustering and planning metrics (section V).  These, and only these, read ground-truth states.

    h_c, c_c   homogeneity / completeness (scikit-learn) of the roadmap's clustering of the training
               encodings against their true states, over the points HDBSCAN put in a cluster
    s_c        mean silhouette coefficient of that clustering, in the model's latent metric
    nodes      |V|; edges |E| (unordered node pairs)
    c_e        share of edges whose two nodes' true states (each node: the state most of its members have)
               are one legal action apart by the task rules
    pct_all    over random holdout start/goal pairs: % of queries whose shortest paths are all correct
    pct_any    % of queries with at least one correct shortest path
               A path is correct when its first node's true state is the start's true state, its last node's
               the goal's, and every step is a legal transition.  Refused or unreachable queries count as wrong.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from scenes.rules import get_task


def load_states(split: str | Path) -> dict[str, str]:
    """image path -> ground-truth state: for evaluation only, never for training or planning."""
    out = {}
    for line in (Path(split) / "pairs.jsonl").read_text().splitlines():
        if line.strip():
            t = json.loads(line)
            out[t["i"]], out[t["j"]] = t["state_i"], t["state_j"]
    return out


def node_states(labels: np.ndarray, states: list[str], n_nodes: int) -> list[str | None]:
    """Each node's true state: the one most of its members have."""
    out: list[str | None] = []
    for k in range(n_nodes):
        members = [s for s, lab in zip(states, labels) if lab == k]
        out.append(Counter(members).most_common(1)[0][0] if members else None)
    return out


def clustering_scores(z: np.ndarray, labels: np.ndarray, states: list[str], metric: str) -> dict:
    from sklearn.metrics import completeness_score, homogeneity_score, silhouette_score
    keep = labels >= 0
    truth = np.asarray(states)[keep]
    lab = labels[keep]
    scores = {"h_c": float(homogeneity_score(truth, lab)) if keep.any() else 0.0,
              "c_c": float(completeness_score(truth, lab)) if keep.any() else 0.0,
              "noise_share": float(1 - keep.mean())}
    sk_metric = {"l1": "manhattan", "l2": "euclidean", "cosine": "cosine"}[metric]
    scores["s_c"] = float(silhouette_score(z[keep], lab, metric=sk_metric)) if len(set(lab)) >= 2 else 0.0
    return scores


def edge_correctness(roadmap, truth: list[str | None], task: str) -> float:
    legal = set(get_task(task).transitions())
    pairs = {tuple(sorted(uv)) for uv in roadmap.edges}
    if not pairs:
        return 0.0
    ok = sum(1 for u, v in pairs if truth[u] and truth[v] and tuple(sorted((truth[u], truth[v]))) in legal)
    return ok / len(pairs)


def path_correct(path: list[int], truth: list[str | None], start: str, goal: str, legal: set) -> bool:
    if truth[path[0]] != start or truth[path[-1]] != goal:
        return False
    return all(truth[u] and truth[v] and tuple(sorted((truth[u], truth[v]))) in legal for u, v in zip(path, path[1:]))


def planning_scores(roadmap, truth, z_hold: np.ndarray, hold_states: list[str], task: str, queries: int,
                    seed: int = 0, ends: list | None = None) -> dict:
    """% all / % any of `queries` random holdout pairs.  `ends`: each holdout image's node as a reader settled
    it (learning.reading.settled_readings: a dict with its node and reach, None where the reader refused it);
    without it each image is its nearest node, as the paper's roadmap reads it."""
    from learning.roadmap import Refusal
    legal = set(get_task(task).transitions())
    rng = np.random.default_rng(seed)
    n_all = n_any = refused = unreachable = 0
    for _ in range(queries):
        a, b = rng.integers(len(z_hold), size=2)
        if ends is None:
            plan = roadmap.plan(z_hold[a], z_hold[b])
        elif ends[a] is None or ends[b] is None:
            plan = Refusal("start" if ends[a] is None else "goal", 0.0, 0.0)
        else:
            plan = roadmap.plan(z_hold[a], z_hold[b], nodes=(ends[a]["node"], ends[b]["node"]),
                                reach=(ends[a].get("reach", 1.0), ends[b].get("reach", 1.0)))
        if isinstance(plan, Refusal):
            refused += 1
            continue
        if plan is None:
            unreachable += 1
            continue
        correct = [path_correct(p, truth, hold_states[a], hold_states[b], legal) for p in plan.paths]
        n_all += all(correct)
        n_any += any(correct)
    q = max(queries, 1)
    return {"pct_all": 100.0 * n_all / q, "pct_any": 100.0 * n_any / q, "pct_refused": 100.0 * refused / q,
            "pct_unreachable": 100.0 * unreachable / q, "queries": queries}


def tsne_plot(z: np.ndarray, states: list[str], path: str | Path, title: str, seed: int = 0,
              max_points: int = 3000) -> None:
    """The paper's 2-D t-SNE of the encodings, coloured by true state (a seeded random `max_points` of them
    when there are more: t-SNE of 20000 points takes minutes on one core)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.manifold import TSNE
    z = np.asarray(z, dtype=np.float64)
    if len(z) > max_points:
        keep = np.sort(np.random.default_rng(seed).choice(len(z), max_points, replace=False))
        z, states = z[keep], [states[k] for k in keep]
        title += f" ({max_points} of the encodings)"
    degenerate = len(z) < 3 or not np.isfinite(z).all() or z.std(axis=0).max() < 1e-9
    if degenerate:      # scikit-learn's t-SNE crashes the process on such input
        xy = np.zeros((len(z), 2))
        title += " (degenerate: all encodings equal)"
    else:
        xy = TSNE(n_components=2, random_state=seed, init="pca",
                  perplexity=min(30.0, max(2.0, (len(z) - 1) / 3))).fit_transform(z)
    codes = {s: k for k, s in enumerate(sorted(set(states)))}
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.scatter(xy[:, 0], xy[:, 1], c=[codes[s] for s in states], cmap="nipy_spectral", s=6)
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    from core.files import MADE_BY, atomic_write
    import io
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, metadata=MADE_BY)
    plt.close(fig)
    atomic_write(path, buffer.getvalue())
