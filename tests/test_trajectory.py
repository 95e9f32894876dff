"""Trajectories a real Franka accepts: jerk-limited 1 kHz timing, the ROS 2 export and the independent checker."""
import json
import subprocess

import numpy as np
import pytest

from conftest import ROOT
from scenes.robots import FR3, LIMIT_EPS, PANDA, ROBOTS
from scenes.rules import Action
from tamp.timing import SAMPLE_DT, NaturalCubic, _gradient, build_trajectory, path_curves, profile_states
from tamp.trajectory_check import Motion, check_file, check_motions, derivatives

SHARE = 0.9


def _on_path_error(q, path) -> float:
    """Largest per-joint distance of the samples from the polyline (nearest point of any segment)."""
    worst = 0.0
    for x in q[::5]:
        best = np.inf
        for p0, p1 in zip(path[:-1], path[1:]):
            d = p1 - p0
            s = np.clip((x - p0) @ d / (d @ d), 0, 1)
            best = min(best, np.abs(x - (p0 + s * d)).max())
        worst = max(worst, best)
    return worst


def _within_limits(traj, robot, share=SHARE):
    v, a, j = derivatives(traj.q)       # finite differences at 1 kHz, as libfranka sees the commands
    assert np.all(np.abs(v) <= share * robot.limits("v") * 1.001)
    assert np.all(np.abs(a) <= share * robot.limits("a") * 1.001)
    assert np.all(np.abs(j) <= share * robot.limits("j") * 1.001)
    for k in (0, -1):                   # at rest at both ends, with zero acceleration
        assert not traj.v[k].any() and not traj.a[k].any()


def test_the_spline_is_scipys_natural_cubic_spline():
    """NaturalCubic stands in for scipy's CubicSpline(bc_type="natural") (0.4 s to import at plan time): the same
    values and first three derivatives, from 3 waypoints to 30, and zero curvature at both ends."""
    from scipy.interpolate import CubicSpline
    rng = np.random.default_rng(2)
    for n in (3, 4, 7, 30):
        points = np.cumsum(rng.normal(0, 0.2, (n, 7)), axis=0)
        knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        s = np.concatenate([np.linspace(0, knots[-1], 401), knots])
        ours, theirs = NaturalCubic(knots, points), CubicSpline(knots, points, bc_type="natural")
        for order in range(4):
            np.testing.assert_allclose(ours(s, order), theirs(s, order), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(ours(knots, 0), points, atol=1e-12)
        assert np.abs(ours(knots[[0, -1]], 2)).max() < 1e-9


def test_the_phases_sampled_at_once_are_ruckigs_own_samples():
    """profile_states evaluates the seven jerk phases itself; it must give what Ruckig's at_time gives, for
    short moves that never reach a limit and long ones that cruise."""
    from ruckig import DurationDiscretization, InputParameter, Ruckig, Trajectory
    rng = np.random.default_rng(5)
    for _ in range(60):
        otg, inp, profile = Ruckig(1, SAMPLE_DT), InputParameter(1), Trajectory(1)
        inp.current_position, inp.target_position = [0.0], [rng.uniform(1e-3, 4.0)]
        inp.max_velocity, inp.max_acceleration = [rng.uniform(0.05, 3.0)], [rng.uniform(0.1, 10.0)]
        inp.max_jerk, inp.duration_discretization = [rng.uniform(1.0, 300.0)], DurationDiscretization.Discrete
        otg.calculate(inp, profile)
        times = np.arange(int(round(profile.duration / SAMPLE_DT)) + 1) * SAMPLE_DT
        expected = np.array([[x[0] for x in profile.at_time(t)] for t in times])
        np.testing.assert_allclose(np.stack(profile_states(profile, times), axis=1), expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("robot", list(ROBOTS.values()), ids=list(ROBOTS))
def test_sharp_corners_are_timed_within_the_limits_and_taken_at_rest(robot):
    path = [np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0]), np.array([1.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0]),
            np.array([1.0, 0.8, 0.3, -1.5, 0.0, 1.5, 0.0]), np.array([0.2, 0.8, 0.3, -2.0, 0.4, 1.5, 0.0])]
    traj = build_trajectory([("move", path, "m")], path[0], robot=robot)
    assert np.allclose(np.diff(traj.t), SAMPLE_DT) and np.array_equal(traj.q[-1], path[-1])
    _within_limits(traj, robot)
    assert _on_path_error(traj.q, path) < 1e-9             # straight between corners: exactly on the segments
    assert len(path_curves(path)) == 3
    for corner in path[1:-1]:                              # each corner is passed at rest
        k = int(np.argmin(np.abs(traj.q - corner).max(axis=1)))
        assert np.abs(traj.q[k] - corner).max() < 1e-9 and np.abs(traj.v[k]).max() < 1e-9
    # Some joint works at its share of a limit (the timing is not needlessly slow).
    v, a, _ = derivatives(traj.q)
    assert max(np.max(np.abs(v) / robot.limits("v")), np.max(np.abs(a) / robot.limits("a"))) > 0.85


