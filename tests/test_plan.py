"""`plan` end to end on the shipped default run: images -> nodes -> actions -> simulated execution -> checks."""
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import cli
from conftest import ROOT
from pipeline.demo import demo_states

BM = "box_manipulation"
PLAN_KEYS = {"task", "start_node", "goal_node", "nodes", "states", "actions", "motion", "simulation", "robot",
             "ros2_files", "trajectory_file", "html_file", "timings"}


def _render(task, state, path, view=None, seed=1, distractors=0):
    from scenes.images import write_png
    from scenes.observe import Renderer, render_seeded
    from scenes.rules import get_task
    view = view or get_task(task).views[0]
    rgb, _ = render_seeded(Renderer(task), state, view, seed, distractors)
    write_png(path, rgb, {"task": task, "state": state, "view": view})
    return path


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    folder = tmp_path_factory.mktemp("images")
    start = _render(BM, "110100100", folder / "start.png", "top", 3)
    goal = _render(BM, "101100100", folder / "goal.png", "side", 4)       # one action (1 -> 2) away
    far = _render(BM, "000001111", folder / "far.png", "top", 5)
    rng = np.random.default_rng(0)
    from PIL import Image
    Image.fromarray(rng.integers(0, 256, (256, 256, 3), dtype=np.uint8)).save(folder / "noise.png")
    Image.fromarray(np.full((256, 256, 3), 128, np.uint8)).save(folder / "blank.png")
    _render("shelf_arrangement", "11110000", folder / "shelf.png", distractors=5)
    grey = np.asarray(Image.open(start).convert("L")).astype(np.uint16) * 257
    Image.fromarray(grey).save(folder / "grey16.png")
    (folder / "text.png").write_text("not an image")
    (folder / "truncated.png").write_bytes(start.read_bytes()[:3000])
    wide = Image.new("RGB", (640, 512), (90, 90, 90))      # the start, twice the size, with borders left and right
    wide.paste(Image.open(start).convert("RGB").resize((512, 512)), (64, 0))
    wide.save(folder / "wide.jpg", quality=95)
    return folder


def _run(capsys, *args):
    code = cli.main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_plan_end_to_end_executes_and_verifies_the_goal(images, tmp_path, capsys):
    out = tmp_path / "plan"
    code, stdout, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"),
                             "--task", BM, "--out", str(out), "--json")
    assert code == 0, err
    doc = json.loads(stdout)
    assert PLAN_KEYS <= set(doc) and doc == json.loads((out / "plan.json").read_text())
    assert doc["actions"] == [{"pick": 1, "place": 2}]
    assert doc["start_state"] == {"state": "110100100", "source": "believed (start node)"}
    assert doc["verdict"] == "success" and doc["final_observation"]["view"] == "top"
    sim = doc["simulation"]
    assert sim["ran"] and sim["success"] and sim["final_state"] == "101100100"
    assert doc["final_observation"]["in_goal_node"] is True
    assert doc["motion"][0]["ok"] and doc["motion"][0]["duration_s"] > 1
    for key in ("trajectory_file", "html_file", "storyboard_file"):
        assert doc[key] and (out / doc[key].split("/")[-1]).exists()
    assert len(doc["states"]) == len(doc["nodes"]) == 2
    assert doc["robot"] == "panda" and doc["ros2_files"] == ["ros2/action_01.yaml", "ros2/action_01.json"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert all((out / name).is_file() and name in manifest["files"] for name in doc["ros2_files"])


def test_a_plan_without_simulation_never_imports_torch_or_drake(images, tmp_path):
    code = ("import sys, cli; rc = cli.main(['plan', '--start', sys.argv[1], '--goal', sys.argv[2], '--no-sim', "
            "'--out', sys.argv[3]]); print(rc, 'torch' in sys.modules, 'pydrake' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code, str(images / "start.png"), str(images / "goal.png"),
                           str(tmp_path / "p")], capture_output=True, text=True, cwd=ROOT)
    assert proc.stdout.splitlines()[-1].split() == ["0", "False", "False"], proc.stdout + proc.stderr


