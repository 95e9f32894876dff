"""Each roadmap node's believed state, inferred from the robot's action records alone — no state labels.

The collecting robot records what it did (pick cell a, place cell b), never
which state the scene was in.  That is evidence enough:

- an action (a, b) from node u to node v says cell a is occupied and cell b
  empty in u's state, and v's state is u's with those two cells swapped;
- the task rules say which strings are states at all.

So within a connected part of the roadmap every node's state is the state of
one node (the root) with the swaps along the path between them: each part
has one unknown, the root's state.  Every state of the task is tried as the
root's; the one that explains the most action pairs (each edge weighted by
its support), with every node a valid state, is the part's answer.  Paths
follow a maximum-support spanning tree, so that a weak edge (an image in the
wrong node) cannot displace strong ones.  A node stays undetermined (None)
when its part has no edge, when two roots explain the evidence equally well,
or when its own edges contradict the state its part gives it.
"""
from __future__ import annotations

from collections import defaultdict


def _bits(state: str) -> int:
    return sum(1 << k for k, c in enumerate(state) if c == "1")


def _string(bits: int, n_cells: int) -> str:
    return "".join("1" if bits >> k & 1 else "0" for k in range(n_cells))


def _components(n_nodes: int, edges: dict) -> list[list[int]]:
    adj = defaultdict(set)
    for u, v in edges:
        adj[u].add(v)
        adj[v].add(u)
    seen, parts = set(), []
    for start in range(n_nodes):
        if start in seen or start not in adj:
            continue
        part, stack = [], [start]
        seen.add(start)
        while stack:
            u = stack.pop()
            part.append(u)
            for v in adj[u]:
                if v not in seen:
                    seen.add(v)
                    stack.append(v)
        parts.append(sorted(part))
    return parts


def _tree_masks(part: list[int], edges: dict) -> dict[int, int]:
    """Each node's swap mask relative to the part's root, along a maximum-support spanning tree (Prim)."""
    import heapq
    root = part[0]
    masks = {root: 0}
    out = defaultdict(list)
    for (u, v), e in edges.items():
        out[u].append((v, e))
    heap = [(-e["support"], u, v, id(e), e) for v, e in out[root] for u in (root,)]
    heapq.heapify(heap)
    while heap:
        _, u, v, _, e = heapq.heappop(heap)
        if v in masks:
            continue
        a, b = e["action"]
        masks[v] = masks[u] ^ (1 << a) ^ (1 << b)
        for w, f in out[v]:
            if w not in masks:
                heapq.heappush(heap, (-f["support"], v, w, id(f), f))
    return masks


def infer_node_states(n_nodes: int, edges: dict, task: str) -> list[str | None]:
    """edges: (u, v) -> {"action": (pick, place), "support": n}, both directions (the roadmap's)."""
    from scenes.rules import get_task
    rules = get_task(task)
    valid = {_bits(s) for s in rules.states()}
    out: list[str | None] = [None] * n_nodes
    for part in _components(n_nodes, edges):
        masks = _tree_masks(part, edges)
        inside = [(u, v, e) for (u, v), e in edges.items() if u in masks and v in masks]
        best, best_score, tied = None, -1, False
        for root in valid:
            if any((root ^ masks[u]) not in valid for u in part):
                continue
            score = sum(e["support"] for u, v, e in inside if _explains(root ^ masks[u], root ^ masks[v], e))
            if score > best_score:
                best, best_score, tied = root, score, False
            elif score == best_score:
                tied = True
        if best is None or tied or best_score <= 0:
            continue
        for u in part:
            state = best ^ masks[u]
            own = [(v, e) for (x, v), e in edges.items() if x == u]
            agree = sum(e["support"] for v, e in own if _explains(state, best ^ masks[v], e))
            if 2 * agree > sum(e["support"] for _, e in own):      # most of its own evidence agrees
                out[u] = _string(state, rules.n_cells)
    return out


def _explains(state_u: int, state_v: int, edge: dict) -> bool:
    """Whether an action pair u -> v is what the rules make of u's state (pick occupied, place empty, swap)."""
    a, b = edge["action"]
    return bool(state_u >> a & 1) and not state_u >> b & 1 and state_v == state_u ^ (1 << a) ^ (1 << b)
