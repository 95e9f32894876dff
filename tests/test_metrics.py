"""The paper's metrics on hand-computed cases, and `cli.py evaluate`."""
import json
import shutil

import numpy as np
import pytest

from conftest import run_cli
from learning.collect import CollectConfig, collect
from learning.metrics import clustering_scores, edge_correctness, node_states, path_correct, planning_scores
from learning.roadmap import Roadmap
from scenes.rules import get_task


def _chain_states(n=6, seed=0):
    """n box-manipulation states, each one legal action from the next."""
    rules = get_task("box_manipulation")
    rng = np.random.default_rng(seed)
    chain = [rules.states()[0]]
    while len(chain) < n:
        nxt = [rules.apply(chain[-1], a) for a in rules.legal_actions(chain[-1])]
        nxt = [s for s in nxt if s not in chain]
        chain.append(nxt[int(rng.integers(len(nxt)))])
    return chain


def _chain_roadmap(chain, per=10):
    rng = np.random.default_rng(1)
    centres = rng.normal(0, 10, (len(chain), 12))
    z = np.concatenate([c + rng.normal(0, 0.1, (per, 12)) for c in centres])
    state_of = [chain[k] for k in range(len(chain)) for _ in range(per)]
    pairs = [(k * per, k * per + 1, 1) for k in range(len(chain))]
    # two action pairs a transition: a roadmap edge needs two (Roadmap.fit's min_support)
    pairs += [(k * per + n, (k + 1) * per + n + 1, 0) for k in range(len(chain) - 1) for n in (2, 4)]
    actions = [(-1, -1)] * len(chain) + [(k, k + 1) for k in range(len(chain) - 1) for _ in (2, 4)]
    return Roadmap.fit(z, np.array(pairs), np.array(actions)), z, state_of, centres


def test_node_states_and_clustering_scores():
    labels = np.array([0, 0, 0, 1, 1, -1])
    states = ["a", "a", "b", "b", "b", "c"]
    assert node_states(labels, states, 2) == ["a", "b"]
    z = np.array([[0, 0], [0, 0.1], [0.1, 0], [5, 5], [5, 5.1], [9, 9]], float)
    perfect = clustering_scores(z, np.array([0, 0, 1, 1, 1, -1]), ["a", "a", "b", "b", "b", "c"], "l2")
    assert perfect["h_c"] == pytest.approx(1.0) and perfect["c_c"] == pytest.approx(1.0)
    assert perfect["noise_share"] == pytest.approx(1 / 6)
    mixed = clustering_scores(z, labels, states, "l2")
    assert mixed["h_c"] < 1.0


def test_edge_correctness_and_path_correctness():
    chain = _chain_states(4)
    legal = set(get_task("box_manipulation").transitions())
    rm = Roadmap(np.zeros((4, 2)), np.ones(4), np.zeros(0, int),
                 {(0, 1): {"action": (0, 1), "support": 1}, (1, 0): {"action": (1, 0), "support": 1},
                  (0, 3): {"action": (0, 3), "support": 1}, (3, 0): {"action": (3, 0), "support": 1}})
    truth = chain                                  # node k shows chain[k]; 0-1 legal, 0-3 not (3 moves apart)
    assert edge_correctness(rm, truth, "box_manipulation") == pytest.approx(0.5)
    assert path_correct([0, 1, 2], truth, chain[0], chain[2], legal)
    assert not path_correct([0, 1, 2], truth, chain[1], chain[2], legal)      # wrong start
    assert not path_correct([0, 3], truth, chain[0], chain[3], legal)          # illegal step


def test_planning_scores_on_a_known_chain():
    chain = _chain_states(6)
    rm, z, state_of, centres = _chain_roadmap(chain)
    truth = node_states(rm.labels, state_of, rm.n_nodes)
    assert rm.n_nodes == 6 and rm.n_edges == 5 and edge_correctness(rm, truth, "box_manipulation") == 1.0
    scores = planning_scores(rm, truth, z, state_of, "box_manipulation", queries=200)
    assert scores["pct_any"] == 100.0 and scores["pct_all"] == 100.0 and scores["pct_refused"] == 0.0
    far = np.full((3, 12), 1e4)
    scores = planning_scores(rm, truth, np.concatenate([z, far]), state_of + [chain[0]] * 3, "box_manipulation", 300)
    assert scores["pct_refused"] > 0


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    collect(CollectConfig(task="box_stacking", views=("front",), pairs=60, holdout=12, seed=5, size=48), root / "bs",
            workers=1, progress=False)
    r = run_cli("train", "--data", root / "bs", "--model", "pca", "--image-size", 32, "--out", root / "run")
    assert r.returncode == 0, r.stderr
    return root