def test_demo_writes_ros2_goals_that_pass_the_checker(tmp_path, capsys):
    out = tmp_path / "demo"
    code, stdout, err = _run(capsys, "demo", "--task", "box_stacking", "--seed", "1", "--no-html", "--robot", "fr3",
                             "--out", str(out), "--json")
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["robot"] == "fr3" and len(doc["ros2_files"]) == 2 * len(doc["actions"]) > 0
    for name in ["trajectory.json", *doc["ros2_files"]]:
        code, text, err = _run(capsys, "check-trajectory", str(out / name), "--robot", "fr3")
        assert code == 0 and "verdict: ok" in text, (name, text, err)


def test_plan_without_simulation_and_with_the_task_recognised(images, tmp_path, capsys):
    code, stdout, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "far.png"),
                             "--no-sim", "--out", str(tmp_path / "p"), "--json")
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["task"] == BM and any("recognised task box_manipulation" in n for n in doc["notes"])
    assert doc["simulation"]["ran"] is False and doc["motion"] == []
    # The roadmap's actions, applied by the task rules to the true start, reach the true goal.
    from scenes.rules import Action, get_task
    state = "110100100"
    for a in doc["actions"]:
        state = get_task(BM).apply(state, Action(a["pick"], a["place"]))
    assert state == "000001111"
    assert doc["timings"]["roadmap_s"] < 1.0
    # loading the run (and torch) is timed apart from encoding the two images
    assert {"read_s", "load_s", "encode_s", "roadmap_s", "total_s"} <= doc["timings"].keys()


@pytest.mark.parametrize("name,words", [
    ("noise.png", "goal image"), ("blank.png", "goal image"), ("shelf.png", "goal image"),
])
def test_plan_refuses_images_that_show_no_known_state(images, tmp_path, capsys, name, words):
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / name),
                        "--task", BM, "--no-sim", "--out", str(tmp_path / "p"))
    lines = [line for line in err.splitlines() if line.startswith("error")]
    assert code == 2 and len(lines) == 1 and words in lines[0] and name in lines[0], err


@pytest.mark.parametrize("name,words", [
    ("missing.png", "does not exist"), ("text.png", "not an image"), ("truncated.png", "truncated"),
])
def test_plan_bad_files_exit_2_in_one_line(images, tmp_path, capsys, name, words):
    code, _, err = _run(capsys, "plan", "--start", str(images / name), "--goal", str(images / "goal.png"),
                        "--task", BM, "--no-sim", "--out", str(tmp_path / "p"))
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and words in lines[0], err


def test_other_sizes_are_converted_with_a_note_and_greyscale_is_refused(images, tmp_path, capsys):
    code, stdout, err = _run(capsys, "plan", "--start", str(images / "wide.jpg"), "--goal", str(images / "goal.png"),
                             "--task", BM, "--no-sim", "--out", str(tmp_path / "p"), "--json")
    assert code == 0, err
    notes = " | ".join(json.loads(stdout)["notes"])
    assert "centre-cropped" in notes and "resized" in notes
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "grey16.png"),
                        "--task", BM, "--no-sim", "--out", str(tmp_path / "p"))
    assert code == 2 and "greyscale" in err and len(err.strip().splitlines()) == 1, err


def test_a_run_folder_that_is_not_ours_and_an_unreachable_goal(images, tmp_path, capsys):
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "config.json").write_text('{"format": "something-else"}')
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"),
                        "--run", str(fake), "--no-sim", "--out", str(tmp_path / "p"))
    assert code == 2 and "not a run folder of ours" in err
    # A copy of the default run with every edge removed: no path between two different nodes.
    cut = tmp_path / "cut"
    shutil.copytree(ROOT / "models" / BM, cut)
    roadmap = json.loads((cut / "roadmap.json").read_text())
    roadmap["directed_edges"] = []
    (cut / "roadmap.json").write_text(json.dumps(roadmap))
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"),
                        "--run", str(cut), "--no-sim", "--out", str(tmp_path / "p"))
    assert code == 2 and "roadmap.json does not match its SHA-256" in err, err     # an edited run is refused
    from learning.run import write_manifest
    write_manifest(cut)                                                           # ... unless re-signed
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"),
                        "--run", str(cut), "--no-sim", "--out", str(tmp_path / "p"))
    assert code == 2 and "not reachable" in err, err


