"""Encoders: every model trains, learns, saves and loads; data handling; bad input."""
import json
import shutil

import numpy as np
import pytest

from conftest import message_lines, run_cli
from learning.collect import CollectConfig, collect
from learning.config import MODELS, TrainConfig
from learning.dataset import BadDataset, load_images, load_pairs, training_tuples
from core.artefacts import BadArtefact
from learning.run import BadRun, load_run
from learning.models.encode import encode
from learning.models.make import make_model
from learning.train import fit, pick_device, sees_augmented_tuples, train_run

SIZE = 32     # tiny images keep CI fast; the code path is the one 64/256 px take


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("learn") / "bs"
    collect(CollectConfig(task="box_stacking", views=("front",), pairs=40, holdout=0, seed=3, size=64), out,
            workers=1, progress=False)
    return out


def _cfg(model, **kw):
    return TrainConfig(model=model, image_size=SIZE, epochs=kw.pop("epochs", 1), batch_size=16, **kw)


@pytest.mark.parametrize("model", MODELS)
def test_every_model_trains_and_round_trips(data, tmp_path, model):
    run = tmp_path / model
    summary = train_run(str(data), _cfg(model), str(run), progress=False)
    assert summary["model"] == model
    for name in ("config.json", "weights.safetensors", "meta.json", "curves.csv", "curves.png", "encodings.npz",
                 "roadmap.json", "roadmap.npz", "nodes.json", "appearance.npz"):
        assert (run / name).exists(), name
    config = json.loads((run / "config.json").read_text())
    assert config["hyperparameters"]["latent_dim"] == 12 and config["versions"]["torch"]
    saved = np.load(run / "encodings.npz", allow_pickle=False)
    assert saved["z"].shape == (41, 12) and saved["pairs"].shape == (40, 3)
    from learning.roadmap import Roadmap
    roadmap = Roadmap.load(run)
    assert roadmap.labels.shape == (41,) and summary["roadmap"]["nodes"] == roadmap.n_nodes
    nodes = json.loads((run / "nodes.json").read_text())["nodes"]
    assert len(nodes) == roadmap.n_nodes and all((run / n["image"]).exists() for n in nodes)
    loaded, _ = load_run(run)
    images = load_images(load_pairs(data / "train"), SIZE)
    assert np.array_equal(encode(loaded, images), saved["z"])        # save/load: identical encodings
    # Planning reads the exported encoder through OpenCV (no torch): the same encodings, to float rounding.
    from learning.run import load_planning_run
    planning = load_planning_run(run)
    assert (run / "encoder.onnx").exists() == (loaded.net is not None)
    assert np.allclose(encode(planning.model, images), saved["z"], atol=1e-4)
    assert planning.appearance_reach is not None and planning.colour_reach is not None


@pytest.mark.parametrize("model", ["ae", "beta-vae", "pc-ae", "pc-vae", "pc-siamese", "ce-siamese"])
def test_loss_goes_down(data, model):
    pairs = load_pairs(data / "train")
    images = load_images(pairs, SIZE)
    tuples = training_tuples(pairs.pairs, len(images))
    # fixed loss weights from the start (no ramps) so that the loss is one function throughout
    cfg = _cfg(model, epochs=6, warmup=0.0, d_m=2.0 if model != "ce-siamese" else None).resolved("box_stacking")
    curves = fit(make_model(cfg), images, tuples, cfg, pick_device("cpu"), progress=False)
    assert curves[-1]["loss"] < curves[0]["loss"]


def test_reversal_and_augmentation_counts():
    pairs = np.array([[0, 1, 0], [1, 1, 1], [1, 2, 0], [2, 3, 1], [3, 3, 1]])
    plain = training_tuples(pairs, 4, augment=0)
    assert len(plain) == 5 + 2                                      # each action pair reversed once
    assert {tuple(r) for r in plain[5:, :3]} == {(1, 0, 0), (2, 1, 0)}
    for n in (1, 3):
        t = training_tuples(pairs, 4, augment=n, seed=1)
        aug = t[t[:, 3] == 1]
        assert len(aug) == 3 * n                                    # n per similar pair
        assert (aug[:, 2] == 0).all()                               # dissimilar
        assert sorted(aug[:, 0].tolist()) == sorted([1, 2, 3] * n)  # o_i of each similar pair
        assert ((aug[:, 1] >= 0) & (aug[:, 1] < 4)).all()


def test_only_the_action_pair_models_see_augmented_tuples():
    pairs = np.array([[0, 1, 0], [1, 1, 1], [1, 2, 0], [2, 3, 1], [3, 3, 1]])
    for model in ("raw", "pca", "ce-siamese", "ae", "beta-vae", "pc-siamese", "pc-ae", "pc-vae"):
        assert not sees_augmented_tuples(TrainConfig(model=model, augment=0).resolved("box_stacking"), pairs, 4)
        sees = sees_augmented_tuples(TrainConfig(model=model, augment=1).resolved("box_stacking"), pairs, 4)
        assert sees == model.startswith("pc-"), model