def test_evaluate_json_keys_and_tsne(run):
    r = run_cli("evaluate", "--run", run / "run", "--data", run / "bs", "--queries", 50, "--tsne", run / "t.png", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("nodes", "edges", "h_c", "c_c", "s_c", "c_e", "pct_all", "pct_any", "noise_share", "pct_refused"):
        assert key in out
    assert 0 <= out["pct_all"] <= out["pct_any"] <= 100 and (run / "t.png").stat().st_size > 1000


def test_evaluate_bad_input(run, tmp_path):
    no_roadmap = tmp_path / "run"
    shutil.copytree(run / "run", no_roadmap)
    (no_roadmap / "roadmap.json").unlink()
    r = run_cli("evaluate", "--run", no_roadmap, "--data", run / "bs")
    assert r.returncode == 2 and "no roadmap" in r.stderr
    other = tmp_path / "other"
    collect(CollectConfig(task="shelf_arrangement", views=("front",), pairs=3, holdout=3, seed=1, size=32), other,
            workers=1, progress=False)
    r = run_cli("evaluate", "--run", run / "run", "--data", other)
    assert r.returncode == 2 and "of task shelf_arrangement" in r.stderr
    empty = tmp_path / "empty"
    shutil.copytree(run / "bs" / "holdout", empty)
    (empty / "pairs.jsonl").write_text("")
    r = run_cli("evaluate", "--run", run / "run", "--data", empty)
    assert r.returncode == 2 and "empty" in r.stderr and "Traceback" not in r.stderr


def test_tsne_plot_subsamples_large_sets(tmp_path):
    rng = np.random.default_rng(0)
    z = np.concatenate([rng.normal(c, 0.1, (60, 12)) for c in (0, 5, 10)])
    states = ["a"] * 60 + ["b"] * 60 + ["c"] * 60
    from learning.metrics import tsne_plot
    tsne_plot(z, states, tmp_path / "t.png", "t", max_points=50)
    assert (tmp_path / "t.png").stat().st_size > 1000


def test_a_run_trained_elsewhere_evaluates_on_its_dataset_folder(run, tmp_path):
    moved = tmp_path / "moved"
    shutil.copytree(run / "run", moved)
    config = json.loads((moved / "config.json").read_text())
    config["data"] = "/nowhere/it/was/trained/train"             # the path of the machine that trained it
    (moved / "config.json").write_text(json.dumps(config))
    from learning.run import write_manifest
    write_manifest(moved)
    r = run_cli("evaluate", "--run", moved, "--data", run / "bs", "--queries", 20, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert 0 <= out["nodes_determined_correct"] <= out["nodes_determined"] <= out["nodes"]
    other = tmp_path / "other"
    collect(CollectConfig(task="box_stacking", views=("front",), pairs=5, holdout=3, seed=9, size=48), other,
            workers=1, progress=False)
    r = run_cli("evaluate", "--run", moved, "--data", other)
    assert r.returncode == 2 and "training split is not here" in r.stderr


def test_planning_scores_read_through_settled_ends():
    chain = _chain_states(6)
    rm, z, state_of, _ = _chain_roadmap(chain)
    truth = node_states(rm.labels, state_of, rm.n_nodes)
    nearest = [{"node": rm.nearest(zk)[0], "reach": 1.0} for zk in z]
    plain = planning_scores(rm, truth, z, state_of, "box_manipulation", queries=200)
    assert planning_scores(rm, truth, z, state_of, "box_manipulation", 200, ends=nearest) == plain
    refused = [None if k < 10 else e for k, e in enumerate(nearest)]         # the reader refuses node 0's images
    scores = planning_scores(rm, truth, z, state_of, "box_manipulation", 200, ends=refused)
    assert 0 < scores["pct_refused"] < 100 and scores["pct_any"] == 100 - scores["pct_refused"]
    moved = [{"node": 1, "reach": 1.0} if k < 10 else e for k, e in enumerate(nearest)]   # read as node 1: wrong,
    scores = planning_scores(rm, truth, z, state_of, "box_manipulation", 200, ends=moved)  # and beyond its radius
    assert scores["pct_refused"] > 0 and scores["pct_any"] < 100
    far_reach = [{"node": 1, "reach": 1e6} if k < 10 else e for k, e in enumerate(nearest)]
    scores = planning_scores(rm, truth, z, state_of, "box_manipulation", 200, ends=far_reach)
    assert scores["pct_refused"] == 0 and scores["pct_any"] < 100         # accepted, and planned from the wrong state


def test_evaluate_reads_queries_as_plan_does(run, monkeypatch, tmp_path):
    from core import defaults
    from core.errors import BadInput
    from learning.evaluate import evaluate_run
    assert (run / "run" / "occupancy.onnx").exists()           # train fits the head by default
    roadmap = evaluate_run(str(run / "run"), str(run / "bs"), queries=100)
    monkeypatch.setattr(defaults, "MIN_READING_MARGIN", 0.0)
    monkeypatch.setattr(defaults, "MIN_CELL_CONFIDENCE", 1.01)      # a head never sure: the nearest node decides
    same = evaluate_run(str(run / "run"), str(run / "bs"), queries=100, reader="head")
    assert same["reader"] == "head" and roadmap["reader"] == "roadmap"
    assert {k: same[k] for k in ("pct_any", "pct_all", "pct_refused")} == \
        {k: roadmap[k] for k in ("pct_any", "pct_all", "pct_refused")}
    monkeypatch.setattr(defaults, "MIN_READING_MARGIN", 1.01)       # every image about as near two nodes
    assert evaluate_run(str(run / "run"), str(run / "bs"), queries=100, reader="head")["pct_refused"] == 100.0
    headless = tmp_path / "headless"
    r = run_cli("train", "--data", run / "bs", "--model", "pca", "--image-size", 32, "--occupancy-head", "off",
                "--out", headless)
    assert r.returncode == 0, r.stderr
    with pytest.raises(BadInput, match="no occupancy head"):
        evaluate_run(str(headless), str(run / "bs"), queries=10, reader="head")
    r = run_cli("evaluate", "--run", headless, "--data", run / "bs", "--reader", "head")
    assert r.returncode == 2 and "no occupancy head" in r.stderr and "Traceback" not in r.stderr
