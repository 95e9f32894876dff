"""Lowering and simulation: one pick-and-place per task, executed in physics and judged by the end state."""
import json
import shutil
import subprocess

import numpy as np
import pytest

from conftest import ROOT
from scenes.rules import Action, BadState, get_task
from tamp.execute import check_sequence, execute, planning_scene
from tamp.lower import lower_action
from tamp.scene import DENSE_STEP_RAD, PADDING_M, TRANSFER_PADDING_M, PlanningScene, poses_for_state
from tamp.simulate import Faults
from scenes.robots import PANDA
from tamp.timing import SAMPLE_DT

CASES = {
    "box_manipulation": ("110100100", [Action(1, 2)]),
    "box_stacking": ("111100000", [Action(3, 4)]),
    "shelf_arrangement": ("11110000", [Action(0, 4)]),
}


@pytest.fixture(scope="module")
def executions(tmp_path_factory):
    out = {}
    for task, (state, actions) in CASES.items():
        folder = tmp_path_factory.mktemp(task)
        out[task] = (execute(task, state, actions, folder, html=task == "box_manipulation", log=lambda _: None),
                     folder)
    return out


@pytest.mark.parametrize("task", list(CASES))
def test_one_pick_and_place_per_task_reaches_the_expected_state_in_physics(executions, task):
    result, _ = executions[task]
    state, actions = CASES[task]
    expected = get_task(task).apply(state, actions[0])
    assert result.motions[0].ok, result.motions[0].reason
    assert result.verdicts[0]["state"] == expected
    assert result.final_state == expected and result.success
    error = result.verdicts[0]["placement_error_m"]
    assert error is not None and error < 0.01          # the object stands within 1 cm of its cell's centre
    d = result.as_dict()
    for key in ("actions", "motion", "simulation", "trajectory_file", "html_file", "timings", "start_state"):
        assert key in d
    assert set(d["simulation"]) >= {"ran", "final_state", "success"}
    assert d["simulation"]["ran"] is True


@pytest.mark.parametrize("task", list(CASES))
def test_executed_paths_are_collision_free_on_a_dense_recheck(executions, task):
    result, _ = executions[task]
    motion = result.motions[0]
    scene = PlanningScene(task)
    poses = poses_for_state(task, CASES[task][0])
    others = [p for p in poses if p.index != motion.object_index]
    place = motion.place_pose
    held = motion.held(task)
    models = {"all": (poses, None), "others": (others, None), "held": (others, held), "placed": (others + [place], None)}
    moves = [s for s in motion.segments if s[2] is not None]
    assert {s[0] for s in moves} >= {"to_pregrasp", "approach", "transfer", "to_home"}
    for name, method, path, model in moves:
        scene.set_objects(*models[model])
        assert scene.path_free_dense(path, gap_m=0.001), f"{name} ({method}) collides in model {model}"
    # The carried transfer keeps the wider clearance when a path with it exists (it does in these cases).
    transfer = next(s for s in moves if s[0] == "transfer")
    scene.set_objects(*models["held"])
    scene.set_paddings(hand_m=TRANSFER_PADDING_M)
    assert scene.path_free_dense(transfer[2], gap_m=0.001)
    lowering = planning_scene(task)             # the scene execute() lowered in: its padding is back
    assert lowering.checker.GetPaddingBetween(lowering.hand, lowering.plant.world_body()) == PADDING_M
    # The timed samples themselves, each segment's in its collision model, pass the dense re-check, and stay
    # within the joint range and 0.9 of the velocity limits.
    traj = motion.trajectory
    scene.set_paddings()
    for name, t0, t1 in traj.segments:
        segment = next((s for s in moves if s[0] == name), None)
        if segment is None:
            continue                                   # a gripper step: the arm holds still
        scene.set_objects(*models[segment[3]])
        samples = traj.q[int(round(t0 / SAMPLE_DT)):int(round(t1 / SAMPLE_DT)) + 1]
        assert scene.path_free_dense(list(samples), gap_m=0.001), f"the timed {name} collides"
    assert np.all(traj.q >= scene.lower - 1e-9) and np.all(traj.q <= scene.upper + 1e-9)
    assert np.all(np.abs(traj.v) <= 0.9 * PANDA.limits("v") + 1e-9)
    assert np.allclose(np.diff(traj.t), SAMPLE_DT)


def test_an_action_without_the_way_home_ends_at_its_retreat_and_is_shorter():
    task = "box_stacking"
    scene = PlanningScene(task)
    poses = poses_for_state(task, "111100000")
    home = lower_action(scene, poses, Action(3, 4), scene.home)
    on = lower_action(scene, poses, Action(3, 4), scene.home, home=False)
    assert home.ok and on.ok
    assert [s[0] for s in home.segments][-2:] == ["retreat", "to_home"] and on.segments[-1][0] == "retreat"
    assert np.allclose(home.trajectory.q[-1], scene.home) and not np.allclose(on.trajectory.q[-1], scene.home)
    assert np.allclose(on.trajectory.q[-1], on.segments[-1][2][-1]) and on.duration_s < home.duration_s