def test_a_straight_cartesian_move_is_one_smooth_run_near_its_checked_path():
    from pydrake.math import RigidTransform
    from tamp.ik import solve_ik
    from tamp.scene import PlanningScene
    scene = PlanningScene("box_manipulation")
    scene.set_objects([])
    X_a = scene.tcp_pose(scene.home)
    path = [scene.home]
    for k in range(1, 21):                                  # 30 cm down and forward, IK every 1.5 cm
        X_k = RigidTransform(X_a.rotation(), X_a.translation() + np.array([0.2, 0.0, -0.22]) * k / 20)
        path.append(solve_ik(scene, X_k, [path[-1]], random_restarts=0))
    assert all(q is not None for q in path)
    curves = path_curves(path)
    assert len(curves) == 1 and not curves[0].straight      # gentle corners: no stops
    traj = build_trajectory([("move", path, "m")], path[0])
    _within_limits(traj, PANDA)
    assert _on_path_error(traj.q, path) <= 0.005
    stop_and_go = sum(build_trajectory([("move", [a, b], "m")], a).duration for a, b in zip(path[:-1], path[1:]))
    assert traj.duration < 0.6 * stop_and_go
    tcp = np.array([scene.tcp_pose(q).translation() for q in traj.q[::50]])
    p_a, d = X_a.translation(), np.array([0.2, 0.0, -0.22])
    off_line = np.linalg.norm(np.cross(tcp - p_a, d), axis=1) / np.linalg.norm(d)
    assert off_line.max() < 0.01                            # the TCP keeps to the Cartesian line


def _rest_motion(robot, n=3000):
    """A smooth rest-to-rest motion well within every limit, to break one limit at a time."""
    t = np.arange(n) * SAMPLE_DT
    x = t / t[-1]
    blend = 10 * x**3 - 15 * x**4 + 6 * x**5
    q0 = (np.array(robot.q_min) + np.array(robot.q_max)) / 2
    return q0 + 0.3 * blend[:, None] * np.ones(7)


def _motion(q, v_ends=None, names=None, robot=PANDA):
    zeros = np.zeros((2, 7))
    return Motion("test", q, zeros if v_ends is None else v_ends, zeros, list(names or robot.joint_names))


@pytest.mark.parametrize("robot", list(ROBOTS.values()), ids=list(ROBOTS))
def test_the_checker_catches_each_broken_limit_once(robot):
    good = _rest_motion(robot)
    assert check_motions([_motion(good, robot=robot)], robot).ok
    broken = {}
    q = good.copy(); q[1500:1510, 2] = robot.q_max[2] - LIMIT_EPS / 2; broken["position"] = q
    q = good.copy(); q[:, 0] += np.clip(np.arange(len(q)) - 1000, 0, 5) * robot.v_max[0] * 1.05 * SAMPLE_DT
    broken["velocity"] = q                              # one sample step of 1.05 x the velocity limit, five times
    q = good.copy()                                     # a velocity step of 1.2 x the acceleration limit a cycle
    q[1200:, 3] += np.arange(1, len(q) - 1199) * 1.2 * robot.a_max[3] * SAMPLE_DT ** 2
    broken["acceleration"] = q
    q = good.copy(); q[1800:, 4] += 1.3 * robot.j_max[4] * SAMPLE_DT ** 3; broken["jerk"] = q   # jerk alone
    for limit, q in broken.items():
        report = check_motions([_motion(q, robot=robot)], robot)
        assert not report.ok and any(limit in p for p in report.problems), (limit, report.problems)
    moving = _motion(good, v_ends=np.array([[0.0] * 7, [0.2] + [0.0] * 6]), robot=robot)
    assert any("ends moving" in p for p in check_motions([moving], robot).problems)
    other = FR3 if robot is PANDA else PANDA
    named = check_motions([_motion(good, names=other.joint_names, robot=robot)], robot)
    assert any("are not the" in p for p in named.problems)


@pytest.fixture(scope="module")
def fr3_execution(tmp_path_factory):
    from tamp.execute import execute
    folder = tmp_path_factory.mktemp("fr3")
    result = execute("box_stacking", "111100000", [Action(3, 4)], folder, html=False, log=lambda _: None, robot="fr3")
    return result, folder


