"""The motion library: seeds and paths found before are starting points, never answers."""
import numpy as np
import pytest

from scenes.robots import ROBOTS
from scenes.rules import TASKS, get_task
from tamp.experience import MotionLibrary, fingerprint, library_path, load_library, save_library
from tamp.lower import lower_action
from tamp.motion import plan_path
from tamp.scene import PlanningScene, poses_for_state


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("robot", list(ROBOTS))
def test_the_committed_libraries_were_built_from_todays_worlds(task, robot):
    """A stale library is only slower, so nothing else would notice: rebuild with scripts/build_motion_library.py."""
    path = library_path(task, robot)
    assert path.exists(), f"{path.name} missing"
    with np.load(path, allow_pickle=False) as data:
        assert str(data["fingerprint"]) == fingerprint(task, ROBOTS[robot]), \
            f"{path.name} was built for another world: .venv/bin/python scripts/build_motion_library.py --shuffled 640"
    library = load_library(task, ROBOTS[robot])
    assert library.seeds, "an up-to-date library with no seeds"


def test_the_fingerprint_follows_what_planning_sees_not_the_physics(monkeypatch):
    """A new physics step or stiffness keeps the library; moving the cells makes it another world."""
    import dataclasses
    from scenes import layout
    robot, base = ROBOTS["panda"], layout.LAYOUTS["box_stacking"]
    before = fingerprint("box_stacking", robot)
    monkeypatch.setitem(layout.LAYOUTS, "box_stacking", dataclasses.replace(
        base, sim_time_step_s=0.002, sim_object_modulus_pa=9e6, sim_contact_approximation="sap"))
    assert fingerprint("box_stacking", robot) == before
    monkeypatch.setitem(layout.LAYOUTS, "box_stacking", dataclasses.replace(base, cells=base.cells + 0.01))
    assert fingerprint("box_stacking", robot) != before


def test_a_library_round_trips_and_one_from_another_world_is_not_used(tmp_path, monkeypatch):
    import tamp.experience as experience
    library = MotionLibrary()
    library.record_seed((1, 4, "front", "grasp", "11110000"), np.arange(7.0))
    library.record_path((1, 4, 6, "front", "transfer"), "11110000", [np.zeros(7), np.ones(7), 2 * np.ones(7)])
    library.record_path((1, 4, 6, "front", "transfer"), "11101000", [np.zeros(7), 3 * np.ones(7), 2 * np.ones(7)])
    monkeypatch.setattr(experience, "LIBRARY_DIR", tmp_path)
    robot = ROBOTS["panda"]
    save_library(library, experience.library_path("shelf_arrangement", "panda"), fingerprint("shelf_arrangement", robot))
    back = load_library("shelf_arrangement", robot)
    assert np.array_equal(back.seed(1, 4, "front", "grasp", "11110000")[0], np.arange(7.0))
    assert back.seed(1, 4, "front", "grasp", "11101000") == []     # a seed serves its own state only
    vias = back.vias(1, 4, 6, "front", "transfer", "11101000")
    assert [v[0, 0] for v in vias] == [3.0, 1.0]          # the same state's path first
    assert back.vias(1, 4, 6, "front", "to_home") == []
    save_library(library, experience.library_path("shelf_arrangement", "panda"), "another world")
    assert load_library("shelf_arrangement", robot).seeds == {}


def test_a_stored_path_is_taken_only_when_it_is_free_in_the_actual_scene():
    scene = PlanningScene("box_manipulation", use_library=False)
    scene.set_objects(poses_for_state("box_manipulation", "110100100"))
    qa, qb = scene.home.copy(), scene.home.copy()
    qa[[0, 1, 3]], qb[[0, 1, 3]] = (-1.0, 1.0, -1.2), (1.0, 1.0, -1.2)     # low over the boxes, either side
    assert scene.free(qa) and scene.free(qb) and not scene.path_free_dense([qa, qb])
    into_the_table = scene.home.copy()
    into_the_table[[1, 3]] = 1.4, -1.0                    # shoulder down, elbow open: the hand in the table
    assert not scene.free(into_the_table)
    refused = plan_path(scene, qa, qb, vias=[np.array([into_the_table])])
    assert refused.path is not None and refused.method == "rrt_connect"
    assert scene.path_free_dense(refused.path)
    taken = plan_path(scene, qa, qb, vias=[np.array([into_the_table]), np.array([scene.home])])
    assert taken.method == "library" and np.array_equal(taken.path[1], scene.home)
    unsearched = plan_path(scene, qa, qb, vias=[np.array([into_the_table])], search=False)
    assert unsearched.path is None and unsearched.method == "failed"          # RRT-Connect was not run
    # where the direct edge is free, it is taken before a stored path, unless the stored path comes first
    near_a, near_b, aside = scene.home.copy(), scene.home.copy(), scene.home.copy()
    near_b[0], aside[[0, 1]] = 0.3, (0.15, -0.2)
    assert plan_path(scene, near_a, near_b, vias=[np.array([aside])]).method == "direct"
    first = plan_path(scene, near_a, near_b, vias=[np.array([aside])], vias_first=True)
    assert first.method == "library" and np.array_equal(first.path[1], aside)


