"""Careless and hostile input, one class at a time (issue 17); `benchmarks/hostile_inputs.py` randomises them.

Classes: never delete what the tool did not make; every artefact whole or refused; arguments checked
before any work, with the flag named; say what happened (colours the model cannot read are refused).
"""
import json
import os
import shutil

import numpy as np
import pytest

import cli
from conftest import message_lines
from core import artefacts

BM = "box_manipulation"


def _run(capsys, *args):
    code = cli.main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A tiny dataset and run, a rendered start/goal pair, and the user's own folder and file."""
    root = tmp_path_factory.mktemp("hostile")
    assert cli.main(["collect", "--task", BM, "--views", "top", "--pairs", "30", "--holdout", "8", "--size", "64",
                     "--seed", "5", "--out", str(root / "data")]) == 0
    assert cli.main(["train", "--data", str(root / "data"), "--model", "pca", "--image-size", "32",
                     "--out", str(root / "run")]) == 0
    for name, state, view, seed in (("start", "110100100", "top", 3), ("goal", "101100100", "side", 4)):
        assert cli.main(["render", "--task", BM, "--state", state, "--view", view, "--seed", str(seed),
                         "--out", str(root / f"{name}.png")]) == 0
    mine = root / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    (root / "notes.txt").write_text("keep me")
    return root


def _untouched(world):
    return (world / "mine" / "thesis.tex").read_text() == "years of work" and \
        (world / "notes.txt").read_text() == "keep me" and sorted(p.name for p in (world / "mine").iterdir()) == ["thesis.tex"]


# -- never delete what the tool did not make ---------------------------------------------
@pytest.mark.parametrize("target", ["mine", "notes.txt"])
@pytest.mark.parametrize("command", ["collect", "train", "plan", "execute", "benchmark", "demo"])
def test_no_command_writes_over_the_users_files(world, capsys, command, target):
    out = world / target
    argv = {
        "collect": ["collect", "--task", BM, "--views", "top", "--pairs", "3", "--holdout", "1", "--resume"],
        "train": ["train", "--data", world / "data", "--model", "pca", "--force"],
        "plan": ["plan", "--start", world / "start.png", "--goal", world / "goal.png", "--no-sim"],
        "execute": ["execute", "--task", BM, "--start-state", "110100100", "--actions", "1-2", "--no-html"],
        "benchmark": ["benchmark", "--task", BM, "--views", "top", "--pairs", "5", "--holdout", "2", "--models", "pca"],
        "demo": ["demo", "--no-html"],
    }[command]
    code, _, err = _run(capsys, *argv, "--out", out)
    assert code == 2 and len(message_lines(err)) == 1 and "left as it is" in err, err
    assert _untouched(world)


@pytest.mark.parametrize("flag,target", [("--tsne", "notes.png"), ("--out", "notes.png")])
def test_an_image_output_replaces_only_an_image_of_ours(world, capsys, flag, target):
    theirs = world / target
    theirs.write_bytes(b"their picture")
    argv = ["evaluate", "--run", world / "run", "--data", world / "data", "--queries", "5", "--tsne", theirs] \
        if flag == "--tsne" else ["render", "--task", BM, "--state", "110100100", "--out", theirs]
    code, _, err = _run(capsys, *argv)
    assert code == 2 and "not a file this tool wrote" in err and theirs.read_bytes() == b"their picture"
    theirs.unlink()
    assert _run(capsys, *argv)[0] == 0                   # a new one is written, and one of ours ...
    assert _run(capsys, *argv)[0] == 0                   # ... is replaced


def test_an_output_inside_an_input_is_refused(world, capsys):
    before = artefacts.read_manifest(world / "data")
    for out in (world / "data", world / "data" / "train" / "run", world / "data" / "holdout"):
        code, _, err = _run(capsys, "train", "--data", world / "data", "--model", "pca", "--force", "--out", out)
        assert code == 2 and ("overlap" in err or "left as it is" in err), err
    artefacts.check_manifest(world / "data", "dataset")   # the dataset is as collect wrote it
    assert artefacts.read_manifest(world / "data") == before


# -- every artefact whole or refused ------------------------------------------------------
@pytest.mark.parametrize("victim,how", [("roadmap.npz", "edit"), ("appearance.npz", "truncate"),
                                        ("nodes.json", "delete"), ("weights.safetensors", "pickle")])