def test_a_straight_move_one_edge_cannot_take_goes_through_the_midpoint_on_the_line():
    """Into a shelf slot one joint-space edge can stray over 1 cm from the pad centre's line or pass too near
    the object, where IK every 1.5 cm (9 solves) would do; two edges through the line's midpoint follow the line,
    each checked, and are taken only where the one edge between their ends fails."""
    import tamp.lower as lower
    from tamp.execute import planning_scene
    scene = planning_scene("shelf_arrangement")
    poses = poses_for_state("shelf_arrangement", "11110000")
    motion = lower.lower_action(scene, poses, Action(1, 7), scene.home)
    assert motion.ok, motion.reason
    paths = {name: (path, model) for name, method, path, model in motion.segments if method == "straight"}
    halved = [name for name, (path, _) in paths.items() if len(path) == 3]
    assert halved, {name: len(path) for name, (path, _) in paths.items()}
    one_edge_fails = []
    for name in halved:
        path, model = paths[name]
        ends = scene.tcp_pose(path[0]), scene.tcp_pose(path[-1])
        middle = (ends[0].translation() + ends[1].translation()) / 2
        assert np.linalg.norm(scene.tcp_pose(path[1]).translation() - middle) < 2e-3, name
        assert lower._follows_line(scene, path, *ends), name
        if model == "all":      # every object where it stands (the approach): the lowering's own collision model
            scene.set_objects(poses)
            assert scene.path_free_dense(path), name
            one_edge_fails.append(not lower._follows_line(scene, [path[0], path[-1]], *ends)
                                  or not scene.path_free_dense([path[0], path[-1]]))
    assert any(one_edge_fails), halved


def test_fault_fingers_that_do_not_close_is_caught_by_the_verdict():
    result = execute("box_manipulation", "110100100", [Action(1, 2)], None, html=False,
                     faults=Faults(fingers_stay_open=True), log=lambda _: None)
    assert result.motions[0].ok
    assert not result.success and not result.verdicts[0]["success"]
    assert result.verdicts[0]["state"] == "110100100"          # the box never left its cell
    assert "expected 101100100" in result.verdicts[0]["reason"]


def test_fault_low_friction_drops_the_object_and_is_caught():
    result = execute("box_manipulation", "110100100", [Action(1, 2)], None, html=False,
                     faults=Faults(friction=0.01), log=lambda _: None)
    assert not result.success and result.verdicts[0]["reason"]


@pytest.mark.parametrize("task,state,action,words", [
    ("box_manipulation", "110100100", Action(0, 2), "not neighbours"),
    ("box_manipulation", "110100100", Action(2, 5), "cell 2 is empty"),
    ("box_manipulation", "110100100", Action(0, 1), "cell 1 is occupied"),
    ("box_stacking", "111100000", Action(0, 4), "not on top"),
    ("box_stacking", "111100000", Action(1, 8), "no box below"),
    ("box_stacking", "111100000", Action(3, 6), "same column"),
    ("shelf_arrangement", "10111000", Action(0, 1), "between the table"),
])
def test_illegal_actions_are_refused_naming_the_rule(task, state, action, words):
    assert words in get_task(task).why_illegal(state, action)
    with pytest.raises(BadState, match=words):
        check_sequence(task, state, [action])


def test_execute_cli_refuses_bad_input_in_one_line(tmp_path):
    cases = [
        (["--task", "box_manipulation", "--start-state", "110100100", "--actions", "1-2,0-2"], "action 2"),
        (["--task", "box_manipulation", "--start-state", "11010010", "--actions", "1-2"], "9 characters"),
        (["--task", "box_manipulation", "--start-state", "110100100", "--actions", "1to2"], "PICK-PLACE"),
        (["--task", "box_stacking", "--start-state", "000111100", "--actions", "3-4"], "floats"),
        (["--task", "nope", "--start-state", "110100100", "--actions", "1-2"], "unknown task"),
    ]
    for args, words in cases:
        proc = subprocess.run([str(ROOT / ".venv/bin/python"), str(ROOT / "cli.py"), "execute", *args,
                               "--out", str(tmp_path / "x")], capture_output=True, text=True, cwd=ROOT)
        assert proc.returncode == 2, (args, proc.stderr)
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and words in lines[0], (args, proc.stderr)
        assert not (tmp_path / "x").exists()


