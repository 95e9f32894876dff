import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session")
def renderers():
    """One Drake world per task, built once for the whole test session."""
    from scenes.observe import Renderer
    cache = {}

    def get(task):
        if task not in cache:
            cache[task] = Renderer(task)
        return cache[task]
    return get


def run_cli(*args, cwd=ROOT, timeout=600):
    """Run `python cli.py ARGS`; returns CompletedProcess with text output."""
    return subprocess.run([sys.executable, str(ROOT / "cli.py"), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env={**os.environ, "PYTHONPATH": str(ROOT)})


def message_lines(stderr: str) -> list[str]:
    """stderr without the progress a slow command shows (its status lines end in ' ...'): what it said."""
    return [line for line in stderr.strip().splitlines() if line.strip() and not line.rstrip().endswith(" ...")]
