"""The Latent Space Roadmap (Algorithm 1 of the paper): cluster the latent space, link clusters that action pairs join.

    Phase 1  reference graph: the encodings of the (non-augmented) training tuples, action pairs as edges
    Phase 2  HDBSCAN clustering of the encodings, minimum cluster size m (paper: 5 in simulation, 2 real data)
    Phase 3  one node per cluster; an edge where action pairs join two clusters, carrying the majority
             recorded action and how many pairs support it; noise points (label -1) join no node.
             Images clustered into the wrong node make shortcut edges that break shortest paths; as actions
             are deterministic, of several edges of one node with the same recorded action only the best
             supported one is kept (`deterministic`, default on).  `min_support` (default 1, the paper's)
             can also require more action pairs an edge; 2 helps with large datasets but cuts most edges
             at the paper's 2500 tuples.

Planning encodes start and goal, takes the nearest node of each (by the latent distance the model trained
with) and returns all shortest paths with their actions.  A start or goal farther from its nearest node
than that node's own radius is refused, not snapped.  A node's radius is derived from the roadmap itself:
`radius_scale` (default `core.defaults.RADIUS_SCALE`, 2.5) x the 95th percentile of its members' distances to its centre (at least the median radius
of all nodes, so that a small tight cluster does not refuse its own kind).

The fitted roadmap is plain arrays and JSON (`save` / `load`): no pickles, and the same data always give
the same roadmap (HDBSCAN is deterministic).
"""
from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.defaults import COLLAPSE_SHARE, MAX_PATHS, RADIUS_SCALE, training

ROADMAP_VERSION = 1


def distances(a: np.ndarray, b: np.ndarray, metric: str) -> np.ndarray:
    """Pairwise distances (len(a), len(b)) in the model's latent metric."""
    if metric == "l1":
        return np.abs(a[:, None, :] - b[None, :, :]).sum(-1)
    if metric == "cosine":
        an = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
        bn = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-12)
        return 1.0 - an @ bn.T
    return np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))


def metric_for(model: str) -> str:
    """The distance each model's loss shapes: L1 for the PC losses, cosine for NT-Xent, else Euclidean."""
    return {"pc-ae": "l1", "pc-vae": "l1", "pc-siamese": "l1", "ce-siamese": "cosine"}.get(model, "l2")


def _one_target_per_action(edges: dict) -> dict:
    """Keep, for every node and recorded action, only the edge with the most support (ties: lower node id).

    An undirected edge survives only if it wins in both directions.  The losers come from images clustered
    into the wrong node: a real action from one state has one outcome.
    """
    best: dict[tuple, int] = {}
    for (u, v), e in sorted(edges.items()):
        key = (u, e["action"])
        if key not in best or e["support"] > edges[(u, best[key])]["support"]:
            best[key] = v
    losers = {frozenset(uv) for uv, e in edges.items() if best[(uv[0], e["action"])] != uv[1]}
    return {uv: e for uv, e in edges.items() if frozenset(uv) not in losers}


def collapsed(n_nodes: int, states_seen: int | None) -> bool:
    """Whether a roadmap merged states: fewer nodes than COLLAPSE_SHARE of the states the records tell apart."""
    return bool(states_seen) and n_nodes < COLLAPSE_SHARE * states_seen


def _record_clusters(points: np.ndarray, record_keys: np.ndarray | None, min_cluster_size: int,
                     min_samples: int | None, hdb_metric: str) -> np.ndarray:
    """One cluster per settled occupancy; HDBSCAN (eom) over the rest, numbered after them."""
    import hdbscan
    from core.errors import BadInput
    if record_keys is None or len(record_keys) != len(points):
        raise BadInput("clustering by records needs the records' occupancy of every training image")
    keys = np.asarray(record_keys)
    known = keys >= 0
    labels = np.full(len(points), -1, dtype=np.int64)
    _, labels[known] = np.unique(keys[known], return_inverse=True)
    rest = np.flatnonzero(~known)
    if len(rest) > min_cluster_size:
        extra = hdbscan.HDBSCAN(min_cluster_size=min_cluster_size, min_samples=min_samples,
                                metric=hdb_metric).fit_predict(points[rest])
        labels[rest[extra >= 0]] = extra[extra >= 0] + labels.max() + 1
    return labels