def test_trajectory_export_is_documented_json_and_csv(executions):
    result, folder = executions["box_stacking"]
    doc = json.loads((folder / "trajectory.json").read_text())
    assert doc["format"] == "visual-tamp trajectory v2" and doc["robot"] == "panda" and doc["sample_dt"] == 0.001
    assert doc["joint_names"] == [f"panda_joint{i}" for i in range(1, 8)]
    n = len(doc["t"])
    assert n > 1000 and all(len(doc[k]) == n for k in ("q", "v", "a", "gripper"))
    # What the simulation executed is what the file holds, sample for sample.
    assert np.allclose(doc["q"], result.motions[0].trajectory.q, atol=1e-8)
    assert len(doc["q"][0]) == 7
    a = doc["actions"][0]
    assert (a["pick"], a["place"]) == (3, 4) and a["samples"] == [0, n]
    assert [e["command"] for e in a["gripper_events"]] == ["close", "open"]
    assert abs(doc["duration_s"] - result.motions[0].duration_s) < 1e-6
    rows = (folder / "trajectory.csv").read_text().splitlines()
    assert len(rows) == n + 1 and rows[0].startswith("t,q_panda_joint1") and "a_panda_joint7" in rows[0]
    assert a["ros2"] == "ros2/action_01.yaml" and (folder / a["ros2"]).is_file()
    assert set(result.ros_files) == {"ros2/action_01.yaml", "ros2/action_01.json"}
    manifest = json.loads((folder / "manifest.json").read_text())
    assert set(manifest["files"]) >= {"trajectory.json", "trajectory.csv", *result.ros_files}


def test_replay_html_draws_the_scene_in_headless_chromium(executions, tmp_path):
    result, folder = executions["box_manipulation"]
    html = folder / "replay.html"
    assert result.html_file == str(html) and html.stat().st_size > 100_000
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, "Debian's chromium is needed for this test: bash scripts/setup.sh test installs it"
    shot = tmp_path / "shot.png"
    for attempt in (1, 2):      # a clean-clone CI run once saw headless Chromium hang (it draws in ~10 s): one retry
        try:
            subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                            "--enable-unsafe-swiftshader", "--disable-background-networking",
                            "--disable-component-update", "--disable-sync", "--no-first-run",
                            f"--user-data-dir={tmp_path / f'profile{attempt}'}", "--window-size=800,600",
                            "--virtual-time-budget=15000", f"--screenshot={shot}", html.as_uri()],
                           capture_output=True, timeout=150)
            break
        except subprocess.TimeoutExpired:
            if attempt == 2:
                raise
    from PIL import Image
    rgb = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    # Meshcat's empty page is grey; the table top is brown and the boxes are saturated colours.
    warm = (rgb[..., 0] - rgb[..., 2] > 40).mean()
    assert warm > 0.02, f"only {warm:.3%} of the screenshot shows the table or objects"


def test_the_dense_check_finds_every_collision_that_checking_each_of_its_samples_finds():
    """path_free_dense stops at the first collision (Drake's edge check, given the step that makes its samples
    dense_samples'); it must agree with checking every configuration dense_samples lists, in both directions,
    with an end in collision, and along a finely sampled path."""
    task = "shelf_arrangement"
    scene = planning_scene(task)
    scene.set_objects(poses_for_state(task, "11110000"))
    rng = np.random.default_rng(3)
    verdicts = set()
    for _ in range(150):
        qa = rng.uniform(scene.lower, scene.upper)
        qb = np.clip(qa + rng.normal(0, 0.3, 7), scene.lower, scene.upper)
        every = all(scene.collision_free(q) for q in scene.dense_samples([qa, qb]))
        assert scene.path_free_dense([qa, qb]) == every == scene.path_free_dense([qb, qa])
        n = int(np.ceil(np.max(np.abs(qb - qa)) / 0.004))
        fine = [qa + (qb - qa) * t for t in np.linspace(0, 1, n + 1)]     # a path sampled finer than the step
        for path in (fine, fine[::-1]):
            assert scene.path_free_dense(path) == all(scene.collision_free(q) for q in scene.dense_samples(path))
        verdicts.add(every)
        if not scene.collision_free(qb):
            assert not scene.path_free_dense([qa, qb]) and not scene.path_free_dense([qb])
    assert verdicts == {True, False}        # both kinds of segment were met
    scene.set_objects(poses_for_state(task, CASES[task][0]))


