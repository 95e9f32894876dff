"""The Latent Space Roadmap on synthetic latent data whose clusters and edges are known."""
import numpy as np
import pytest

from learning.roadmap import Refusal, Roadmap

# a diamond 0-1-3, 0-2-3 plus a tail 3-4-5: 6 states, 6 transitions
EDGES = [(0, 1), (0, 2), (1, 3), (2, 3), (3, 4), (4, 5)]
PER = 12


def synthetic(seed=0, metric="l2"):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 1, (6, 12)) * 10
    z = np.concatenate([c + rng.normal(0, 0.1, (PER, 12)) for c in centres])
    state = np.repeat(np.arange(6), PER)
    pairs, actions = [], []
    for k in range(6):                                   # similar pairs inside each blob
        members = np.flatnonzero(state == k)
        for a, b in zip(members[:-1], members[1:]):
            pairs.append((a, b, 1))
            actions.append((-1, -1))
    for u, v in EDGES:                                   # action pairs: "move u -> v" recorded as (u, v)
        for n in range(3):
            pairs.append((u * PER + n, v * PER + n + 1, 0))
            actions.append((u, v))
    return z, np.array(pairs), np.array(actions), state, centres


def _node_of_state(rm, state):
    return {int(s): int(np.bincount(rm.labels[state == s][rm.labels[state == s] >= 0]).argmax()) for s in range(6)}


def test_exact_nodes_edges_and_actions():
    z, pairs, actions, state, centres = synthetic()
    rm = Roadmap.fit(z, pairs, actions, min_cluster_size=5)
    assert rm.n_nodes == 6 and rm.n_edges == len(EDGES)
    node = _node_of_state(rm, state)
    assert len(set(node.values())) == 6                  # one node per state
    for u, v in EDGES:
        assert rm.edges[(node[u], node[v])] == {"action": (u, v), "support": 3}
        assert rm.edges[(node[v], node[u])]["action"] == (v, u)          # reversed action


def test_all_shortest_paths_with_actions():
    z, pairs, actions, state, centres = synthetic()
    rm = Roadmap.fit(z, pairs, actions)
    node = _node_of_state(rm, state)
    plan = rm.plan(centres[0] + 0.05, centres[5] - 0.05)
    assert plan.start_node == node[0] and plan.goal_node == node[5]
    assert sorted(plan.actions) == [[(0, 1), (1, 3), (3, 4), (4, 5)], [(0, 2), (2, 3), (3, 4), (4, 5)]]
    assert all(len(p) == 5 for p in plan.paths) and plan.support[0] == [3, 3, 3, 3]


@pytest.mark.parametrize("metric", ["l1", "l2", "cosine"])
def test_far_queries_are_refused_not_snapped(metric):
    z, pairs, actions, state, centres = synthetic(metric=metric)
    rm = Roadmap.fit(z, pairs, actions, metric=metric)
    far = centres.mean(axis=0) + 1e3 * np.ones(12) * (1 if metric != "cosine" else 0) + \
        (np.r_[np.ones(6), -np.ones(6)] * 50 if metric == "cosine" else 0)
    start_refused = rm.plan(far, centres[1])
    assert isinstance(start_refused, Refusal) and start_refused.which == "start"
    goal_refused = rm.plan(centres[1], far)
    assert isinstance(goal_refused, Refusal) and goal_refused.which == "goal"
    assert not isinstance(rm.plan(centres[1] * 1.001, centres[4]), Refusal)


def test_deterministic_and_round_trips_without_pickles(tmp_path):
    z, pairs, actions, state, centres = synthetic()
    a = Roadmap.fit(z, pairs, actions)
    b = Roadmap.fit(z, pairs, actions)
    assert np.array_equal(a.labels, b.labels) and a.edges == b.edges
    a.save(tmp_path)
    c = Roadmap.load(tmp_path)
    assert c.edges == a.edges and np.allclose(c.centers, a.centers) and c.metric == a.metric
    assert c.plan(centres[0], centres[3]).actions == a.plan(centres[0], centres[3]).actions


def test_noise_and_unreachable():
    z, pairs, actions, state, centres = synthetic()
    keep = ~np.isin(np.arange(len(pairs)), np.flatnonzero((pairs[:, 2] == 0) & np.isin(actions[:, 0], [3, 4])))
    rm = Roadmap.fit(z, pairs[keep], actions[keep])       # cut the 3-4 and 4-5 links
    assert rm.plan(centres[0], centres[5]) is None