def test_a_changed_run_file_is_named_and_refused(world, tmp_path, capsys, victim, how):
    run = tmp_path / "run"
    shutil.copytree(world / "run", run)
    path = run / victim
    if how == "edit":
        arrays = dict(np.load(path))
        arrays["labels"] = arrays["labels"] + 1      # every image in another node
        np.savez(path, **arrays)
    elif how == "truncate":
        path.write_bytes(path.read_bytes()[:100])
    elif how == "delete":
        path.unlink()
    else:
        import pickle
        path.write_bytes(pickle.dumps({"w": 1}))
    code, _, err = _run(capsys, "plan", "--run", run, "--start", world / "start.png", "--goal", world / "goal.png",
                        "--no-sim", "--out", tmp_path / "p")
    assert code == 2 and victim in err and len(message_lines(err)) == 1, err


@pytest.mark.parametrize("split", ["train", "holdout"])
def test_a_changed_dataset_is_named_and_refused_by_every_reader(world, tmp_path, capsys, split):
    data = tmp_path / "data"
    shutil.copytree(world / "data", data)
    image = sorted((data / split / "images").iterdir())[3]
    image.write_bytes(image.read_bytes()[:-200])
    for argv in (["train", "--data", data, "--model", "pca", "--out", tmp_path / "r"],
                 ["evaluate", "--run", world / "run", "--data", data, "--queries", "5"]):
        code, _, err = _run(capsys, *argv)
        assert code == 2 and image.name in err, err
    assert not (tmp_path / "r").exists()


def test_collect_resume_repairs_a_dataset_and_signs_it_again(world, tmp_path, capsys):
    data = tmp_path / "data"
    shutil.copytree(world / "data", data)
    image = sorted((data / "train" / "images").iterdir())[5]
    original = image.read_bytes()
    image.unlink()
    code, _, err = _run(capsys, "collect", "--task", BM, "--views", "top", "--pairs", "30", "--holdout", "8",
                        "--size", "64", "--seed", "5", "--resume", "--out", data)
    assert code == 0, err
    assert image.read_bytes() == original
    artefacts.check_manifest(data, "dataset")


def test_an_execution_folder_holds_one_executions_files(world, tmp_path, capsys):
    out = tmp_path / "e"
    assert _run(capsys, "execute", "--task", BM, "--start-state", "110100100", "--actions", "1-2", "--out", out)[0] == 0
    assert (out / "replay.html").exists() and artefacts.kind_of(out) == "execution"
    (out / "mine.txt").write_text("mine")
    assert _run(capsys, "execute", "--task", BM, "--start-state", "110100100", "--actions", "1-2", "--no-html",
                "--out", out)[0] == 0
    assert not (out / "replay.html").exists() and (out / "mine.txt").read_text() == "mine"
    artefacts.check_manifest(out, "execution")


def test_a_run_config_keeps_its_training_data_relative(world):
    config = json.loads((world / "run" / "config.json").read_text())
    assert not os.path.isabs(config["data"]) and (world / "run" / config["data"]).resolve() == (world / "data" / "train")


# -- arguments checked before any work, with the flag named -------------------------------
@pytest.mark.parametrize("argv,flag", [
    (["train", "--data", "DATA", "--model", "pca", "--lr", "nan"], "--lr"),
    (["train", "--data", "DATA", "--model", "pca", "--min-cluster-size", "1"], "--min-cluster-size"),
    (["collect", "--task", BM, "--views", "top", "--workers", "0"], "--workers"),
    (["collect", "--task", BM, "--views", "top", "--distractors", "1"], "--distractors"),
    (["collect", "--task", BM, "--views", "top,front"], "--views"),
    (["evaluate", "--run", "RUN", "--data", "DATA", "--queries", "0"], "--queries"),
    (["plan", "--start", "S", "--goal", "G", "--slip", "2"], "--slip"),
    (["plan", "--start", "S", "--goal", "G", "--max-replans", "-1"], "--max-replans"),
    (["benchmark", "--task", BM, "--views", "top", "--models", "pca,resnet"], "--models"),
    (["benchmark", "--task", BM, "--views", "top", "--holdout", "0"], "--holdout"),
    (["benchmark", "--task", BM, "--views", "top", "--ray-address", "nowhere"], "--ray-address"),
])
def test_a_bad_setting_is_refused_at_once_naming_its_flag(world, tmp_path, capsys, argv, flag):
    names = {"DATA": world / "data", "RUN": world / "run", "S": world / "start.png", "G": world / "goal.png"}
    argv = [names.get(a, a) for a in argv]
    if "--out" not in argv and argv[0] != "evaluate":
        argv += ["--out", tmp_path / "out"]
    code, _, err = _run(capsys, *argv)
    assert code == 2 and flag in err and len(message_lines(err)) == 1, err
    assert not (tmp_path / "out").exists()