def test_same_seed_same_model_and_states_never_read(data, tmp_path):
    a = train_run(str(data), _cfg("pc-siamese", epochs=2), str(tmp_path / "a"), progress=False)
    scrambled = tmp_path / "scrambled"
    shutil.copytree(data, scrambled)
    lines = [json.loads(l) for l in (scrambled / "train" / "pairs.jsonl").read_text().splitlines()]
    for t in lines:
        t["state_i"] = t["state_j"] = "garbage"
    (scrambled / "train" / "pairs.jsonl").write_text("".join(json.dumps(t) + "\n" for t in lines))
    from core.artefacts import write_manifest
    write_manifest(scrambled, "dataset")        # as if collected so: only the labels differ
    b = train_run(str(scrambled), _cfg("pc-siamese", epochs=2), str(tmp_path / "b"), progress=False)
    za = np.load(tmp_path / "a" / "encodings.npz")["z"]
    zb = np.load(tmp_path / "b" / "encodings.npz")["z"]
    assert a["final_loss"] == b["final_loss"] and np.array_equal(za, zb)


def test_pc_models_measure_d_m_from_the_plain_model(data, tmp_path):
    train_run(str(data), _cfg("pc-ae", epochs=10), str(tmp_path / "r"), progress=False)
    config = json.loads((tmp_path / "r" / "config.json").read_text())
    d_m = config["model_state"]["d_m"]
    assert d_m is not None and d_m > 0
    rows = (tmp_path / "r" / "curves.csv").read_text().splitlines()
    assert "pc" in rows[0]                                          # the PC loss did train


def _train(*args):
    return run_cli("train", "--image-size", SIZE, "--epochs", 1, *args)


def test_train_bad_input_one_line_exit_2(data, tmp_path):
    cases = [
        (["--data", tmp_path / "missing", "--model", "pca"], "does not exist"),
        (["--data", tmp_path, "--model", "pca"], "is not a dataset"),
        (["--data", data, "--model", "resnet9000"], "unknown model"),
        (["--data", data, "--model", "pca", "--epochs", "0"], "--epochs"),
    ]
    empty = tmp_path / "empty"
    shutil.copytree(data / "train", empty)
    (empty / "pairs.jsonl").write_text("")
    cases.append((["--data", empty, "--model", "pca"], "is empty"))
    mixed = tmp_path / "mixed"
    shutil.copytree(data / "train", mixed)
    import cv2
    cv2.imwrite(str(mixed / "images" / "000005.png"), np.zeros((40, 50, 3), np.uint8))
    cases.append((["--data", mixed, "--model", "pca"], "incomplete"))     # a split copied out has no manifest
    cases.append((["--data", mixed, "--model", "pca", "--allow-incomplete"], "mixed sizes"))
    edited = tmp_path / "edited"
    shutil.copytree(data, edited)
    cv2.imwrite(str(edited / "train" / "images" / "000005.png"), np.zeros((SIZE, SIZE, 3), np.uint8))
    cases.append((["--data", edited, "--model", "pca"], "000005.png does not match its SHA-256"))
    gone = tmp_path / "gone"
    shutil.copytree(data, gone)
    (gone / "train" / "images" / "000007.png").unlink()
    cases.append((["--data", gone / "train", "--model", "pca"], "000007.png is missing"))
    for args, words in cases:
        out = tmp_path / "run"
        r = _train(*args, "--out", out)
        assert r.returncode == 2, (args, r.stderr)
        assert words in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
        assert len(message_lines(r.stderr)) == 1, r.stderr
        assert not out.exists() and not list(tmp_path.glob(".run.partial*"))


def test_existing_run_needs_force_and_tampering_is_caught(data, tmp_path):
    out = tmp_path / "run"
    assert _train("--data", data, "--model", "pca", "--out", out).returncode == 0
    r = _train("--data", data, "--model", "pca", "--out", out)
    assert r.returncode == 2 and "--force" in r.stderr
    assert _train("--data", data, "--model", "pca", "--out", out, "--force").returncode == 0
    weights = out / "weights.safetensors"
    blob = bytearray(weights.read_bytes())
    blob[-1] ^= 0xFF
    weights.write_bytes(bytes(blob))
    with pytest.raises(BadArtefact, match="SHA-256"):
        load_run(out)
    (out / "config.json").write_text(json.dumps({"model": "pca"}))
    with pytest.raises(BadRun, match="not a run folder of ours"):
        load_run(out)
    with pytest.raises(BadRun, match="not a run folder of ours"):
        load_run(data)


def test_loader_never_parses_states(data):
    pairs = load_pairs(data / "train")
    assert pairs.pairs.shape[1] == 3 and not hasattr(pairs, "states")
    with pytest.raises(BadDataset):
        load_pairs(data)          # the dataset root is not a split