def test_free_moves_try_the_wide_padding_first_without_a_search_then_the_paddings_before():
    """Every body keeps WIDE_PADDING_M where a direct or stored path does, with no RRT-Connect search at it; the
    search runs at the paddings before, the transfer's hand and held object wide first, the fingers' thin one last."""
    from tamp.lower import WIDE_PADDING_M, free_move_paddings
    from tamp.scene import FINGER_PADDING_M, PADDING_M, TRANSFER_PADDING_M
    for move in ("to_pregrasp", "transfer", "to_home"):
        attempts = free_move_paddings(move)
        assert attempts[0] == ((WIDE_PADDING_M,) * 3, False) and all(search for _, search in attempts[1:])
        assert attempts[-1] == ((PADDING_M, PADDING_M, FINGER_PADDING_M), True)
        assert all(arm == PADDING_M for (arm, _, _), _ in attempts[1:])
    assert free_move_paddings("transfer")[1] == ((PADDING_M, TRANSFER_PADDING_M, TRANSFER_PADDING_M), True)
    assert len(free_move_paddings("to_home")) == 3


def test_lowering_with_the_library_takes_its_path_and_checks_it_like_any_other():
    """A shelf transition whose transfer needs more than a direct edge: the stored path is taken, densely free."""
    task = "shelf_arrangement"
    scene = PlanningScene(task)
    rules = get_task(task)
    keyed = {(k[1], k[2], k[4]): [s for s, _ in v] for k, v in scene.library.paths.items()}
    state, action = next((s, a) for s, a in rules.legal_moves() if s in keyed.get((a.pick, a.place, "transfer"), []))
    motion = lower_action(scene, poses_for_state(task, state), action, scene.home)
    assert motion.ok, motion.reason
    transfer = next(s for s in motion.segments if s[0] == "transfer")
    stored = scene.library.vias(motion.object_index, action.pick, action.place, motion.grasp, "transfer", state)
    assert transfer[1] == "library"
    assert any(np.array_equal(np.asarray(transfer[2][1:-1]), via) for via in stored)
    fresh = lower_action(PlanningScene(task, use_library=False), poses_for_state(task, state), action, scene.home)
    assert fresh.ok and next(s for s in fresh.segments if s[0] == "transfer")[1] == "rrt_connect"


def test_a_straight_move_seeds_its_far_end_with_the_stored_configuration_and_still_follows_the_line(monkeypatch):
    """Lowering seeds each straight move's far end with the library's configuration for it (a few mm from the
    answer); from a stored configuration far from it (home) the move still ends on the line, where it should."""
    import tamp.lower as lower
    from tamp.grasps import grasps_for
    task = "shelf_arrangement"
    scene = PlanningScene(task)
    state, action = get_task(task).legal_moves()[0]
    poses = poses_for_state(task, state)
    target = lower.object_in_cell(task, poses, action.pick)
    grasp = grasps_for(task, target.index)[0]
    stored = scene.library.seed(target.index, action.pick, grasp.name, "pregrasp", state)
    assert stored, "the library keeps the pregrasp configuration"
    seeds = []
    solve = lower.solve_ik
    monkeypatch.setattr(lower, "solve_ik", lambda s, X, given, **kw: seeds.append(given[0]) or solve(s, X, given, **kw))
    motion = lower.lower_action(scene, poses, action, scene.home)
    assert motion.ok and motion.grasp == grasp.name
    assert any(np.array_equal(seed, stored[0]) for seed in seeds)
    approach = next(path for name, _, path, _ in motion.segments if name == "approach")
    assert np.max(np.abs(approach[0] - stored[0])) < 0.05          # the answer near the stored one
    # a stored configuration elsewhere (home): the answer must still keep to the line
    monkeypatch.undo()
    grasp_q, X_grasp = approach[-1], scene.tcp_pose(approach[-1])
    X_pregrasp = scene.tcp_pose(approach[0])
    scene.set_objects(poses)
    path, _ = lower._straight(scene, grasp_q, X_grasp, X_pregrasp, near=[scene.home])
    assert path is not None and lower._follows_line(scene, path, X_grasp, X_pregrasp)
    assert np.max(np.abs(path[-1] - approach[0])) < 0.05


def test_the_library_keeps_the_grasp_configuration_whose_way_from_home_is_one_free_edge():
    """The first IK answer for the bowl's grasp in table slot 0 (hand pitched 8 deg) swings the wrist through the
    table on the way from home, so lowering needs a detour there every time; building the library chooses, of
    up to four answers, one whose free moves are direct edges."""
    from scenes.rules import Action
    scene = PlanningScene("shelf_arrangement", use_library=False)
    poses = poses_for_state("shelf_arrangement", "11110000")
    methods = {}
    for choose in (False, True):
        motion = lower_action(scene, poses, Action(0, 4), scene.home, choose=choose)
        assert motion.ok, motion.reason
        methods[choose] = {name: method for name, method, _, _ in motion.segments}["to_pregrasp"]
    assert methods == {False: "rrt_connect", True: "direct"}, methods
