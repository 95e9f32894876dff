"""What the robot's records say about each image's cells, the NT-Xent that listens to them, and camera jitter."""
import numpy as np
import pytest
import torch

from learning.record_labels import UNKNOWN, cell_labels, state_keys, summary


def _chain(states, actions):
    """Images 0..n along a chain; action k between images k and k+1 (None: a similar pair)."""
    pairs = np.array([(k, k + 1, 0 if a else 1) for k, a in enumerate(actions)])
    acts = np.array([a if a else (-1, -1) for a in actions])
    truth = np.array([[int(c) for c in s] for s in states])
    return pairs, acts, truth


def test_a_chain_of_records_settles_every_touched_cell_correctly():
    from scenes.rules import get_task
    rules = get_task("box_stacking")
    rng = np.random.default_rng(3)
    state = rules.states()[0]
    states, actions = [state], []
    for _ in range(300):
        if rng.uniform() < 0.5:
            legal = rules.legal_actions(state)
            a = legal[int(rng.integers(len(legal)))]
            state = rules.apply(state, a)
            actions.append((a.pick, a.place))
        else:
            actions.append(None)
        states.append(state)
    pairs, acts, truth = _chain(states, actions)
    labels = cell_labels(pairs, acts, len(states), rules.n_cells)
    known = labels != UNKNOWN
    assert known.mean() > 0.95
    assert (labels[known] == truth[known]).all()
    keys = state_keys(labels)
    assert summary(labels)["states_seen"] == len({tuple(t) for t, k in zip(truth, keys) if k >= 0})


def test_records_name_cells_not_states_and_a_contradiction_leaves_them_unknown():
    # 3 cells: images 0 -(pick 0, place 1)-> 1 -similar- 2; cell 2 is never touched
    pairs, acts, _ = _chain(["100", "010", "010"], [(0, 1), None])
    labels = cell_labels(pairs, acts, 3, 3)
    assert labels.tolist() == [[1, 0, -1], [0, 1, -1], [0, 1, -1]]
    assert state_keys(labels).tolist() == [-1, -1, -1]
    # a record that does not fit (a "pick 0" from image 2, where cell 0 was emptied): images 1 and 2 cannot
    # both be right about cell 0, so it is unknown in both; what no record contradicts stays
    pairs2 = np.vstack([pairs, [2, 3, 0]])
    acts2 = np.vstack([acts, [0, 2]])
    labels2 = cell_labels(pairs2, acts2, 4, 3)
    assert labels2[1, 0] == UNKNOWN and labels2[2, 0] == UNKNOWN
    assert labels2[0, 0] == 1 and labels2[3, 0] == 0
    assert labels2[0, 1] == 0 and labels2[1, 1] == 1


def test_nt_xent_records_treats_same_state_images_as_positives_and_is_plain_without_records():
    from learning.losses import nt_xent, nt_xent_records
    torch.manual_seed(0)
    z_i, z_j = torch.randn(6, 4), torch.randn(6, 4)
    none = torch.full((6, 3), -1)
    assert torch.allclose(nt_xent_records(z_i, z_j, 0.1, none, none), nt_xent(z_i, z_j, 0.1), atol=1e-5)
    # tight pairs; pairs 0 and 1 show one state: encoding them together lowers the record-aware loss and
    # raises the plain one, which takes pair 1 for a negative of pair 0
    z_j = z_i + 0.01 * torch.randn(6, 4)
    labels = torch.tensor([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 1, 1], [1, 1, 0]])
    apart = (z_i.clone(), z_j.clone())
    near_i, near_j = z_i.clone(), z_j.clone()
    near_i[1], near_j[1] = z_i[0] + 0.01, z_j[0] - 0.01
    rec = [nt_xent_records(a, b, 0.1, labels, labels).item() for a, b in (apart, (near_i, near_j))]
    plain = [nt_xent(a, b, 0.1).item() for a, b in (apart, (near_i, near_j))]
    assert rec[1] < rec[0]
    assert plain[1] > plain[0]


def test_camera_jitter_keeps_the_state(renderers):
    """A jittered image stays nearer its own state's render than any other state's, pixel for pixel."""
    from learning.augment import camera_jitter
    from learning.models.encode import model_input, to_tensor
    from scenes.observe import render_seeded
    states = ["111100000", "110100100", "101101000"]
    renders = np.stack([model_input(render_seeded(renderers("box_stacking"), s, "front", 5)[0], 64) for s in states])
    x = to_tensor(renders, "cpu")
    torch.manual_seed(1)
    for _ in range(5):
        y = camera_jitter(x)
        assert y.shape == x.shape and float(y.min()) >= 0.0 and float(y.max()) <= 1.0
        assert not torch.equal(y, x)
        d = torch.cdist(y.flatten(1), x.flatten(1))
        assert (d.argmin(dim=1) == torch.arange(3)).all()


@pytest.mark.parametrize("jitter", [False, True])
def test_ce_siamese_with_jitter_also_learns_the_images_only_action_pairs_hold(jitter):
    from learning.config import TrainConfig
    from learning.dataset import training_tuples
    from learning.models.siamese import SiameseModel
    pairs = np.array([(0, 1, 1), (1, 2, 0), (2, 3, 0), (3, 4, 1)])
    rows = SiameseModel(TrainConfig(model="ce-siamese", jitter=jitter)).select_tuples(training_tuples(pairs, 5))
    assert (rows[:, 2] == 1).all()
    assert set(rows[:, :2].ravel()) == ({0, 1, 2, 3, 4} if jitter else {0, 1, 3, 4})


def test_the_collapse_guard_flags_a_roadmap_that_merges_states_the_records_tell_apart():
    """Two blobs of encodings, the records split one in half: density finds two nodes, the records three."""
    from learning.roadmap import Roadmap, collapsed
    rng = np.random.default_rng(0)
    z = np.concatenate([rng.normal(0, 0.05, (40, 2)), rng.normal(3, 0.05, (40, 2))])
    keys = np.where(np.arange(80) >= 40, 12, np.where(z[:, 0] < 0, 5, 9))
    pairs = np.array([(k, k + 1, 1) for k in range(0, 38, 2)] + [(k, k + 1, 1) for k in range(40, 78, 2)]
                     + [(0, 40, 0)])
    actions = np.array([(-1, -1)] * 38 + [(0, 1)])
    density = Roadmap.fit(z, pairs, actions, 5, "l2", selection="eom")
    records = Roadmap.fit(z, pairs, actions, 5, "l2", selection="records", record_keys=keys)
    assert records.n_nodes == 3 and density.n_nodes == 2
    assert collapsed(density.n_nodes, 3) and not collapsed(records.n_nodes, 3)
    assert not collapsed(1, None)              # no records: nothing to compare with
