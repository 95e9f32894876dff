"""The README starts with the two commands CI runs; every path the README and docs/ name exists."""
import re

from conftest import ROOT

TOP = ("core/", "scenes/", "learning/", "tamp/", "pipeline/", "models/", "benchmarks/", "tests/", "scripts/",
       "docs/", ".ci/")
ROOT_FILES = ("cli.py", "pyproject.toml", "README.md")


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


def _named_paths(doc):
    text = doc.read_text()
    for token in re.findall(r"`([^`\s]+)`", text):
        path = token.split("#")[0].rstrip(".,:;")
        path = re.sub(r"[:(].*$", "", path)                 # `tamp/lower.py:lower_action`, `f(...)`
        if path.startswith(TOP) or path in ROOT_FILES:
            yield token, ROOT / path
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if not target.startswith(("http://", "https://", "#")):
            yield target, (doc.parent / target.split("#")[0])


def test_every_path_named_in_the_readme_and_docs_exists():
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    assert len(docs) >= 5
    missing = [f"{doc.name}: {token}" for doc in docs for token, path in _named_paths(doc) if not path.exists()]
    assert not missing, missing


def test_the_readme_is_a_front_door():
    text = (ROOT / "README.md").read_text()
    assert len(text.encode()) <= 12 * 1024
    assert "DESIGN.md" not in text and "../shared" not in text
    for doc in (ROOT / "docs").glob("*.md"):
        assert "DESIGN.md" not in doc.read_text() and "../shared" not in doc.read_text(), doc.name
