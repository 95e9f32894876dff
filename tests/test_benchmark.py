"""`cli.py benchmark`: the table for one family, best values in bold, parallel jobs."""
import csv
import json

import pytest

from conftest import run_cli
from learning.benchmark import best_marks, tables


def test_best_marks_and_tables():
    rows = [{"model": "raw", "nodes": 20, "h_c": 0.5, "c_c": 0.4, "s_c": 0.1, "edges": 10, "c_e": 0.5, "pct_all": 0.0,
             "pct_any": 1.0},
            {"model": "ce-siamese", "nodes": 13, "h_c": 0.9, "c_c": 0.95, "s_c": 0.6, "edges": 30, "c_e": 1.0,
             "pct_all": 90.0, "pct_any": 99.0}]
    best = best_marks(rows, n_states=12, n_transitions=24)
    assert best["nodes"] == 13 and best["edges"] == 30 and best["pct_any"] == 99.0
    md, text = tables(rows, "box_stacking")
    lines = md.splitlines()
    assert lines[0].startswith("| model | \\|V\\|") and lines[2].startswith("| - |")
    assert "**99.0**" in lines[3] and "**13**" in lines[3] and "**1.00**" in lines[3]
    parsed = list(csv.DictReader(text.splitlines()))
    assert [r["model"] for r in parsed] == ["-", "ce-siamese"] and float(parsed[1]["pct_any"]) == 99.0


def test_benchmark_cli_end_to_end(tmp_path):
    out = tmp_path / "family"
    r = run_cli("benchmark", "--task", "box_stacking", "--views", "front", "--pairs", 40, "--holdout", 10,
                "--models", "raw,pca", "--queries", 20, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert [row["model"] for row in result["rows"]] == ["raw", "pca"]
    assert (out / "table.md").exists() and (out / "table.csv").exists() and (out / "data" / "holdout").exists()
    # A run the benchmark made plans: from a training image to itself (no action needed) where the run has a
    # node; on this tiny dataset a run may have none, and then the planner refuses the image for that reason,
    # and raw pixels or PCA may read the image about as near two nodes: a refusal that plan.json explains.
    import numpy as np
    for model in ("raw", "pca"):
        run = out / "runs" / model
        enc = np.load(run / "encodings.npz", allow_pickle=False)
        labels = np.load(run / "roadmap.npz", allow_pickle=False)["labels"]
        member = int(np.flatnonzero(labels >= 0)[0]) if (labels >= 0).any() else 0
        image = out / "data" / "train" / str(enc["images"][member])
        r = run_cli("plan", "--start", image, "--goal", image, "--run", run, "--no-sim", "--out", tmp_path / model)
        if (labels >= 0).any() and "two states" in r.stderr:
            doc = json.loads((tmp_path / model / "plan.json").read_text())
            assert r.returncode == 2 and doc["verdict"] == "refused", r.stderr
            from core.defaults import MIN_READING_MARGIN
            assert doc["confidence"]["observations"]["start"]["margin"] < MIN_READING_MARGIN
        elif (labels >= 0).any():
            assert r.returncode == 0 and (tmp_path / model / "plan.json").exists(), r.stderr
        else:
            assert r.returncode == 2 and "no known state" in r.stderr, r.stderr
    r = run_cli("benchmark", "--task", "box_stacking", "--views", "front", "--models", "pca,vit", "--out", out)
    assert r.returncode == 2 and "unknown model 'vit'" in r.stderr


def test_a_baseline_runs_beside_this_code_in_alternating_order_and_its_row_is_read_back():
    """Paired runs: every repeat of a task runs both codes, the first alternating; a printed row is found by task."""
    from benchmarks.baseline import alternating, table_row
    order = list(alternating(["a", "b"], 2))
    assert order == [("a", 0, "now"), ("a", 0, "before"), ("a", 1, "before"), ("a", 1, "now"),
                     ("b", 0, "before"), ("b", 0, "now"), ("b", 1, "now"), ("b", 1, "before")]
    text = "| task | x |\n|---|---|\n| box_stacking | 4.23 |\n  FAILED box_stacking ...\n| shelf | 3.1 % |\n"
    assert table_row(text, "shelf") == ["shelf", "3.1 %"] and table_row(text, "box_stacking")[1] == "4.23"
    with pytest.raises(ValueError):
        table_row(text, "box_manipulation")


def test_two_physics_settings_simulate_the_same_actions_in_one_process():
    """`simulation.py --versus`: the layout's physics and the settings given, both on every action, with the ratio."""
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    script = [sys.executable, str(root / "benchmarks/simulation.py"), "--tasks", "box_manipulation"]
    r = subprocess.run(script + ["--transitions", "2", "--chain", "2", "--seed", "3", "--versus", "--time-step",
                                 "0.005"], capture_output=True, text=True, cwd=root, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [line.split(" | ") for line in r.stdout.splitlines() if line.startswith("| box_manipulation")]
    assert [row[1] for row in rows] == ["10 ms, lagged, 5 MPa (layout)", "5 ms, lagged, 5 MPa"], r.stdout
    assert all(row[2] == "2" and row[3] == "100.0 %" for row in rows), r.stdout
    assert float(r.stdout.split("layout's, the same actions: box_manipulation ")[1].split(" ")[0]) > 0, r.stdout
    r = subprocess.run(script + ["--versus"], capture_output=True, text=True, cwd=root, timeout=60)
    assert r.returncode == 2 and "--versus compares" in r.stderr
