"""The batched forward kinematics against Drake's own, and the tests built on it."""
import numpy as np
import pytest
from pydrake.math import RigidTransform

from tamp.execute import planning_scene
from tamp.kinematics import body_poses, chain_of
from tamp.scene import CARRY_TILT_MAX_DEG


def _scene():
    return planning_scene("shelf_arrangement")


def test_the_chain_places_every_body_where_drake_does():
    scene = _scene()
    bodies = [scene.arm_plant.GetBodyByName(b.name()) for b in scene.colliding] + [scene.arm_hand]
    chain = chain_of(scene.arm_plant, scene.arm_context, bodies)
    rng = np.random.default_rng(4)
    qs = rng.uniform(scene.lower, scene.upper, (40, 7))
    X = body_poses(chain, qs)
    assert X.shape == (40, len(bodies), 4, 4)
    for q, X_q in zip(qs, X):
        scene.arm_plant.SetPositions(scene.arm_context, q)
        for body, X_b in zip(bodies, X_q):
            X_drake = scene.arm_plant.EvalBodyPoseInWorld(scene.arm_context, body).GetAsMatrix4()
            assert np.abs(X_drake - X_b).max() < 1e-12
    assert np.array_equal(body_poses(chain, qs, [2, 5]), X[:, [2, 5]])
    assert np.array_equal(body_poses(chain, qs, -1), X[:, -1])


def test_a_plant_that_is_not_one_revolute_chain_is_refused():
    scene = _scene()             # the planning plant: the arm and the objects' free bodies
    with pytest.raises(ValueError):
        chain_of(scene.plant, scene.plant.CreateDefaultContext(), [scene.hand])


def test_batched_tcp_positions_and_tilts_match_the_single_ones():
    scene = _scene()
    rng = np.random.default_rng(5)
    qs = rng.uniform(scene.lower, scene.upper, (30, 7))
    assert np.abs(scene.tcp_positions(qs) - [scene.tcp_pose(q).translation() for q in qs]).max() < 1e-12
    R_WH = scene.tcp_pose(scene.home).rotation()
    scene.set_objects([], held=(0, RigidTransform(R_WH.inverse(), [0.0, 0.0, 0.15])))
    try:
        assert np.abs(scene._tilts(qs) - [scene._tilt(q) for q in qs]).max() < 1e-9
    finally:
        scene.set_objects([])


def test_the_tilt_test_along_a_path_agrees_with_fine_sampling():
    """Random moves from random configurations: where 400 samples along a move put its largest lean clearly
    inside or outside the limit, the test along it says the same."""
    scene = _scene()
    R_WH = scene.tcp_pose(scene.home).rotation()
    scene.set_objects([], held=(0, RigidTransform(R_WH.inverse(), [0.0, 0.0, 0.15])))
    rng = np.random.default_rng(6)
    limit, checked = np.radians(CARRY_TILT_MAX_DEG), {True: 0, False: 0}
    try:
        for _ in range(150):
            q0 = scene.home + rng.normal(0.0, 0.2, 7)
            path = [q0, q0 + rng.normal(0.0, 0.3, 7), q0 + rng.normal(0.0, 0.5, 7)]
            fine = [a + (b - a) * t for a, b in zip(path[:-1], path[1:]) for t in np.linspace(0, 1, 200)]
            worst = float(np.max(scene._tilts(np.array(fine))))
            if abs(worst - limit) < np.radians(1.0):
                continue
            assert scene._upright_along(path) == (worst <= limit)
            checked[worst <= limit] += 1
        assert checked[True] >= 10 and checked[False] >= 10
    finally:
        scene.set_objects([])