def test_an_fr3_execution_is_timed_named_and_checked_for_the_fr3(fr3_execution):
    result, folder = fr3_execution
    assert result.success and result.robot == "fr3"
    doc = json.loads((folder / "trajectory.json").read_text())
    assert doc["robot"] == "fr3" and doc["joint_names"] == [f"fr3_joint{i}" for i in range(1, 8)]
    q = np.array(doc["q"])
    assert np.all(q >= np.array(FR3.q_min) + 0.05) and np.all(q <= np.array(FR3.q_max) - 0.05)
    for name in ("trajectory.json", "ros2/action_01.yaml", "ros2/action_01.json"):
        report = check_file(folder / name, FR3)
        assert report.ok, (name, report.problems)
        assert max(report.worst["jerk"]) <= 0.95 and max(report.worst["acceleration"]) <= 0.95


def test_the_ros2_export_holds_joint_trajectories_between_gripper_goals(fr3_execution):
    import yaml
    result, folder = fr3_execution
    doc = yaml.safe_load((folder / "ros2/action_01.yaml").read_text())
    assert doc == json.loads((folder / "ros2/action_01.json").read_text())
    assert [s["kind"] for s in doc["steps"]] == ["follow_joint_trajectory", "grasp", "follow_joint_trajectory",
                                                  "move", "follow_joint_trajectory"]
    grasp, move = doc["steps"][1]["goal"], doc["steps"][3]["goal"]
    assert set(grasp) == {"width", "epsilon", "speed", "force"} and set(grasp["epsilon"]) == {"inner", "outer"}
    assert 0.01 < grasp["width"] < 0.08 and move["width"] == 0.08 and move["speed"] > 0
    from core.defaults import GRASP_FORCE_N
    assert grasp["force"] == GRASP_FORCE_N        # what the simulated fingers squeezed with
    for step in doc["steps"][::2]:
        trajectory = step["goal"]["trajectory"]
        assert trajectory["joint_names"] == list(FR3.joint_names)
        points = trajectory["points"]
        times = [p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in points]
        assert times[0] == 0.0 and np.all(np.diff(times) > 0)
        assert all(0 <= p["time_from_start"]["nanosec"] < 1_000_000_000 for p in points)
        for p in points:
            assert len(p["positions"]) == len(p["velocities"]) == len(p["accelerations"]) == 7
        assert not any(points[0]["velocities"]) and not any(points[-1]["velocities"])
        assert not any(points[-1]["accelerations"])
    # The arm's three goals, end to end, are the samples the simulation ran (to the point spacing).
    trajectory = np.array(json.loads((folder / "trajectory.json").read_text())["q"])
    last = doc["steps"][-1]["goal"]["trajectory"]["points"][-1]["positions"]
    assert np.allclose(last, trajectory[-1], atol=1e-8)


