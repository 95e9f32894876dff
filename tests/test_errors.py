"""The exit-code table: 0 success, 1 internal error, 2 bad input or refusal, 3 a failed verdict."""
import cli
from core.errors import EXIT_CODES, BadInput, Refused, exit_code, verdict_exit_code
from learning.dataset import BadDataset
from learning.run import BadRun
from pipeline.observation import BadImage
from scenes.rules import BadState


def test_the_table():
    assert EXIT_CODES == {"success": 0, "internal_error": 1, "bad_input": 2, "failed_verdict": 3, "interrupted": 130}
    assert exit_code(None) == 0 and exit_code(RuntimeError("bug")) == 1 and exit_code(KeyboardInterrupt()) == 130
    for error in (BadInput("x"), Refused("x"), BadState("x"), BadDataset("x"), BadRun("x"), BadImage("x")):
        assert exit_code(error) == 2, type(error)
    assert verdict_exit_code(True) == 0 and verdict_exit_code(False) == 3


def test_the_cli_maps_errors_through_the_table(monkeypatch, capsys):
    def boom(args):
        raise RuntimeError("a bug")
    monkeypatch.setattr(cli, "cmd_tasks", boom)       # the parser binds commands when main() builds it
    assert cli.main(["tasks"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("internal error: RuntimeError: a bug") and len(err.strip().splitlines()) == 1
    assert cli.main(["render", "--task", "nope", "--state", "1", "--out", "x.png"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_an_execution_whose_verdict_fails_exits_3(tmp_path, capsys):
    code = cli.main(["execute", "--task", "box_manipulation", "--start-state", "110100100", "--actions", "1-2",
                     "--fault", "fingers-stay-open", "--no-html", "--out", str(tmp_path / "x"), "--json"])
    import json
    doc = json.loads(capsys.readouterr().out)
    assert code == 3 and doc["simulation"]["success"] is False and (tmp_path / "x" / "trajectory.json").exists()


def test_a_negative_seed_is_bad_input_before_any_work(tmp_path, capsys):
    out = tmp_path / "s.png"
    assert cli.main(["render", "--task", "box_stacking", "--state", "111100000", "--seed", "-5", "--out", str(out)]) == 2
    assert "--seed" in capsys.readouterr().err and not out.exists()


def test_identical_start_and_goal_is_a_zero_action_success(tmp_path, capsys):
    import json
    image = tmp_path / "s.png"
    assert cli.main(["render", "--task", "box_manipulation", "--state", "110100100", "--out", str(image)]) == 0
    capsys.readouterr()
    code = cli.main(["plan", "--start", str(image), "--goal", str(image), "--no-html", "--out", str(tmp_path / "p"),
                     "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["actions"] == [] and doc["verdict"] == "success"
    assert doc["simulation"]["final_state"] == "110100100" and doc["final_observation"]["in_goal_node"]


def test_a_path_the_system_will_not_use_is_bad_input(tmp_path, capsys):
    import errno
    assert exit_code(OSError(errno.ENAMETOOLONG, "File name too long")) == 2
    assert exit_code(OSError(errno.EIO, "I/O error")) == 1          # the disk failing is not the user's input
    code = cli.main(["plan", "--start", "x" * 300 + ".png", "--goal", "g.png", "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert code == 2 and "File name too long" in err and len(err.strip().splitlines()) == 1, err


def test_every_command_prints_its_help(capsys):
    """A help text is formatted by argparse with %: one stray % in a default's description broke `train --help`."""
    commands = cli.build_parser()._subparsers._group_actions[0].choices
    assert "train" in commands
    for name in commands:
        assert cli.main([name, "--help"]) == 0, name
        assert capsys.readouterr().out.startswith(f"usage: cli.py {name}"), name