def test_a_run_interrupted_mid_write_does_not_exist(data, tmp_path, monkeypatch):
    import learning.nodes
    out = tmp_path / "run"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(learning.nodes, "write_appearance", interrupted)     # the last file of the run
    with pytest.raises(KeyboardInterrupt):
        train_run(str(data), _cfg("pca"), str(out), progress=False)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_a_run_missing_a_file_is_refused_by_name(data, tmp_path):
    out = tmp_path / "run"
    train_run(str(data), _cfg("pca"), str(out), progress=False)
    from learning.run import load_planning_run
    assert load_planning_run(out).roadmap.n_nodes == len(json.loads((out / "nodes.json").read_text())["nodes"])
    (out / "nodes.json").unlink()
    with pytest.raises(BadRun, match="incomplete.*nodes.json"):
        load_run(out)


def test_roadmap_settings_are_train_flags_and_a_choice_is_made_on_val(tmp_path):
    import subprocess
    import sys
    from conftest import ROOT
    data = tmp_path / "d"
    collect(CollectConfig(task="box_stacking", views=("front",), pairs=40, val=12, holdout=0, seed=4, size=64), data,
            workers=1, progress=False)
    runs = []
    for k, flags in enumerate((["--min-edge-support", "2", "--radius-scale", "3"], ["--deterministic-actions", "off"])):
        run = tmp_path / f"r{k}"
        r = _train("--data", data, "--model", "pca", "--out", run, *flags)
        assert r.returncode == 0, r.stderr
        runs.append(run)
    h0 = json.loads((runs[0] / "config.json").read_text())["hyperparameters"]
    h1 = json.loads((runs[1] / "config.json").read_text())["hyperparameters"]
    assert (h0["min_edge_support"], h0["radius_scale"], h1["deterministic_actions"]) == (2, 3.0, False)
    out = tmp_path / "chosen"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "choose_on_val.py"), "--data", str(data), "--runs",
                        *map(str, runs), "--out", str(out), "--queries", "20"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (out / "config.json").exists() and "val % any" in (tmp_path / "chosen.choice.md").read_text()


def test_train_never_deletes_what_it_did_not_make(data, tmp_path):
    mine = tmp_path / "my_folder"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    afile = tmp_path / "notes.txt"
    afile.write_text("keep me")
    before = sorted(p.name for p in (data / "train").iterdir())
    for out, words in ((mine, "not a folder this tool wrote"), (afile, "is a file"), (data, "overlap"),
                       (data / "train" / "run", "overlap")):
        r = _train("--data", data, "--model", "pca", "--out", out, "--force")
        assert r.returncode == 2 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, (out, r.stderr)
    assert (mine / "thesis.tex").read_text() == "years of work" and afile.read_text() == "keep me"
    assert sorted(p.name for p in (data / "train").iterdir()) == before


@pytest.mark.parametrize("flags,words", [
    (["--lr", "-1"], "learning rate"), (["--lr", "nan"], "learning rate"), (["--image-size", "7"], "from 16 to 1024"), (["--image-size", "100000"], "from 16 to 1024"),
    (["--tau", "0"], "temperature"), (["--min-cluster-size", "0"], "cluster size"),
    (["--warmup", "2"], "warm-up"), (["--radius-scale", "0"], "--radius-scale"),
])
def test_unusable_training_settings_are_refused_before_any_work(data, tmp_path, flags, words):
    out = tmp_path / "run"
    r = _train("--data", data, "--model", "pc-siamese", "--out", out, *flags)
    assert r.returncode == 2 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists()


def test_an_interrupted_dataset_is_refused_unless_asked(data, tmp_path):
    partial = tmp_path / "partial"
    shutil.copytree(data, partial)
    meta = json.loads((partial / "train" / "meta.json").read_text())
    meta["complete"] = False
    (partial / "train" / "meta.json").write_text(json.dumps(meta))
    (partial / "manifest.json").unlink()            # collect writes it last: a stopped collection has none
    r = _train("--data", partial, "--model", "pca", "--out", tmp_path / "r")
    assert r.returncode == 2 and "incomplete" in r.stderr and not (tmp_path / "r").exists()
    r = _train("--data", partial, "--model", "pca", "--out", tmp_path / "r", "--allow-incomplete")
    assert r.returncode == 0, r.stderr


def test_every_file_of_a_run_is_checked_against_its_manifest(data, tmp_path):
    out = tmp_path / "run"
    train_run(str(data), _cfg("pca"), str(out), progress=False)
    manifest = json.loads((out / "manifest.json").read_text())["files"]
    assert {"config.json", "weights.safetensors", "roadmap.npz", "nodes.json", "appearance.npz"} <= set(manifest)
    load_run(out)
    arrays = dict(np.load(out / "roadmap.npz"))
    arrays["radius"] = arrays["radius"] * 100 + 1e3      # an edited roadmap would accept any image
    arrays["labels"] = np.zeros_like(arrays["labels"])
    np.savez(out / "roadmap.npz", **arrays)
    with pytest.raises(BadArtefact, match="roadmap.npz does not match its SHA-256"):
        load_run(out)
    (out / "manifest.json").unlink()
    with pytest.raises(BadArtefact, match="manifest"):
        load_run(out)