def test_demo_states_are_seeded_and_distinct():
    for task in ("box_manipulation", "box_stacking", "shelf_arrangement"):
        a, b = demo_states(task, 3)
        assert (a, b) == demo_states(task, 3) and a != b


def test_start_and_goal_of_different_tasks_are_refused(images, tmp_path, capsys):
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "shelf.png"),
                        "--no-sim", "--out", str(tmp_path / "p"))
    assert code == 2 and "different tasks" in err and "shelf_arrangement" in err, err


def test_two_tasks_whose_layouts_tie_are_told_apart_by_colour_or_refused():
    from types import SimpleNamespace
    from core.errors import Refused
    from learning.nodes import colour_signature, signature
    from pipeline.choose_run import recognise_task
    from pipeline.observation import Observation
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    rgb[16:40, 8:30] = (200, 30, 30)
    sig, colours = signature(rgb), colour_signature(rgb)
    obs = Observation("image", rgb)
    noise = rng.normal(0, 0.1, sig.shape).astype(np.float32)

    def run(task, layout_noise, colour_offset):
        return SimpleNamespace(task=task, appearance=(sig + layout_noise)[None, :], appearance_reach=1.0,
                               colours=(colours + colour_offset)[None, :], colour_reach=(1.0, 0.5))
    near, nearer = noise, noise * 0.95         # layouts within 1.1x of each other: a tie
    assert recognise_task(obs, [run("a", near, 0.0), run("b", nearer, 0.3)], "start") == "a"
    assert recognise_task(obs, [run("a", near, 0.3), run("b", nearer, 0.0)], "start") == "b"
    with pytest.raises(Refused, match="could show"):         # neither layout nor colours tell them apart
        recognise_task(obs, [run("a", near, 0.1), run("b", nearer, 0.1)], "start")
    # Beyond the tie, the layout decides whatever the colours say ...
    assert recognise_task(obs, [run("a", noise * 3, 0.0), run("b", noise, 0.3)], "start") == "b"
    # ... and a task whose layout lies beyond its own spread is no candidate.
    far = SimpleNamespace(**{**vars(run("a", near, 0.0)), "appearance_reach": 1e-4})
    assert recognise_task(obs, [far, run("b", nearer, 0.3)], "start") == "b"
    with pytest.raises(Refused, match="none of the scenes"):
        recognise_task(obs, [far], "start")


def test_every_shipped_default_is_small_and_complete():
    total = 0
    for task in ("box_manipulation", "box_stacking", "shelf_arrangement"):
        run = ROOT / "models" / task
        for name in ("config.json", "weights.safetensors", "roadmap.json", "roadmap.npz", "nodes.json",
                     "appearance.npz"):
            assert (run / name).exists(), f"{task}: {name}"
        total += sum(f.stat().st_size for f in run.rglob("*") if f.is_file())
        assert json.loads((run / "config.json").read_text())["task"] == task
    assert total < 20e6


def _png(rgb, path, text=None):
    from scenes.images import write_png
    write_png(path, rgb, text or {})
    return path


def test_plans_from_pixels_alone_false_chunks_change_nothing(images, tmp_path, capsys):
    """A PNG's text chunks (which `render` writes for scoring) are never read: stripped, or lying about the
    state, the view and the task, the same pixels give the same nodes, actions and verdict."""
    from scenes.images import read_rgb
    start, goal = read_rgb(images / "start.png"), read_rgb(images / "goal.png")
    variants = {
        "stripped": ({}, {}),
        "lying": ({"task": "shelf_arrangement", "state": "000001111", "view": "side"},
                  {"task": BM, "state": "110100100", "view": "top"}),
    }
    docs = {}
    for name, (s_text, g_text) in variants.items():
        s = _png(start, tmp_path / f"{name}_start.png", s_text)
        g = _png(goal, tmp_path / f"{name}_goal.png", g_text)
        code, stdout, err = _run(capsys, "plan", "--start", str(s), "--goal", str(g), "--no-html",
                                 "--out", str(tmp_path / name), "--json")
        assert code == 0, err
        docs[name] = json.loads(stdout)
    keys = ("task", "start_node", "goal_node", "nodes", "actions", "verdict", "start_state", "goal_state")
    assert [docs["stripped"][k] for k in keys] == [docs["lying"][k] for k in keys]
    assert docs["stripped"]["verdict"] == "success" and docs["stripped"]["actions"] == [{"pick": 1, "place": 2}]
    assert docs["stripped"]["final_observation"]["view"] == docs["lying"]["final_observation"]["view"] == "top"