@dataclass
class Refusal:
    which: str          # "start" or "goal"
    distance: float
    radius: float

    def __str__(self) -> str:
        return (f"the {self.which} image is far from every roadmap node (distance {self.distance:.3g} "
                f"> radius {self.radius:.3g} of the nearest): it looks like no known state")


@dataclass
class Plan:
    start_node: int
    goal_node: int
    paths: list                 # node lists, all shortest paths
    actions: list               # per path: [(pick, place), ...]
    support: list               # per path: action pairs behind each edge


def margin_between(nearest: float, second: float) -> float:
    """1 - d(nearest) / d(second nearest): 1 where there is no second node (its distance infinite)."""
    if not np.isfinite(second):
        return 1.0
    return float(1.0 - nearest / max(second, 1e-12))


@dataclass
class Roadmap:
    centers: np.ndarray                  # (V, d) mean encoding of each node's members
    radius: np.ndarray                   # (V,) refusal radius of each node
    labels: np.ndarray                   # (N,) node of each training encoding, -1 for noise
    edges: dict = field(default_factory=dict)   # (u, v) -> {"action": (pick, place), "support": n}, both directions
    metric: str = "l2"
    min_cluster_size: int = training("min_cluster_size")
    min_samples: int | None = None
    selection: str = "eom"
    min_support: int = training("min_edge_support")
    deterministic: bool = training("deterministic_actions")
    radius_scale: float = RADIUS_SCALE
    _adj: list | None = field(default=None, repr=False, compare=False)

    # -- fitting -----------------------------------------------------------------------
    @classmethod
    def fit(cls, z: np.ndarray, pairs: np.ndarray, actions: np.ndarray,
            min_cluster_size: int = training("min_cluster_size"),
            metric: str = "l2", min_samples: int | None = None, selection: str = "eom",
            min_support: int = training("min_edge_support"),
            deterministic: bool = training("deterministic_actions"), radius_scale: float = RADIUS_SCALE,
            record_keys: np.ndarray | None = None) -> "Roadmap":
        """z: (N, d) encodings of the training images; pairs: (M, 3) i, j, s; actions: (M, 2) pick, place.

        `min_samples` (HDBSCAN's k of the core distance; None: = min_cluster_size) and `selection`
        ("eom" or "leaf", HDBSCAN's cluster_selection_method) tune the clustering beyond m.
        `selection` "records": the images whose occupancy the robot's records settle
        (`record_keys`, `learning.record_labels.state_keys`) form one node per occupancy, however few
        they are (density cannot split two touching states the records tell apart, nor drop a state seen
        three times); HDBSCAN clusters only the images the records leave open.
        `min_support`: an edge needs at least this many action pairs (one pair can be a single
        mis-clustered image rather than a transition).
        `deterministic`: actions are deterministic (one action from one state leads to one state), so where
        several edges of a node carry the same action only the best supported one is kept.
        """
        import hdbscan
        z = np.asarray(z, dtype=np.float64)
        hdb_metric = {"l1": "manhattan", "l2": "euclidean", "cosine": "euclidean"}[metric]
        points = z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12) if metric == "cosine" else z
        if selection == "records":
            labels = _record_clusters(points, record_keys, min_cluster_size, min_samples, hdb_metric)
        else:
            labels = hdbscan.HDBSCAN(min_cluster_size=min_cluster_size, min_samples=min_samples, metric=hdb_metric,
                                     cluster_selection_method=selection).fit_predict(points)
        n_nodes = int(labels.max()) + 1 if len(labels) else 0
        centers = np.stack([z[labels == k].mean(axis=0) for k in range(n_nodes)]) if n_nodes else np.zeros((0, z.shape[1]))
        spread = np.array([np.percentile(distances(z[labels == k], centers[k:k + 1], metric)[:, 0], 95)
                           for k in range(n_nodes)]) if n_nodes else np.zeros(0)
        floor = np.median(spread) if n_nodes else 0.0
        radius = radius_scale * np.maximum(spread, floor) + 1e-9
        votes: dict[tuple[int, int], Counter] = {}
        for (i, j, s), (pick, place) in zip(pairs, actions):
            a, b = int(labels[i]), int(labels[j])
            if s != 0 or a < 0 or b < 0 or a == b:
                continue
            votes.setdefault((a, b), Counter())[(int(pick), int(place))] += 1
            votes.setdefault((b, a), Counter())[(int(place), int(pick))] += 1     # actions are reversible
        edges = {uv: {"action": c.most_common(1)[0][0], "support": int(sum(c.values()))} for uv, c in votes.items()
                 if sum(c.values()) >= min_support}
        if deterministic:
            edges = _one_target_per_action(edges)
        return cls(centers, radius, labels.astype(np.int64), edges, metric, min_cluster_size, min_samples, selection,
                   min_support, deterministic, radius_scale)

    # -- graph -------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return len(self.centers)

    @property
    def n_edges(self) -> int:
        """Unordered node pairs joined by action pairs (|E| of the paper)."""
        return len({tuple(sorted(uv)) for uv in self.edges})

    # -- planning ----------------------------------------------------------------------
    def nearest(self, z: np.ndarray) -> tuple[int, float]:
        if self.n_nodes == 0:
            return -1, float("inf")
        d = distances(np.asarray(z, dtype=np.float64)[None, :], self.centers, self.metric)[0]
        k = int(d.argmin())
        return k, float(d[k])

    def nearest_two(self, z: np.ndarray) -> tuple[tuple[int, float], tuple[int, float]]:
        """The nearest and the second-nearest node with their distances ((-1, inf) where there is none)."""
        d = distances(np.asarray(z, dtype=np.float64)[None, :], self.centers, self.metric)[0] if self.n_nodes \
            else np.zeros(0)
        order = np.argsort(d, kind="stable")
        ranked = [(int(k), float(d[k])) for k in order[:2]]
        return tuple(ranked + [(-1, float("inf"))] * (2 - len(ranked)))

    def margin(self, z: np.ndarray) -> float:
        """How clearly an encoding reads as its nearest node: 1 - d(nearest) / d(second nearest), in [0, 1].

        0: half-way between two nodes (the image could show either state); 1: on its node.
        """
        (_, nearest), (_, second) = self.nearest_two(z)
        return margin_between(nearest, second)

    def plan(self, z_start: np.ndarray, z_goal: np.ndarray, max_paths: int = MAX_PATHS,
             avoid: Mapping | None = None, nodes: tuple | None = None,
             reach: tuple = (1.0, 1.0)) -> Plan | Refusal | None:
        """All shortest paths (up to `max_paths`), a Refusal for a far-away image, or None when unreachable.

        `avoid`: (u, v) -> how often that edge failed in execution (see `shortest_paths`).
        `nodes`: the (start, goal) nodes the images were read as, where not simply the nearest ones (a
        reading settled by the occupancy head); each image must still lie within its node's radius, times
        its `reach` (more than 1 only where the occupancy head vouches for the node).
        """
        ends = []
        for k, (which, z) in enumerate((("start", z_start), ("goal", z_goal))):
            if nodes is not None and nodes[k] is not None:
                node = int(nodes[k])
                dist = float(distances(np.asarray(z, dtype=np.float64)[None, :], self.centers[node:node + 1],
                                       self.metric)[0, 0])
            else:
                node, dist = self.nearest(z)
            if node < 0 or dist > self.radius[node] * reach[k]:
                return Refusal(which, dist, float(self.radius[node]) if node >= 0 else 0.0)
            ends.append(node)
        start, goal = ends
        paths = self.shortest_paths(start, goal, max_paths, avoid)
        if not paths:
            return None
        return Plan(start, goal, paths, [self.path_actions(p) for p in paths],
                    [[self.edges[(u, v)]["support"] for u, v in zip(p, p[1:])] for p in paths])

    def path_actions(self, path: list[int]) -> list[tuple[int, int]]:
        """The recorded action of each edge along a node path."""
        return [tuple(self.edges[(u, v)]["action"]) for u, v in zip(path, path[1:])]

    def shortest_paths(self, start: int, goal: int, max_paths: int = MAX_PATHS,
                       avoid: Mapping | None = None) -> list[list[int]]:
        """All shortest node paths start -> goal (up to `max_paths`, in a fixed order); [] when unreachable.

        `avoid` maps an edge (u, v) to how often it failed in execution: the search first leaves out
        every edge that failed (in either direction); only when no path remains does it use them,
        the paths with the fewest failures first.  The roadmap's one path search: planning, the
        closed loop's replanning and the metrics all come here.
        """
        failed = {frozenset(uv) for uv, n in (avoid or {}).items() if n > 0}
        if failed:
            clean = self._search(start, goal, max_paths, failed)
            if clean:
                return clean
            paths = self._search(start, goal, max_paths, set())
            cost = {frozenset(uv): 0 for uv in failed}
            for (u, v), n in avoid.items():
                if frozenset((u, v)) in cost:
                    cost[frozenset((u, v))] += int(n)
            return sorted(paths, key=lambda p: sum(cost.get(frozenset(e), 0) for e in zip(p, p[1:])))
        return self._search(start, goal, max_paths, set())

    def _search(self, start: int, goal: int, max_paths: int, excluded: set) -> list[list[int]]:
        """Breadth-first from the start, stopping at the goal's depth (a query costs what the region
        between start and goal costs, not the whole roadmap), then the paths read back over the
        shortest-path predecessors.  The same paths as networkx's all_shortest_paths."""
        if start == goal:
            return [[start]]
        adj = self._adjacency()
        depth, preds, frontier = {start: 0}, {start: []}, [start]
        while frontier and goal not in depth:
            nxt = []
            for u in frontier:
                du = depth[u] + 1
                for v in adj[u]:
                    if excluded and frozenset((u, v)) in excluded:
                        continue
                    if v not in depth:
                        depth[v], preds[v] = du, [u]
                        nxt.append(v)
                    elif depth[v] == du:
                        preds[v].append(u)
            frontier = nxt
        if goal not in depth:
            return []
        paths, stack = [], [(goal, None)]        # a path's tail as a linked list: (node, rest)
        while stack and len(paths) < max_paths:
            node, rest = stack.pop()
            link = (node, rest)
            if node == start:
                path = []
                while link is not None:
                    path.append(link[0])
                    link = link[1]
                paths.append(path)
                continue
            stack.extend((p, link) for p in reversed(preds[node]))
        return paths

    def _adjacency(self) -> list[list[int]]:
        if self._adj is None:
            adj: list[set] = [set() for _ in range(self.n_nodes)]
            for u, v in self.edges:
                adj[u].add(v)
                adj[v].add(u)
            self._adj = [sorted(a) for a in adj]
        return self._adj

    # -- files -------------------------------------------------------------------------
    def save(self, folder: str | Path) -> None:
        from core.files import atomic_write, atomic_write_json
        import io
        folder = Path(folder)
        buffer = io.BytesIO()
        np.savez(buffer, centers=self.centers, radius=self.radius, labels=self.labels)
        atomic_write(folder / "roadmap.npz", buffer.getvalue())
        atomic_write_json(folder / "roadmap.json", {
            "version": ROADMAP_VERSION, "metric": self.metric, "min_cluster_size": self.min_cluster_size,
            "min_samples": self.min_samples, "selection": self.selection, "min_support": self.min_support,
            "deterministic": self.deterministic,
            "nodes": self.n_nodes, "edges": self.n_edges, "radius_scale": float(self.radius_scale),
            "directed_edges": [{"u": u, "v": v, "pick": e["action"][0], "place": e["action"][1],
                                "support": e["support"]} for (u, v), e in sorted(self.edges.items())]})

    @classmethod
    def load(cls, folder: str | Path) -> "Roadmap":
        folder = Path(folder)
        meta = json.loads((folder / "roadmap.json").read_text())
        arrays = np.load(folder / "roadmap.npz", allow_pickle=False)
        edges = {(e["u"], e["v"]): {"action": (e["pick"], e["place"]), "support": e["support"]}
                 for e in meta["directed_edges"]}
        return cls(arrays["centers"], arrays["radius"], arrays["labels"], edges, meta["metric"],
                   meta["min_cluster_size"], meta.get("min_samples"), meta.get("selection", "eom"),
                   meta.get("min_support", training("min_edge_support")),
                   meta.get("deterministic", training("deterministic_actions")),
                   meta.get("radius_scale", RADIUS_SCALE))