def test_between_two_checked_configurations_no_point_of_a_body_moves_more_than_twice_its_padding():
    """dense_samples spaces a path so that no point of a body's collision geometry (meshes' hull vertices, boxes'
    corners, rims) moves more than that body's gap (twice its padding: the fingers' 4 mm, the arm's 10 mm) from one
    checked configuration to the next: straight segments short and long, a spline's fine samples, with and without
    an object in the hand, at the paddings lowering uses; fewer configurations where the fingers keep the arm's
    padding; and far fewer than a fixed joint step would need where only the wrist turns."""
    from pydrake.math import RigidTransform
    from benchmarks.sample_gaps import collision_points, largest_moves
    from tamp.grasps import grasps_for
    from tamp.scene import FINGER_PADDING_M, TCP_IN_HAND
    from tamp.timing import path_curves
    task = "shelf_arrangement"
    scene = planning_scene(task)
    points, rng, worst, splines, counts = collision_points(scene), np.random.default_rng(11), 0.0, 0, {}
    for held in (None, 1):
        holding = None if held is None else (held, RigidTransform(TCP_IN_HAND) @ grasps_for(task, held)[0].X_OT.inverse())
        scene.set_objects([], holding)
        for scale in (0.05, 0.4, 1.5):
            qa = rng.uniform(scene.lower + 0.2, scene.upper - 0.2)
            qb = np.clip(qa + rng.normal(0, scale, 7), scene.lower, scene.upper)
            bend = rng.normal(0, 1, 7)
            bend *= 0.004 / np.max(np.abs(bend))        # a gentle bend: the path's one curve is a spline
            waypoints = [qa + (qb - qa) * t + bend * np.sin(np.pi * t) for t in np.linspace(0, 1, 5)]
            spline = next((c for c in path_curves(waypoints) if not c.straight), None)
            paths = [waypoints[:2], waypoints] + ([spline.dense(DENSE_STEP_RAD)] if spline is not None else [])
            splines += spline is not None
            for paddings in ((PADDING_M, PADDING_M, FINGER_PADDING_M), (PADDING_M,) * 3, (TRANSFER_PADDING_M,) * 3):
                scene.set_paddings(*paddings)
                gaps = scene.box_gaps()
                assert gaps.min() == 2 * min(paddings) and gaps.max() == 2 * max(paddings)
                for path in paths:
                    samples = scene.dense_samples(path)
                    worst = max(worst, float((largest_moves(scene, points, samples, holding) / gaps).max()))
                    counts[paddings] = counts.get(paddings, 0) + len(samples)
            scene.set_paddings()
    assert 0.5 < worst <= 1.0 and splines >= 2
    assert counts[(PADDING_M,) * 3] < 0.6 * counts[(PADDING_M, PADDING_M, FINGER_PADDING_M)]
    assert counts[(TRANSFER_PADDING_M,) * 3] < 0.6 * counts[(PADDING_M,) * 3]
    wrist = scene.home.copy()
    wrist[6] += 1.0
    assert len(scene.dense_samples([scene.home, wrist])) < 0.5 * 1.0 / DENSE_STEP_RAD
    scene.set_objects(poses_for_state(task, CASES[task][0]))


def test_an_ik_answer_in_collision_is_solved_again_keeping_its_distance(monkeypatch):
    """solve_ik's second solve (with the minimum-distance constraint, on a context made for it) must still
    reach the pose: the first answer is made to read as colliding, so that solve runs."""
    from tamp.ik import POSITION_TOL_M, solve_ik
    task = "box_manipulation"
    scene = planning_scene(task)
    scene.set_objects(poses_for_state(task, CASES[task][0]))
    X = scene.tcp_pose(scene.home)
    target = type(X)(X.rotation(), X.translation() + np.array([0.03, -0.02, -0.05]))
    checks = []
    free = scene.free
    monkeypatch.setattr(scene, "free", lambda q: bool(checks.append(q)) or (len(checks) > 1 and free(q)))
    q = solve_ik(scene, target, [scene.home], random_restarts=0)
    monkeypatch.undo()
    assert q is not None and len(checks) == 2       # the plain answer refused, the constrained one accepted
    assert np.linalg.norm(scene.tcp_pose(q).translation() - target.translation()) <= 2 * POSITION_TOL_M
    assert scene.free(q)


def test_a_held_objects_tilt_is_tested_along_the_whole_path_at_its_spacing():
    """_spaced picks the configurations whose tilt is tested: never more than the spacing apart along the path,
    ends included, over long segments and finely sampled stretches alike."""
    from tamp.scene import _spaced
    rng = np.random.default_rng(4)
    for _ in range(50):
        path = list(np.cumsum(rng.normal(0, rng.choice([0.002, 0.05]), (rng.integers(2, 40), 7)), axis=0))
        tested = _spaced(path, 0.02)
        assert np.array_equal(tested[0], path[0]) and np.array_equal(tested[-1], path[-1])
        along = [0.0]                # each tested configuration's place along the path (sum of segment maxima)
        for qa, qb in zip(path[:-1], path[1:]):
            along.append(along[-1] + np.max(np.abs(qb - qa)))
        places = []
        for q in tested:
            for k, (qa, qb) in enumerate(zip(path[:-1], path[1:])):
                d = qb - qa
                t = float(np.clip(np.dot(q - qa, d) / max(np.dot(d, d), 1e-300), 0, 1))
                if np.allclose(qa + d * t, q, atol=1e-12):
                    places.append(along[k] + t * (along[k + 1] - along[k]))
                    break
        assert len(places) == len(tested) and np.max(np.diff(places)) <= 0.02 + 1e-9