def test_an_undetermined_node_is_refused_with_a_plan_json_saying_why(images, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(ROOT / "models" / BM, run)
    nodes = json.loads((run / "nodes.json").read_text())
    for n in nodes["nodes"]:
        n["believed_state"], n["determined"] = None, False
    (run / "nodes.json").write_text(json.dumps(nodes))
    from learning.run import write_manifest
    write_manifest(run)
    out = tmp_path / "p"
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"),
                        "--run", str(run), "--no-html", "--out", str(out))
    lines = [line for line in err.splitlines() if line.startswith("error")]
    assert code == 2 and len(lines) == 1 and "undetermined" in lines[0], err
    doc = json.loads((out / "plan.json").read_text())
    assert doc["verdict"] == "refused" and "undetermined" in doc["stop_reason"] and doc["simulation"]["ran"] is False


def test_a_reused_output_folder_holds_only_the_new_plan(images, tmp_path, capsys):
    out = tmp_path / "p"
    args = ["plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"), "--out", str(out)]
    assert _run(capsys, *args, "--no-html")[0] == 0
    assert (out / "trajectory.json").exists() and (out / "final.png").exists()
    code, stdout, err = _run(capsys, *args, "--no-sim", "--json")
    assert code == 0, err
    assert not (out / "trajectory.json").exists() and not (out / "final.png").exists()
    assert not (out / "ros2").exists()                      # the previous plan's ROS 2 goals went with it
    assert json.loads((out / "plan.json").read_text())["verdict"] == "not simulated"
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "storyboard.png").write_bytes(b"someone else's")
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"),
                        "--no-sim", "--out", str(foreign))
    assert code == 2 and "left as it is" in err and (foreign / "storyboard.png").read_bytes() == b"someone else's"
    (out / "my_notes.txt").write_text("mine")               # the user's file inside a plan folder of ours ...
    assert _run(capsys, *args, "--no-sim")[0] == 0
    assert (out / "my_notes.txt").read_text() == "mine"     # ... outlives the next plan there
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "plan" and "my_notes.txt" not in manifest["files"] and "plan.json" in manifest["files"]
    code, _, err = _run(capsys, "plan", "--start", str(out / "storyboard.png"), "--goal", str(images / "goal.png"),
                        "--no-sim", "--out", str(out))     # an input the new plan would delete
    assert code == 2 and "previous plan" in err and (out / "storyboard.png").exists()


def test_an_image_that_reads_as_two_states_is_refused_with_a_plan_json_saying_how_sure(images, tmp_path, capsys,
                                                                                     monkeypatch):
    """With the margin floor above every reading, the start is refused; plan.json keeps why and each margin."""
    from core import defaults
    monkeypatch.setattr(defaults, "MIN_READING_MARGIN", 1.01)
    monkeypatch.setattr(defaults, "MIN_CELL_CONFIDENCE", 1.01)       # and the occupancy head is never sure
    out = tmp_path / "p"
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"),
                        "--no-sim", "--out", str(out))
    lines = [line for line in err.splitlines() if line.startswith("error")]
    assert code == 2 and len(lines) == 1 and "reads almost as well as two states" in lines[0], err
    doc = json.loads((out / "plan.json").read_text())
    assert doc["verdict"] == "refused" and doc["actions"] == [] and doc["confidence"]["score"] == 0.0
    assert 0.0 <= doc["confidence"]["observations"]["start"]["margin"] <= 1.0
    assert "two states" in doc["stop_reason"]


