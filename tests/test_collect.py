"""Dataset collection: layout, invariants, worker-count determinism, resume, bad input."""
import hashlib
import json
import shutil

import pytest

from conftest import run_cli
from core.errors import BadInput
from learning.collect import CollectConfig, collect
from scenes.images import read_png_text
from scenes.rules import Action, get_task

CONFIG = CollectConfig(task="box_stacking", views=("front", "left", "right"), different_views=True,
                       pairs=24, holdout=6, seed=7, size=64)


def _digest(folder):
    h = hashlib.sha256()
    for split in ("train", "holdout"):
        h.update((folder / split / "pairs.jsonl").read_bytes())
        for png in sorted((folder / split / "images").glob("*.png")):
            h.update(png.name.encode() + png.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "bs"
    collect(CONFIG, out, workers=1, progress=False)
    return out


def test_layout_and_invariants(dataset):
    rules = get_task("box_stacking")
    for split, n in (("train", 24), ("holdout", 6)):
        meta = json.loads((dataset / split / "meta.json").read_text())
        assert meta["complete"] and meta["counts"]["tuples"] == n and meta["task"] == "box_stacking"
        assert meta["image_size"] == [64, 64] and "blur" in meta["factors_of_variation"]
        lines = [json.loads(l) for l in (dataset / split / "pairs.jsonl").read_text().splitlines()]
        assert len(lines) == n
        assert meta["counts"]["action_pairs"] == sum(t["s"] == 0 for t in lines)
        for t in lines:
            assert (dataset / split / t["i"]).exists() and (dataset / split / t["j"]).exists()
            assert t["view_i"] != t["view_j"]                      # --different-views
            if t["s"] == 1:
                assert t["state_i"] == t["state_j"] and t["action"] is None
            else:
                a = Action(**t["action"])
                assert rules.is_legal(t["state_i"], a) and rules.apply(t["state_i"], a) == t["state_j"]
            chunk = read_png_text(dataset / split / t["j"])
            assert chunk["state"] == t["state_j"] and chunk["view"] == t["view_j"]
    lines = [json.loads(l) for l in (dataset / "train" / "pairs.jsonl").read_text().splitlines()]
    assert {t["s"] for t in lines} == {0, 1}


def test_same_dataset_whatever_the_workers(dataset, tmp_path):
    out = tmp_path / "two"
    summary = collect(CONFIG, out, workers=2, progress=False)
    assert summary["splits"]["train"]["images_rendered"] == 25
    assert _digest(out) == _digest(dataset)


def test_resume_after_a_kill_loses_and_duplicates_nothing(dataset, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(dataset, out)
    pairs = out / "train" / "pairs.jsonl"
    lines = pairs.read_text().splitlines(keepends=True)
    pairs.write_text("".join(lines[:10]) + lines[10][:17])            # killed mid-line
    for k in range(12, 25):
        (out / "train" / "images" / f"{k:06d}.png").unlink()
    shutil.rmtree(out / "holdout")
    meta = json.loads((out / "train" / "meta.json").read_text())
    meta["complete"] = False
    (out / "train" / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(BadInput, match="already holds a dataset"):
        collect(CONFIG, out, workers=1, progress=False)
    summary = collect(CONFIG, out, workers=1, resume=True, progress=False)
    assert summary["splits"]["train"]["images_rendered"] == 13
    assert _digest(out) == _digest(dataset)


def test_resume_refuses_a_different_dataset(dataset, tmp_path):
    out = tmp_path / "other"
    shutil.copytree(dataset, out)
    other = CollectConfig(**{**CONFIG.__dict__, "seed": 8})
    with pytest.raises(BadInput, match="different dataset"):
        collect(other, out, workers=1, resume=True, progress=False)


@pytest.mark.parametrize("args,words", [
    (["--task", "box_juggling", "--views", "front"], "unknown task"),
    (["--task", "box_stacking", "--views", "top"], "unknown view"),
    (["--task", "box_stacking", "--views", "front", "--different-views"], "at least two"),
    (["--task", "box_manipulation", "--views", "top", "--distractors", "2"], "shelf_arrangement only"),
    (["--task", "box_stacking", "--views", "front", "--workers", "0"], "--workers"),
])
def test_collect_bad_input_one_line_exit_2(tmp_path, args, words):
    out = tmp_path / "never"
    r = run_cli("collect", *args, "--pairs", "3", "--holdout", "0", "--out", out)
    assert r.returncode == 2
    assert words in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()                                          # nothing half-written


def test_collect_refuses_existing_dataset_and_unwritable_paths(dataset, tmp_path):
    r = run_cli("collect", "--task", "box_stacking", "--views", "front", "--pairs", "3", "--out", dataset)
    assert r.returncode == 2 and "already holds a dataset" in r.stderr
    r = run_cli("collect", "--task", "box_stacking", "--views", "front", "--pairs", "3",
                "--out", "/proc/visual-tamp-cannot-write-here")
    assert r.returncode == 2 and "cannot write" in r.stderr and "Traceback" not in r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = run_cli("collect", "--task", "box_stacking", "--views", "front", "--pairs", "3", "--out", blocker)
    assert r.returncode == 2 and "not a dataset folder" in r.stderr and blocker.read_text() == "x"


@pytest.mark.parametrize("state,words", [("11010010", "characters"), ("110100010", "floats"),
                                         ("111100100", "exactly 4")])
def test_render_bad_state_one_line_exit_2(tmp_path, state, words):
    out = tmp_path / "x.png"
    r = run_cli("render", "--task", "box_stacking", "--state", state, "--out", out)
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_render_bad_view_and_task(tmp_path):
    r = run_cli("render", "--task", "box_stacking", "--state", "110100100", "--view", "top", "--out", tmp_path / "x.png")
    assert r.returncode == 2 and "unknown view" in r.stderr
    r = run_cli("render", "--task", "towers", "--state", "110100100", "--out", tmp_path / "x.png")
    assert r.returncode == 2 and "unknown task" in r.stderr


def test_two_collects_never_write_one_folder(tmp_path):
    from learning.collect import _lock
    out = tmp_path / "busy"
    out.mkdir()
    held = _lock(out)
    try:
        with pytest.raises(BadInput, match="another collect"):
            collect(CONFIG, out, workers=1, progress=False)
    finally:
        held.close()
    assert not (out / "train").exists()


def test_a_validation_split_is_its_own_episode_and_leaves_the_others_alone(dataset, tmp_path):
    from dataclasses import replace
    out = tmp_path / "with_val"
    collect(replace(CONFIG, val=5), out, workers=1, progress=False)
    meta = json.loads((out / "val" / "meta.json").read_text())
    assert meta["complete"] and meta["counts"]["tuples"] == 5 and meta["split"] == "val"
    assert _digest(out) == _digest(dataset)                   # train and holdout: byte for byte the same
    val_images = {png.read_bytes() for png in (out / "val" / "images").glob("*.png")}
    hold_images = {png.read_bytes() for png in (out / "holdout" / "images").glob("*.png")}
    assert not val_images & hold_images


def test_resume_rerenders_a_deleted_or_truncated_image(dataset, tmp_path):
    out = tmp_path / "damaged"
    shutil.copytree(dataset, out)
    images = out / "train" / "images"
    (images / "000005.png").unlink()
    (images / "000007.png").write_bytes((images / "000007.png").read_bytes()[:200])
    summary = collect(CONFIG, out, workers=1, resume=True, progress=False)
    assert summary["splits"]["train"]["images_rendered"] == 2
    assert _digest(out) == _digest(dataset)          # byte for byte the dataset it was


def test_ctrl_c_with_two_workers_stops_in_one_line(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    from conftest import ROOT
    out = tmp_path / "c"
    proc = subprocess.Popen([sys.executable, str(ROOT / "cli.py"), "collect", "--task", "box_stacking", "--views",
                             "front", "--pairs", "2000", "--size", "64", "--workers", "2", "--out", str(out)],
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)},
                            # as from a terminal: a suite started in the background (`cmd &`) has SIGINT ignored,
                            # and a child inherits that, so Python would never see the Ctrl-C
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "train" / "images").glob("*.png"))) < 20:
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-500:]
    assert "Traceback" not in err and err.count("interrupted") == 1 and "Error" not in err, err[-500:]
