"""Node states from action records and the task rules alone: no state labels."""
import json
import shutil

import numpy as np

from learning.node_states import infer_node_states
from scenes.rules import get_task


def _roadmap_of(task, states, support=3, extra=()):
    """Edges between nodes (one per state) wherever the rules allow an action, both directions."""
    rules = get_task(task)
    index = {s: k for k, s in enumerate(states)}
    edges = {}
    for s in states:
        for action in rules.legal_actions(s):
            t = rules.apply(s, action)
            if t in index:
                edges[(index[s], index[t])] = {"action": (action.pick, action.place), "support": support}
    for (u, v), action, n in extra:
        edges[(u, v)] = {"action": action, "support": n}
        edges[(v, u)] = {"action": action[::-1], "support": n}
    return edges


def test_every_state_of_each_task_is_recovered_from_its_actions():
    for task in ("box_manipulation", "box_stacking", "shelf_arrangement"):
        states = list(get_task(task).states())
        order = np.random.default_rng(0).permutation(len(states))      # node numbers say nothing
        shuffled = [states[k] for k in order]
        assert infer_node_states(len(shuffled), _roadmap_of(task, shuffled), task) == shuffled, task


def test_a_weak_wrong_edge_does_not_displace_the_evidence():
    task = "box_stacking"
    states = list(get_task(task).states())
    a, b = 0, 5
    wrong = ((a, b), (8, 7), 1)            # one mis-clustered pair with an action the rules would not give there
    got = infer_node_states(len(states), _roadmap_of(task, states, extra=[wrong]), task)
    assert sum(g == s for g, s in zip(got, states)) >= len(states) - 2
    assert all(g is None or g == s for g, s in zip(got, states))        # undetermined rather than wrong


def test_nodes_without_evidence_are_undetermined():
    task = "box_stacking"
    states = list(get_task(task).states())
    edges = _roadmap_of(task, states)
    lonely = len(states)                   # a node no action pair reaches
    got = infer_node_states(len(states) + 1, edges, task)
    assert got[lonely] is None and got[:lonely] == states
    # two nodes joined by one action: the evidence fits several states of the task
    pair = {(0, 1): {"action": (0, 1), "support": 4}, (1, 0): {"action": (1, 0), "support": 4}}
    assert infer_node_states(2, pair, "box_manipulation") == [None, None]


def test_nodes_json_does_not_depend_on_state_labels(tmp_path):
    """The same dataset with its state labels scrambled gives the same nodes.json, and its states are right.

    A perfect encoder stands in for training (each image at its true state's point, with noise), so the
    roadmap has a node per state; what is tested is what is built from the dataset after it.
    """
    from learning.collect import CollectConfig, collect
    from learning.dataset import load_pairs
    from learning.metrics import load_states
    from learning.nodes import write_nodes
    from learning.roadmap import Roadmap
    task = "box_stacking"
    data = tmp_path / "data"
    collect(CollectConfig(task=task, views=("front",), pairs=150, holdout=0, seed=5, size=64), data,
            workers=1, progress=False)
    scrambled = tmp_path / "scrambled"
    shutil.copytree(data, scrambled)
    path = scrambled / "train" / "pairs.jsonl"
    rng = np.random.default_rng(1)
    states = get_task(task).states()
    lines = []
    for line in path.read_text().splitlines():
        t = json.loads(line)
        t["state_i"], t["state_j"] = states[rng.integers(len(states))], states[rng.integers(len(states))]
        lines.append(json.dumps(t))
    path.write_text("\n".join(lines) + "\n")
    pairs = load_pairs(data / "train")
    truth = load_states(data / "train")
    points = np.eye(12)[[states.index(truth[p]) for p in pairs.paths]]
    z = points + np.random.default_rng(2).normal(0, 0.01, points.shape)
    roadmap = Roadmap.fit(z, pairs.pairs, pairs.actions, min_cluster_size=3)
    encodings = {"z": z, "images": np.array(pairs.paths)}
    docs = []
    for k, folder in enumerate((data, scrambled)):
        out = tmp_path / f"run{k}"
        out.mkdir()
        write_nodes(out, roadmap, encodings, folder / "train", task)
        docs.append((out / "nodes.json").read_text())
    assert docs[0] == docs[1]
    nodes = json.loads(docs[0])["nodes"]
    assert len(nodes) >= 10
    for n in nodes:
        members = [truth[pairs.paths[i]] for i in np.flatnonzero(roadmap.labels == n["node"])]
        assert n["believed_state"] is None or n["believed_state"] == members[0]
    assert sum(n["determined"] for n in nodes) >= len(nodes) - 1