def test_the_occupancy_head_settles_an_image_the_margin_alone_would_refuse(images, tmp_path, capsys, monkeypatch):
    from core import defaults
    monkeypatch.setattr(defaults, "MIN_READING_MARGIN", 1.01)
    out = tmp_path / "p"
    code, _, err = _run(capsys, "plan", "--start", str(images / "start.png"), "--goal", str(images / "goal.png"),
                        "--no-sim", "--out", str(out))
    assert code == 0, err
    doc = json.loads((out / "plan.json").read_text())
    for role, state in (("start", "110100100"), ("goal", "101100100")):
        seen = doc["confidence"]["observations"][role]
        assert seen["cells"] == state and seen["read_by"] == "roadmap and cells", seen
        assert defaults.MIN_CELL_CONFIDENCE <= seen["cell_confidence"] <= 1.0
    assert doc["actions"] == [{"pick": 1, "place": 2}]


def test_settling_a_reading_with_and_without_the_occupancy_head():
    from core import defaults
    from learning.reading import settle
    believed = ["110", "011", "101", None]
    near = {"node": 0, "distance": 0.1, "radius": 1.0, "margin": 0.6}
    unclear = {**near, "margin": 0.1}
    assert settle(near, believed) == "first" and settle(unclear, believed) == "margin"     # an older run: no head

    def head(reading, cells, sure=0.9, match=None, match_distance=0.2, match_radius=1.0):
        """A reading with the head's cells; `match`: the nearest node of the cells' state (-1: none has it)."""
        match = believed.index(cells) if match is None and cells in believed else -1 if match is None else match
        if match == reading["node"]:
            match_distance, match_radius = reading["distance"], reading["radius"]
        return {**reading, "cells": cells, "cell_confidence": sure, "cells_node": match,
                "cells_distance": match_distance if match >= 0 else float("inf"), "cells_radius": match_radius}

    assert settle(head(unclear, "110"), believed) == "first"                 # the cells say which of the two
    assert settle(head(unclear, "011"), believed) == "other"
    reach = defaults.CELLS_RADIUS_REACH
    assert settle(head(unclear, "101", match_distance=reach - 0.2), believed) == "other"    # any node of that state
    assert settle(head(unclear, "011", match_distance=reach + 0.5), believed) == "margin"   # beyond its reach
    assert settle(head(unclear, "110", sure=0.2), believed) == "margin"      # a head that is not sure decides nothing
    assert settle(head(near, "110", sure=0.2), believed) == "first"
    assert settle(head(near, "111"), believed) == "cells"                    # sure, and no node has that state
    assert settle(head(near, "011"), believed) == "other"
    assert settle(head(unclear, "111"), believed) == "margin"                # an undetermined node matches nothing
    assert settle(head({**near, "node": 3}, "101"), believed) == "first"     # an undetermined node: nothing to contradict
    assert settle(head({**unclear, "node": 3}, "101"), believed) == "other"  # ... unless the margin leaves it unclear
    far = {**near, "distance": reach + 0.5}
    assert settle(head(far, "011"), believed) == "other" and settle(head(far, "110"), believed) == "first"
    assert settle(head(far, "111"), believed) == "first"                     # the roadmap then refuses it as far
    just_beyond = {**near, "distance": 1.5}          # within CELLS_RADIUS_REACH x its radius
    assert settle(head(just_beyond, "110"), believed) == "near"
    assert settle(head(just_beyond, "110", sure=0.2), believed) == "first"      # the roadmap then refuses it
    assert settle(just_beyond, believed) == "first"


def test_settled_moves_a_reading_to_the_node_its_cells_name():
    from core import defaults
    from learning.reading import settled
    believed = ["110", "011"]
    reading = {"node": 0, "distance": 0.5, "radius": 1.0, "margin": 0.1, "cells": "011", "cell_confidence": 0.9,
               "cells_node": 1, "cells_distance": 1.5, "cells_radius": 1.0}
    moved = settled(reading, "other", believed)
    assert (moved["node"], moved["distance"], moved["radius"]) == (1, 1.5, 1.0)
    assert moved["reach"] == defaults.CELLS_RADIUS_REACH and moved["read_by"].startswith("cells")
    assert settled({**reading, "cells": "110"}, "first", believed) == {"read_by": "roadmap and cells"}
    assert settled(reading, "first", believed) == {"read_by": "roadmap"}
    assert settled(reading, "near", believed)["reach"] == defaults.CELLS_RADIUS_REACH


