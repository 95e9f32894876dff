"""Closed loop: a perturbation and a slip are noticed and the goal is still reached; failed edges are avoided."""
import json
import shutil

import pytest

import cli
from conftest import ROOT
from learning.run import repairs_path
from pipeline.choose_run import load_planning_run
from pipeline.closed_loop import RoadmapPolicy, load_repairs
from pipeline.plan import _render
from tamp.episode import Disturbances, StopRule, run_episode
from tamp.execute import Executor

BM = "box_manipulation"
START, GOAL = "110100100", "101100100"      # one action (1 -> 2) apart


class ScriptedRng:
    """uniform() returns the scripted values, then 1.0 (no fault); integers() as numpy's."""

    def __init__(self, values, seed=0):
        import numpy as np
        self.values, self.np = list(values), np.random.default_rng(seed)

    def uniform(self, *args):
        return self.values.pop(0) if self.values else 1.0

    def integers(self, *args, **kwargs):
        return self.np.integers(*args, **kwargs)


@pytest.fixture(scope="module")
def loaded():
    return load_planning_run(ROOT / "models" / BM)


def _nodes(loaded, states):
    truth = [n["believed_state"] for n in loaded.nodes]
    return [truth.index(s) for s in states]


def _loop(loaded, rng, **faults):
    import numpy as np
    start_node, goal_node = _nodes(loaded, [START, GOAL])
    executor = Executor(BM, START, None, html=False, log=lambda _: None)
    policy = RoadmapPolicy(loaded.roadmap, start_node, goal_node, max_replans=4, log=lambda _: None)
    camera = np.random.default_rng(5)
    episode = run_episode(executor, policy, rng=rng, disturbances=Disturbances(**faults),
                          stop=StopRule(at_failure=False, max_steps=policy.step_budget(4)),
                          observe=lambda state: loaded.locate(_render(loaded, state, "top", int(camera.integers(1 << 30)))))
    return episode, policy


def test_closed_loop_notices_a_perturbation_and_still_reaches_the_goal(loaded):
    # step 1: no slip (1.0), then a perturbation (0.0 < 1): someone moves an object after the first action
    episode, policy = _loop(loaded, ScriptedRng([1.0, 0.0]), perturb=1.0, perturb_max=1)
    assert len(episode.perturbations) == 1
    assert policy.replans >= 1 and policy.observed_nodes[1] != episode.steps[0].info["expected"]
    assert episode.execution.final_state == GOAL, episode.stop_reason


def test_closed_loop_notices_a_slip_and_still_reaches_the_goal(loaded):
    episode, policy = _loop(loaded, ScriptedRng([0.0]), slip=0.5)       # only the first grasp slips
    first = episode.steps[0]
    assert first.slipped and not first.verdict["success"]
    assert policy.replans >= 1
    assert episode.execution.final_state == GOAL, episode.stop_reason
    assert policy.failures[(first.info["from"], first.info["expected"])] >= 1


def test_an_edge_that_always_fails_is_avoided_on_the_next_plan(tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(ROOT / "models" / BM, run)
    from scenes.images import write_png
    from scenes.observe import Renderer, render_seeded
    renderer = Renderer(BM)
    for name, state, seed in (("s.png", START, 1), ("g.png", GOAL, 2)):
        rgb, _ = render_seeded(renderer, state, "top", seed)
        write_png(tmp_path / name, rgb, {"task": BM, "state": state, "view": "top"})
    args = ["plan", "--start", str(tmp_path / "s.png"), "--goal", str(tmp_path / "g.png"), "--run", str(run)]
    first = json.loads(_ok(capsys, *args, "--no-sim", "--out", str(tmp_path / "a"), "--json"))
    assert len(first["actions"]) == 1
    edge = tuple(first["nodes"])
    # Every grasp slips: the edge fails every time (exit 3); the failures are saved beside the run, not in it.
    before = sorted(p.name for p in run.iterdir())
    code = cli.main([*args, "--closed-loop", "--slip", "1", "--max-replans", "1", "--save-repairs", "--no-html",
                     "--out", str(tmp_path / "b"), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 3 and doc["verdict"] == "failed" and doc["repairs_file"] == str(repairs_path(run))
    assert sorted(p.name for p in run.iterdir()) == before and repairs_path(run).parent == run.parent
    repairs = load_repairs(run)
    assert repairs[edge] >= 1
    again = json.loads(_ok(capsys, *args, "--no-sim", "--out", str(tmp_path / "c"), "--json"))
    path = again["nodes"]
    assert edge not in set(zip(path, path[1:])) and len(path) > 2 and path[0] == edge[0] and path[-1] == edge[1]
    assert again["confidence"]["edges"] and all(e["failures"] == 0 for e in again["confidence"]["edges"])


def _ok(capsys, *args):
    code = cli.main(list(args))
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return captured.out


@pytest.mark.parametrize("args,words", [
    (["--perturb", "1.5"], "--perturb"), (["--slip", "-0.1"], "--slip"), (["--closed-loop", "--no-sim"], "--closed-loop"),
])
def test_bad_fault_options_exit_2(tmp_path, capsys, args, words):
    code = cli.main(["plan", "--start", str(ROOT / "README.md"), "--goal", str(ROOT / "README.md"), *args,
                     "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err


def test_shortest_paths_avoid_failed_edges(loaded):
    a, b = _nodes(loaded, [START, GOAL])
    assert loaded.roadmap.shortest_paths(a, b, avoid={}) == [[a, b]]
    around = loaded.roadmap.shortest_paths(a, b, avoid={(a, b): 3})
    assert around and all((a, b) not in set(zip(p, p[1:])) and (b, a) not in set(zip(p, p[1:])) for p in around)


def test_a_broken_repairs_file_is_one_clear_error(tmp_path):
    from learning.run import BadRun
    run = tmp_path / "run"
    run.mkdir()
    repairs_path(run).write_text("{not json")
    with pytest.raises(BadRun, match="repairs file"):
        load_repairs(run)