def test_a_single_stray_action_pair_makes_no_shortcut_edge():
    z, pairs, actions, state, centres = synthetic()
    stray = np.array([[0 * PER + 2, 5 * PER + 2, 0]])               # one "0 -> 5" pair: no such transition
    pairs2, actions2 = np.concatenate([pairs, stray]), np.concatenate([actions, [(0, 5)]])
    guarded = Roadmap.fit(z, pairs2, actions2, min_support=2)        # an edge needs 2 action pairs
    node = _node_of_state(guarded, state)
    assert guarded.n_edges == len(EDGES) and (node[0], node[5]) not in guarded.edges
    assert len(guarded.plan(centres[0], centres[5]).paths[0]) == 5  # the true 4-step route
    naive = Roadmap.fit(z, pairs2, actions2)                         # default, the paper's: any pair makes an edge
    assert naive.n_edges == len(EDGES) + 1
    assert naive.plan(centres[0], centres[5]).paths == [[node[0], node[5]]]
    weak = Roadmap.fit(z, pairs, actions, min_support=4)             # every true edge has 3 pairs
    assert weak.n_edges == 0


def test_clustering_options_are_kept_in_the_saved_roadmap(tmp_path):
    z, pairs, actions, state, centres = synthetic()
    rm = Roadmap.fit(z, pairs, actions, min_cluster_size=4, min_samples=2, selection="leaf", min_support=3)
    assert rm.n_nodes == 6 and rm.n_edges == len(EDGES)
    rm.save(tmp_path)
    back = Roadmap.load(tmp_path)
    assert (back.min_cluster_size, back.min_samples, back.selection, back.min_support) == (4, 2, "leaf", 3)
    assert back.edges == rm.edges


def test_of_two_edges_with_one_action_the_better_supported_is_kept():
    z, pairs, actions, state, centres = synthetic()
    # two pairs that claim "move 0 -> 1" took state 0 to state 4: images clustered into the wrong node
    stray = np.array([[0 * PER + 4, 4 * PER + 4, 0], [0 * PER + 5, 4 * PER + 5, 0]])
    pairs2, actions2 = np.concatenate([pairs, stray]), np.concatenate([actions, [(0, 1), (0, 1)]])
    rm = Roadmap.fit(z, pairs2, actions2)
    node = _node_of_state(rm, state)
    assert rm.n_edges == len(EDGES) and (node[0], node[4]) not in rm.edges
    assert rm.edges[(node[0], node[1])] == {"action": (0, 1), "support": 3}
    loose = Roadmap.fit(z, pairs2, actions2, deterministic=False)
    assert loose.n_edges == len(EDGES) + 1 and loose.edges[(node[0], node[4])]["support"] == 2


def test_shortest_paths_match_networkx_on_a_grid():
    import networkx as nx
    rng = np.random.default_rng(3)
    g = nx.grid_2d_graph(5, 4)
    index = {n: k for k, n in enumerate(sorted(g))}
    edges = {}
    for a, b in g.edges:
        u, v = index[a], index[b]
        edges[(u, v)] = {"action": (u, v), "support": 2}
        edges[(v, u)] = {"action": (v, u), "support": 2}
    rm = Roadmap(np.zeros((len(index), 2)), np.ones(len(index)), np.arange(len(index)), edges)
    ref = nx.relabel_nodes(g, index)
    for _ in range(20):
        s, t = (int(x) for x in rng.integers(len(index), size=2))
        assert sorted(rm.shortest_paths(s, t, max_paths=1000)) == sorted(nx.all_shortest_paths(ref, s, t))
    assert len(rm.shortest_paths(0, len(index) - 1, max_paths=7)) == 7
    lonely = Roadmap(np.zeros((3, 2)), np.ones(3), np.arange(3), {(0, 1): {"action": (0, 1), "support": 2},
                                                                 (1, 0): {"action": (1, 0), "support": 2}})
    assert lonely.shortest_paths(0, 2) == [] and lonely.shortest_paths(2, 2) == [[2]]


def test_radius_scale_sets_how_far_a_query_may_lie():
    z, pairs, actions, state, centres = synthetic()
    tight = Roadmap.fit(z, pairs, actions, radius_scale=1.0)
    loose = Roadmap.fit(z, pairs, actions, radius_scale=10.0)
    node = _node_of_state(tight, state)[1]
    assert np.allclose(loose.radius, 10.0 * (tight.radius - 1e-9) + 1e-9)
    direction = np.ones(12) / np.sqrt(12)
    query = tight.centers[node] + direction * 3 * tight.radius[node]     # 3 tight radii out
    assert isinstance(tight.plan(query, centres[4]), Refusal)
    assert not isinstance(loose.plan(query, centres[4]), Refusal)
    assert loose.radius_scale == 10.0