def test_the_cells_back_a_crop_only_when_the_squashed_frame_does_not_read_its_own_node():
    from types import SimpleNamespace
    from pipeline.plan import _cells_back_the_crop

    class Head:                    # reads the squashed frame as told
        image_size = 8

        def __init__(self, p):
            self.p = np.array(p, float)         # one row: the squashed frame's cells

        def predict_proba(self, images):
            return self.p[:len(images)]

    squashed = np.zeros((16, 16, 3), np.uint8)
    nodes = [{"believed_state": "10"}, {"believed_state": "01"}]
    crop = {"node": 0, "cells": "10", "cell_confidence": 0.8}     # the crop's reading: sure, node 0's state
    run = SimpleNamespace(nodes=nodes, occupancy=Head([[0.5, 0.5]]))
    assert _cells_back_the_crop(run, crop, squashed, 1)                  # the squashed frame unsure
    run.occupancy = Head([[0.1, 0.9]])
    assert not _cells_back_the_crop(run, crop, squashed, 1)              # both read surely as their own node
    run.occupancy = Head([[0.5, 0.5]])
    assert not _cells_back_the_crop(run, {**crop, "cell_confidence": 0.2}, squashed, 1)    # not sure of the crop
    assert not _cells_back_the_crop(run, {**crop, "cells": "01"}, squashed, 1)      # the crop's cells are not its node's
    run.occupancy = None
    assert not _cells_back_the_crop(run, crop, squashed, 1)              # a run without a head: the fit ratio alone


def test_a_node_the_cells_vouch_for_reaches_farther():
    from learning.roadmap import Refusal, Roadmap
    rm = Roadmap(centers=np.array([[0.0, 0.0], [5.0, 0.0]]), radius=np.ones(2), labels=np.zeros(0))
    z = np.array([1.5, 0.0])                   # 1.5x beyond node 0's radius
    assert isinstance(rm.plan(z, z), Refusal)
    assert rm.plan(z, z, reach=(2.0, 2.0)).paths == [[0]]
    assert isinstance(rm.plan(z, z, nodes=(1, 1), reach=(2.0, 2.0)), Refusal)     # node 1 is 3.5 away


def test_the_reading_margin_is_one_on_a_node_and_zero_half_way_between_two():
    from learning.roadmap import Roadmap
    rm = Roadmap(centers=np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 5.0]]), radius=np.ones(3), labels=np.zeros(0))
    assert rm.margin(np.array([0.0, 0.0])) == 1.0
    assert abs(rm.margin(np.array([1.0, 0.0]))) < 1e-9
    assert 0.0 < rm.margin(np.array([0.5, 0.0])) < 1.0


def test_a_wider_frame_of_the_same_scene_plans_as_the_square_one(images, tmp_path, capsys):
    """The image-size rule: a W x H frame (same vertical field of view) is centre-cropped to H x H, which is
    the square render's scene, then resized to the model's input; so 640x480 plans as 256x256 does."""
    from scenes.images import write_png
    from scenes.observe import Renderer, render_seeded
    wide, _ = render_seeded(Renderer(BM), "110100100", "top", 3, size=480, width=640)
    write_png(tmp_path / "wide.png", wide)
    docs = []
    for start in (images / "start.png", tmp_path / "wide.png"):
        code, stdout, err = _run(capsys, "plan", "--start", str(start), "--goal", str(images / "far.png"),
                                 "--no-sim", "--out", str(tmp_path / start.stem), "--json")
        assert code == 0, err
        docs.append(json.loads(stdout))
    assert docs[0]["start_node"] == docs[1]["start_node"] and docs[0]["actions"] == docs[1]["actions"]
    assert any("640x480" in note for note in docs[1]["notes"])