def test_an_unwritable_output_is_refused_before_any_work(world, tmp_path, capsys, monkeypatch):
    import tempfile

    def no_space(*args, **kwargs):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(tempfile, "TemporaryDirectory", no_space)      # what writing there would meet
    for argv in (["execute", "--task", BM, "--start-state", "110100100", "--actions", "1-2"],
                 ["plan", "--start", world / "start.png", "--goal", world / "goal.png"],
                 ["train", "--data", world / "data", "--model", "pca"]):
        code, _, err = _run(capsys, *argv, "--out", tmp_path / "new")
        assert code == 2 and "cannot write" in err and "No space left" in err, err
        assert not (tmp_path / "new").exists()


# -- say what happened ------------------------------------------------------------------
def _recoloured(source, path, how):
    from PIL import Image
    rgb = np.asarray(Image.open(source).convert("RGB"))
    if how == "greyscale":
        rgb = np.repeat(rgb.mean(2, keepdims=True).astype(np.uint8), 3, 2)
    elif how == "red-blue swapped":
        rgb = rgb[:, :, ::-1]
    else:
        import cv2
        hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
        hsv[:, :, 0] = (hsv[:, :, 0].astype(int) + 15) % 180
        rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    Image.fromarray(np.ascontiguousarray(rgb)).save(path)
    return path


@pytest.mark.parametrize("how", ["greyscale", "red-blue swapped", "hue +30"])
def test_colours_the_model_cannot_read_are_refused_or_planned_right(world, tmp_path, capsys, how):
    """The shipped default: never a plan to another state (here: the start, recoloured, as the goal)."""
    start = world / "start.png"
    odd = _recoloured(start, tmp_path / "odd.png", how)
    code, stdout, err = _run(capsys, "plan", "--start", start, "--goal", odd, "--no-sim", "--json",
                             "--out", tmp_path / "p")
    assert code in (0, 2), err
    if code == 2:
        assert len(message_lines(err)) == 1 and ("colour" in err or "greyscale" in err), err
    else:
        assert json.loads(stdout)["actions"] == [], "a recoloured copy of the start planned as another state"


def test_identical_start_and_goal_says_it_is_a_zero_action_plan(world, tmp_path, capsys):
    code, stdout, _ = _run(capsys, "plan", "--start", world / "start.png", "--goal", world / "start.png", "--no-sim",
                           "--out", tmp_path / "p")
    assert code == 0 and "same state" in stdout and "zero actions" in stdout


def test_a_slow_command_says_what_it_does_within_a_second(world, tmp_path):
    import subprocess
    import sys
    import time
    from conftest import ROOT
    proc = subprocess.Popen([sys.executable, str(ROOT / "cli.py"), "plan", "--start", str(world / "start.png"),
                             "--goal", str(world / "goal.png"), "--no-html", "--out", str(tmp_path / "p")],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, cwd=ROOT)
    t0 = time.perf_counter()
    first = proc.stderr.readline()
    waited = time.perf_counter() - t0
    proc.kill()
    proc.communicate()
    # Within 1 s (and a loaded machine's slack): the status line, or, now that reading and locating take
    # under a second, plan's own first progress line (the nodes found; the simulation follows).
    said = first.strip().endswith("...") or "start node" in first
    assert said and waited < 1.5, (first, waited)


def test_a_stretched_frame_is_refused_or_planned_right(world, tmp_path, capsys):
    """Read centre-cropped and squashed whole; when the two readings disagree the plan is refused."""
    from PIL import Image
    from scenes.rules import reaches
    stretched = tmp_path / "wide.png"
    Image.open(world / "start.png").convert("RGB").resize((640, 480)).save(stretched)
    code, stdout, err = _run(capsys, "plan", "--start", stretched, "--goal", world / "goal.png", "--no-sim", "--json",
                             "--out", tmp_path / "p")
    assert code in (0, 2), err
    if code == 2:
        assert "framing" in err or "no known state" in err, err
    else:
        assert reaches(BM, "110100100", "101100100", json.loads(stdout)["actions"])


def test_a_run_file_that_is_not_even_text_is_refused(world, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(world / "run", run)
    (run / "config.json").write_bytes(b"\x80\x04\x95 a pickle, not JSON")
    code, _, err = _run(capsys, "evaluate", "--run", run, "--data", world / "data", "--queries", "5")
    assert code == 2 and "config.json" in err and len(message_lines(err)) == 1, err
