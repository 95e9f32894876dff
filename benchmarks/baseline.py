"""A benchmark beside a checkout of the code before (`--baseline DIR`): both codes task by task, one run right
after the other, the order alternating (ABBA), each run a fresh process of its own checkout and .venv.

This machine's speed drifts by 10-50 % between runs minutes apart, so two codes compare only in such pairs.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

WHO = ("now", "before")


def alternating(tasks: list[str], repeats: int):
    """(task, repeat, who) in running order: each repeat of a task runs both codes, the first of them alternating
    from one pair to the next (now-before, before-now, ...)."""
    for k, task in enumerate(tasks):
        for r in range(repeats):
            for who in WHO if (k + r) % 2 == 0 else WHO[::-1]:
                yield task, r, who


def run_script(code: Path, script: str, flags: list[str]) -> str:
    """The checkout `code`'s own copy of benchmarks/`script`, run with `flags` in a fresh process; its stdout."""
    return subprocess.run([str(code / ".venv/bin/python"), str(code / "benchmarks" / script), *flags], cwd=code,
                          check=True, stdout=subprocess.PIPE, text=True).stdout


def table_row(text: str, first: str) -> list[str]:
    """The cells of the Markdown table row in `text` whose first cell is `first`."""
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == first:
            return cells
    raise ValueError(f"no table row for {first!r} in the benchmark's output")
