"""The occupancy head: learnt from record labels alone, exported for planning without torch."""
import numpy as np
import pytest

from learning import record_labels
from learning.dataset import load_images, load_pairs
from learning.metrics import load_states
from learning.occupancy import OccupancyHead, OnnxOccupancy, read_cells


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from conftest import run_cli
    data = tmp_path_factory.mktemp("occupancy") / "bs"
    r = run_cli("collect", "--task", "box_stacking", "--views", "front", "--pairs", 120, "--holdout", 10,
                "--seed", 4, "--out", data)
    assert r.returncode == 0, r.stderr
    return data


def test_the_head_reads_the_cells_it_learnt_from_the_records_and_onnx_agrees(tiny, tmp_path):
    pairs = load_pairs(tiny / "train")
    labels = record_labels.cell_labels(pairs.pairs, pairs.actions, len(pairs.paths), 9)
    images = load_images(pairs, 64)
    head = OccupancyHead(9, image_size=64, epochs=30, seed=1).fit(images, labels, progress=False)
    truth = load_states(tiny / "train")          # the true states score the head; it never saw them
    cells, sure = read_cells(head, list(load_images(pairs, 256)))
    right = np.mean([c == truth[p] for c, p in zip(cells, pairs.paths)])
    assert right >= 0.9, right
    assert ((0.0 <= sure) & (sure <= 1.0)).all()
    head.save(tmp_path)
    onnx = OnnxOccupancy(tmp_path / "occupancy.onnx", 64)
    assert np.allclose(onnx.predict_proba(images[:16]), head.predict_proba(images[:16]), atol=1e-5)