def test_the_dense_check_catches_a_collision_at_either_end_of_a_finely_sampled_path():
    """A path sampled finer than the step is checked one configuration at a time: one whose only colliding
    configuration is its first or its last must still be refused."""
    task = "shelf_arrangement"
    scene = planning_scene(task)
    scene.set_objects(poses_for_state(task, "11110000"))
    rng = np.random.default_rng(8)
    found = 0
    while found < 5:
        qa = rng.uniform(scene.lower, scene.upper)
        qb = np.clip(qa + rng.normal(0, 0.3, 7), scene.lower, scene.upper)
        n = int(np.ceil(np.max(np.abs(qb - qa)) / 0.004))
        fine = [qa + (qb - qa) * t for t in np.linspace(0, 1, n + 1)]
        free = [bool(scene.collision_free(q)) for q in fine]
        if not free[0] or all(free):
            continue
        first_hit = free.index(False)
        path = fine[:first_hit + 1]             # free up to its last configuration, which collides
        assert not scene.path_free_dense(path) and not scene.path_free_dense(path[::-1])
        assert scene.path_free_dense(path[:-1]) and scene.path_free_dense(path[-2::-1])
        found += 1
    scene.set_objects(poses_for_state(task, CASES[task][0]))


def test_a_path_that_tips_the_held_object_over_is_refused():
    """path_free_dense tests a held object's tilt along the path, a long segment or finely sampled alike."""
    from pydrake.math import RigidTransform
    task = "box_manipulation"
    scene = planning_scene(task)
    R_WH = scene.tcp_pose(scene.home).rotation()
    scene.set_objects([], held=(0, RigidTransform(R_WH.inverse(), [0.0, 0.0, 0.15])))   # upright at home
    try:
        assert scene.upright(scene.home)
        tipped = scene.home.copy()
        tipped[5] += 0.9                        # the wrist pitched by ~52 degrees
        assert not scene.upright(tipped) and scene.collision_free(tipped)
        n = int(np.ceil(0.9 / 0.004))
        fine = [scene.home + (tipped - scene.home) * t for t in np.linspace(0, 1, n + 1)]
        assert not scene.path_free_dense([scene.home, tipped]) and not scene.path_free_dense(fine)
        level = [q for q in fine if scene.upright(q)]
        assert len(level) > 1 and scene.path_free_dense(level[:len(level) // 2])
    finally:
        scene.set_objects(poses_for_state(task, CASES[task][0]))


def test_the_first_joint_leans_no_held_object_so_its_turns_cost_no_tilt_tests(monkeypatch):
    """The Panda's first joint turns about the vertical: a held object leans the same whatever it is, so the tilt
    test along a path spaces its tests by the other joints' turns only (one test where only the first turns)."""
    from pydrake.math import RigidTransform
    task = "box_manipulation"
    scene = planning_scene(task)
    R_WH = scene.tcp_pose(scene.home).rotation()
    scene.set_objects([], held=(0, RigidTransform(R_WH.inverse(), [0.0, 0.0, 0.15])))   # upright at home
    try:
        rng = np.random.default_rng(8)
        for _ in range(20):
            q = rng.uniform(scene.lower, scene.upper)
            turned = q.copy()
            turned[0] = rng.uniform(scene.lower[0], scene.upper[0])
            assert abs(scene._tilt(q) - scene._tilt(turned)) < 1e-9
        tests = []
        tilt, tilts = scene._tilt, scene._tilts
        monkeypatch.setattr(scene, "_tilt", lambda q: tests.append(q) or tilt(q))
        monkeypatch.setattr(scene, "_tilts", lambda qs: tests.extend(qs) or tilts(qs))
        base, shoulder = scene.home.copy(), scene.home.copy()
        base[0] += 2.0
        shoulder[1] -= 0.3                      # the shoulder: leans it by ~17 degrees
        assert scene._upright_along([scene.home, base]) and len(tests) == 1
        tests.clear()
        assert scene._upright_along([scene.home, shoulder]) and len(tests) >= 2
    finally:
        monkeypatch.undo()
        scene.set_objects(poses_for_state(task, CASES[task][0]))


@pytest.mark.parametrize("task", list(CASES))
def test_the_simulated_fingers_squeeze_every_object_with_the_exported_grasp_force(task):
    """A franka_gripper Grasp goal squeezes with its force whatever the width: the simulated finger's PD must
    saturate at that force on every object and grasp (a spring would squeeze narrow objects more weakly)."""
    from core.defaults import GRASP_FORCE_N
    from scenes.layout import get_layout
    from scenes.panda import FINGER_JOINTS
    from scenes.world import build_world
    from tamp.grasps import closing_width_m, grasps_for
    from tamp.timing import FINGER_CLOSED
    world = build_world(task, robot="simulated", light_rig_count=0, clutter=False, distractors=False, friction=1.0)
    plant = world.plant
    finger = plant.GetJointActuatorByName(FINGER_JOINTS[0], world.panda)
    assert finger.effort_limit() == GRASP_FORCE_N
    kp = finger.get_controller_gains().p
    layout = get_layout(task)
    for index, spec in enumerate(layout.objects):
        for grasp in grasps_for(task, index):
            squeeze_at_contact = kp * (closing_width_m(spec, grasp) / 2 - FINGER_CLOSED)
            assert squeeze_at_contact >= GRASP_FORCE_N, (spec.kind, grasp.name, squeeze_at_contact)


def test_the_pads_of_a_side_grasp_reach_past_a_round_objects_axis():
    """Pads that meet a round object only on the hand's side of its axis squeeze it out towards the
    fingertips (in the simulation it crept 4-5 mm along them while carried): every shelf grasp's pads must
    span the axis, measured on the simulated pads themselves."""
    from pydrake.geometry import Box
    from scenes.layout import get_layout
    from scenes.world import build_world
    from tamp.grasps import grasps_for
    from tamp.scene import TCP_IN_HAND
    world = build_world("shelf_arrangement", robot="simulated", light_rig_count=0, clutter=False,
                        distractors=False, friction=1.0)
    plant, inspector = world.plant, world.scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    hand = plant.GetBodyByName("panda_hand", world.panda).body_frame()
    finger = plant.GetBodyByName("panda_leftfinger", world.panda)
    pad = next(g for g in plant.GetCollisionGeometriesForBody(finger)
               if inspector.GetProximityProperties(g).HasProperty("hydroelastic", "hydroelastic_modulus"))
    shape, X_FG = inspector.GetShape(pad), inspector.GetPoseInFrame(pad)
    assert isinstance(shape, Box)
    X_HG = plant.CalcRelativeTransform(context, hand, finger.body_frame()) @ X_FG
    half = shape.height() / 2
    span_T = [np.array([0.0, 0.0, X_HG.translation()[2] + dz - TCP_IN_HAND[2]]) for dz in (-half, half)]
    for index, spec in enumerate(get_layout("shelf_arrangement").objects):
        for grasp in grasps_for("shelf_arrangement", index):
            near, far = (grasp.X_OT @ p for p in span_T)    # in the object frame: x along the approach
            assert near[0] < 0.0 < far[0], (spec.name, grasp.name, near[0], far[0])


@pytest.mark.parametrize("task", list(CASES))
def test_simulated_objects_stand_on_compliant_parts_and_the_pads_meet_a_rigid_body_above_a_foot(task):
    """An object with a foot stands on it, compliant, and is rigid above it, so the compliant pads meet it
    compliant-rigid (cheaper than compliant-compliant); a footless object is compliant throughout.  Either way
    what stands on a rigid support is compliant (rigid on rigid would fall back to point contact)."""
    from scenes.layout import get_layout
    from scenes.shapes import shape_parts
    from scenes.world import build_world
    world = build_world(task, robot="simulated", light_rig_count=0, clutter=False, distractors=False, friction=1.0)
    plant, inspector = world.plant, world.scene_graph.model_inspector()

    def compliant(geometry) -> bool:
        return inspector.GetProximityProperties(geometry).HasProperty("hydroelastic", "hydroelastic_modulus")

    for body, spec in zip(world.objects, get_layout(task).objects):
        parts = shape_parts(spec)
        footed = any(part.foot for part in parts)
        geometries = plant.GetCollisionGeometriesForBody(body)
        assert len(geometries) == sum(part.collision for part in parts), spec.name
        for geometry in geometries:
            part = parts[int(inspector.GetName(geometry).rsplit("_c", 1)[1])]
            assert compliant(geometry) == (part.foot or not footed), (spec.name, inspector.GetName(geometry))
            if compliant(geometry):     # each task's own stiffness (box stacking's softer, for its 10 ms step)
                modulus = inspector.GetProximityProperties(geometry).GetProperty("hydroelastic", "hydroelastic_modulus")
                assert modulus == get_layout(task).sim_object_modulus_pa, (spec.name, modulus)
        assert footed == (spec.kind != "box"), spec.name
    pads = [g for finger in ("panda_leftfinger", "panda_rightfinger")
            for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(finger, world.panda)) if compliant(g)]
    assert len(pads) == 2


def test_a_compliant_object_without_its_layouts_modulus_is_refused():
    from scenes.world import contact_properties
    with pytest.raises(ValueError, match="modulus"):
        contact_properties("compliant", 1.0)
    assert contact_properties("pad", 1.0).HasProperty("hydroelastic", "hydroelastic_modulus")


@pytest.mark.parametrize("task", list(CASES))
def test_objects_as_bodies_check_what_their_shapes_added_to_the_checker_did(task):
    """The scene places objects (standing, and held under the hand) by q; a checker given their shapes the old
    way (on the world where they stand, on the hand when held) must agree on every configuration, colliding or
    free, near a real grasp and carry, in each of lowering's collision models and at the transfer's padding."""
    from pydrake.planning import SceneGraphCollisionChecker
    from scenes.shapes import shape_parts
    from scenes.world import build_world
    from tamp.scene import FINGER_PADDING_M
    state, actions = CASES[task]
    scene = PlanningScene(task)
    poses = poses_for_state(task, state)
    motion = lower_action(scene, poses, actions[0], scene.home)
    assert motion.ok
    held = motion.held(task)
    others = [p for p in poses if p.index != motion.object_index]
    models = {"all": (poses, None), "others": (others, None), "held": (others, held),
              "placed": (others + [motion.place_pose], None)}
    world = build_world(task, light_rig_count=0, clutter=False, distractors=False, robot="planning", objects=False)
    reference = SceneGraphCollisionChecker(model=world.diagram, robot_model_instances=[world.panda],
                                           edge_step_size=0.02, env_collision_padding=PADDING_M,
                                           self_collision_padding=0.0)
    hand = world.plant.GetBodyByName("panda_hand", world.panda)
    for finger in ("panda_leftfinger", "panda_rightfinger"):
        reference.SetPaddingOneRobotBodyAllEnvironmentPairs(
            world.plant.GetBodyByName(finger, world.panda).index(), FINGER_PADDING_M)
    q_ref = world.plant.GetPositions(world.plant.CreateDefaultContext())     # the held copies hang far away
    rng = np.random.default_rng(12)
    configs = [q for _, _, path, _ in motion.segments if path is not None for q in path]
    configs = [np.clip(q + rng.normal(0, 0.08, 7), scene.lower, scene.upper) for q in configs for _ in range(12)]
    verdicts = set()
    for model, (standing, carried) in models.items():
        for padding in ((PADDING_M, TRANSFER_PADDING_M) if model == "held" else (PADDING_M,)):
            reference.RemoveAllAddedCollisionShapes()
            for pose in standing:
                for part in shape_parts(scene.layout.objects[pose.index], analytic_feet=True):
                    if part.collision:
                        reference.AddCollisionShapeToFrame("objects", world.plant.world_frame(), part.shape,
                                                           pose.transform() @ part.X_BG)
            if carried is not None:
                for part in shape_parts(scene.layout.objects[carried[0]], analytic_feet=True):
                    if part.collision:
                        reference.AddCollisionShapeToBody("held", hand, part.shape, carried[1] @ part.X_BG)
            reference.SetPaddingOneRobotBodyAllEnvironmentPairs(hand.index(), padding)
            scene.set_objects(standing, carried)
            scene.set_paddings(hand_m=padding)
            for q in configs:
                x = q_ref.copy()
                x[:7] = q
                expected = bool(reference.CheckConfigCollisionFree(x))
                assert scene.collision_free(q) == expected, (model, padding, q)
                verdicts.add(expected)
            scene.set_paddings()
    assert verdicts == {True, False}


def test_the_export_formatted_in_the_worker_is_byte_for_byte_the_one_formatted_here(executions, tmp_path):
    """execute() formats each action's files in a forked worker while it is simulated; writing the same motions
    here must give the same bytes, and so must the fallback when the motions written are not those added."""
    from tamp.export import BackgroundExport, write_export
    result, folder = executions["box_stacking"]
    names = ["trajectory.json", "trajectory.csv", *result.ros_files]
    _, _, ros = write_export(tmp_path / "here", "box_stacking", result.motions, PANDA)
    assert ros == result.ros_files
    for name in names:
        assert (tmp_path / "here" / name).read_bytes() == (folder / name).read_bytes(), name
    export = BackgroundExport(PANDA)
    export.add(result.motions[0])
    export.add(result.motions[0])           # not what is written below: formatted here instead
    export.write(tmp_path / "fallback", "box_stacking", result.motions)
    for name in names:
        assert (tmp_path / "fallback" / name).read_bytes() == (folder / name).read_bytes(), name
    doc = json.loads((folder / "trajectory.json").read_text())
    traj = result.motions[0].trajectory
    assert doc["q"] == np.round(traj.q, 9).tolist() and doc["t"] == np.round(traj.t, 6).tolist()


def test_a_reset_simulation_forgets_what_it_ran_before():
    """The plant keeps a memory of its last step that its next step reads, and the objects keep their velocities:
    reset() clears both, so one action simulated again from the same poses, after another, ends exactly as it did."""
    from tamp.simulate import Simulation
    task = "box_manipulation"
    state, actions = CASES[task]
    scene, sim = planning_scene(task), Simulation(task)
    poses = poses_for_state(task, state)
    first = lower_action(scene, poses, actions[0], scene.home)
    other = lower_action(scene, poses, get_task(task).legal_actions(state)[-1], scene.home)
    assert first.ok and other.ok and other.action != first.action

    def ends(motion) -> np.ndarray:
        sim.reset(poses, scene.home)
        return np.array([reading.xyz for reading in sim.run(motion.trajectory).readings])

    before = ends(first)
    ends(other)
    assert np.array_equal(ends(first), before)


def test_the_objects_a_motion_keeps_clear_of_sleep_and_stand_exactly_where_they_stood():
    """Taking the shelf's bowl from table slot 0 to shelf slot 4 keeps the arm far from the mug and the jar (slots 2
    and 3) but not from the pot beside the bowl: the far two sleep, held still out of contact with the scenery,
    and the action ends as the rules say."""
    from tamp.asleep import sleeping_objects
    from tamp.simulate import SLEEP_MARGIN_M, Simulation
    task = "shelf_arrangement"
    scene, sim = planning_scene(task), Simulation(task)
    poses = poses_for_state(task, "11110000")
    motion = lower_action(scene, poses, Action(0, 4), scene.home)
    assert motion.ok, motion.reason
    asleep = sleeping_objects(scene, motion, poses, SLEEP_MARGIN_M)
    standing = {p.index: p for p in poses}
    assert motion.object_index not in asleep and asleep and len(asleep) < len(poses) - 1, asleep
    sim.reset(poses, scene.home)
    outcome = sim.run(motion.trajectory, asleep)
    assert outcome.state == "01111000", outcome.problems
    for reading in outcome.readings:
        if reading.index in asleep:
            assert np.allclose(reading.xyz, standing[reading.index].xyz, atol=1e-9)


def test_a_sleeping_object_still_meets_the_arm_and_a_stacks_boxes_wake_together():
    """An object where the moved one is set down is not one `sleeping_objects` lets sleep, and put to sleep there
    anyway it is still pushed away (it meets the arm and the moved object, and is held up against its own weight
    only); and a box stacked on or against an awake box stays awake."""
    from tamp.asleep import sleeping_objects
    from tamp.scene import ObjectPose
    from tamp.simulate import SLEEP_MARGIN_M, Simulation
    task = "box_manipulation"
    state, actions = CASES[task]
    scene, sim = planning_scene(task), Simulation(task)
    poses = poses_for_state(task, state)
    motion = lower_action(scene, poses, actions[0], scene.home)
    assert motion.ok, motion.reason
    # another object standing where the moved one is set down
    other = next(p for p in poses if p.index != motion.object_index)
    there = motion.place_pose.xyz
    in_the_way = [p if p.index != other.index else ObjectPose(p.index, there, p.yaw) for p in poses]
    assert other.index not in sleeping_objects(scene, motion, in_the_way, SLEEP_MARGIN_M)
    sim.reset(in_the_way, scene.home)
    pushed = next(r for r in sim.run(motion.trajectory, (other.index,)).readings if r.index == other.index)
    assert np.linalg.norm(np.subtract(pushed.xyz, there)) > 0.01
    # box stacking: whatever stands on or against an awake box keeps it awake
    task = "box_stacking"
    scene = planning_scene(task)
    rules = get_task(task)
    for state in rules.states():
        poses = poses_for_state(task, state)
        for action in rules.legal_actions(state)[:2]:
            motion = lower_action(scene, poses, action, scene.home)
            asleep = set(sleeping_objects(scene, motion, poses, SLEEP_MARGIN_M)) if motion.ok else set()
            for a in poses:
                for b in poses:
                    touching = a.index != b.index and np.linalg.norm(np.subtract(a.xyz, b.xyz)) < 0.07
                    assert not (touching and (a.index in asleep) != (b.index in asleep)), (state, action, asleep)
