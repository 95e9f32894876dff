"""The README starts with the two commands; CI runs the second one verbatim."""
from conftest import ROOT


def _first_block():
    text = (ROOT / "README.md").read_text()
    start = text.index("```")
    body = text[text.index("\n", start) + 1:]
    return [line for line in body[:body.index("```")].splitlines() if line.strip()]


def test_readme_starts_with_two_commands_and_ci_runs_the_test_one():
    commands = _first_block()
    assert len(commands) == 2
    assert "cli.py" in commands[0] and "pytest" in commands[1]
    assert "torch==2.13.0" in (ROOT / "pyproject.toml").read_text()
    assert commands[1] in (ROOT / ".ci" / "run").read_text()