def test_check_trajectory_cli_says_the_verdict_in_its_exit_code(fr3_execution, tmp_path):
    _, folder = fr3_execution
    cli = [str(ROOT / ".venv/bin/python"), str(ROOT / "cli.py"), "check-trajectory"]
    ok = subprocess.run([*cli, str(folder / "ros2/action_01.yaml"), "--robot", "fr3"], capture_output=True, text=True)
    assert ok.returncode == 0 and "verdict: ok" in ok.stdout and "jerk / limit" in ok.stdout
    wrong = subprocess.run([*cli, str(folder / "trajectory.json"), "--robot", "panda"], capture_output=True, text=True)
    assert wrong.returncode == 3 and "not the panda's" in wrong.stdout
    junk = tmp_path / "junk.yaml"
    junk.write_text("points: [1, 2")
    bad = subprocess.run([*cli, str(junk)], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_the_simulation_tracks_the_exported_samples():
    from tamp.lower import lower_action
    from tamp.scene import PlanningScene, poses_for_state
    from tamp.simulate import Simulation
    task, state = "box_stacking", "111100000"
    scene = PlanningScene(task)
    motion = lower_action(scene, poses_for_state(task, state), Action(3, 4), scene.home)
    sim = Simulation(task)
    sim.reset(poses_for_state(task, state), scene.home)
    t0 = sim.context.get_time()
    outcome = sim.run(motion.trajectory)
    assert outcome.state == "111010000"
    traj = motion.trajectory
    for k in range(0, len(traj.t), 97):
        assert np.allclose(sim.commanded.value(t0 + traj.t[k]).ravel()[:7], traj.q[k], atol=1e-9)


def test_the_yaml_writer_reads_back_as_written():
    """The ROS 2 files' own YAML writer against PyYAML's reader: tiny floats (YAML 1.1 needs their point),
    words YAML reads as booleans, quotes, nesting."""
    import yaml
    from tamp.export import yaml_text
    doc = {"format": "visual-tamp: v1", "n": 3, "tiny": [1e-06, -1e-05, 1e20, 0.1, -0.0, 2.0], "empty": [], "none": {},
           "y": "on", "no": True, "nothing": None, "1st": 2,
           "steps": [{"kind": "grasp", "goal": {"points": [{"positions": [0.1, 1e-9], "effort": []}]}},
                     {"kind": "move", "segments": ["lift", "place"]}],
           "nested": [[1, 2], [3]], "text": "é\n\"quoted\""}
    assert yaml.safe_load(yaml_text(doc)) == doc
    assert "1.0e-06" in yaml_text(doc)


def test_the_simulated_command_follows_the_samples_and_their_rates():
    """The system the simulated arm tracks: samples and rates at their times, linear between, the ends'
    outside, and a new command seen at once at an unchanged time (Drake caches outputs per time)."""
    from tamp.simulate import SampledCommand
    command = SampledCommand(2)
    context = command.system.CreateDefaultContext()
    port = command.system.get_output_port()
    command.follow(np.array([0.0, 1.0]), np.array([[0.0, 1.0], [2.0, 4.0]]), np.array([[1.0, 3.0], [2.0, 2.0]]))
    for t, expected in [(0.0, [0, 2, 1, 2]), (0.5, [0.5, 3, 2, 2]), (1.0, [1, 4, 3, 2]), (5.0, [1, 4, 3, 2]),
                        (-1.0, [0, 2, 1, 2])]:
        context.SetTime(t)
        assert np.allclose(port.Eval(context), expected), t
    command.hold(np.array([7.0, 8.0]))
    context.SetTime(context.get_time())
    assert np.allclose(port.Eval(context), [7, 8, 0, 0]) and np.allclose(command.value(3.0).ravel(), [7, 8])


class _Walls:
    """A stand-in scene whose obstacle is a box in joint space: path_free_dense samples each segment finely."""

    def __init__(self, low2, high2):
        self.low = np.r_[0.68, low2, [-1.0] * 5]
        self.high = np.r_[0.69, high2, [1.0] * 5]

    def path_free_dense(self, path, step: float = 0.0005) -> bool:
        path = [np.asarray(q, float) for q in path]
        for qa, qb in zip(path[:-1], path[1:]):
            for t in np.linspace(0, 1, int(np.ceil(np.max(np.abs(qb - qa)) / step)) + 1):
                q = qa + (qb - qa) * t
                if np.all(q >= self.low) and np.all(q <= self.high):
                    return False
        return True


def test_free_curves_checks_what_the_arm_runs_a_spline_or_where_it_touches_the_segments():
    """A gentle zigzag runs as one spline, which near joint 1 = 0.685 bulges ~1.1e-3 rad above its straight
    segments (at joint 2 ~ 2.3e-3 against ~3.4e-3).  An obstacle on the segments only leaves the spline; one on
    the spline only makes the arm run the segments; one on both refuses the path."""
    from tamp.motion import free_curves
    from tamp.timing import path_curves
    zigzag = [np.r_[x, y, np.zeros(5)] for x, y in ((0, 0), (0.2, 0.004), (0.4, 0), (0.6, 0.004), (0.8, 0))]
    on_segments = free_curves(_Walls(0.0021, 0.0026), path_curves(zigzag))
    assert on_segments is not None and len(on_segments) == 1 and not on_segments[0].straight
    on_spline = free_curves(_Walls(0.0031, 0.0037), path_curves(zigzag))
    assert on_spline is not None and len(on_spline) == 4 and all(c.straight for c in on_spline)
    assert free_curves(_Walls(0.002, 0.004), path_curves(zigzag)) is None
    assert len(free_curves(_Walls(0.1, 0.2), path_curves(zigzag))) == 1       # nothing in the way


def test_the_carry_caps_gradient_is_numpys():
    """The TCP caps' finite differences (tamp.timing._gradient, written out for speed) are numpy's gradient."""
    rng = np.random.default_rng(2)
    for n in (2, 3, 13, 40):
        x = np.cumsum(rng.uniform(0.01, 0.2, n))
        f = rng.normal(size=(n, 3))
        assert np.allclose(_gradient(f, x), np.gradient(f, x, axis=0), rtol=1e-10, atol=1e-10)
