"""Summarise a py-spy raw profile: where the time goes, by our functions and by the packages imported.

    .venv/bin/py-spy record -r 250 -f raw -o prof.txt -- .venv/bin/python cli.py plan ...
    .venv/bin/python benchmarks/profile_summary.py prof.txt [--top 20]

Prints Markdown: the share of samples under each of our functions (inclusive, the innermost three of our
frames as the call path), under each package's import, and the leaf functions that spend the time.
"""
from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

OUR_FOLDERS = ("core/", "scenes/", "learning/", "tamp/", "pipeline/", "benchmarks/", "cli.py")


def _where(frame: str) -> tuple[str, str]:
    """(function, file) of one py-spy frame 'function (file:line)'."""
    name, _, rest = frame.partition(" (")
    return name, rest.rsplit(":", 1)[0]


def _ours(path: str) -> bool:
    return "site-packages" not in path and not path.startswith("<") and any(k in path for k in OUR_FOLDERS)


def summarise(path: Path, top: int) -> str:
    calls, imports, leaves, total = Counter(), Counter(), Counter(), 0
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack:
            continue
        n = int(count)
        total += n
        frames = [_where(f) for f in stack.split(";")]
        ours = [f"{name} ({Path(file).name})" for name, file in frames if _ours(file)]
        calls[" > ".join(ours[-3:]) or "(outside our code)"] += n
        module = next((file.split("site-packages/")[-1].split("/")[0] for name, file in frames
                       if name == "<module>" and not _ours(file) and not file.startswith("<")), None)
        if module:
            imports[module] += n
        name, file = frames[-1]
        leaves[f"{name} ({file.split('site-packages/')[-1]})"] += n
    out = [f"{total} samples ({path.name})", "", "| share | our call path (innermost three) |", "|---|---|"]
    out += [f"| {100 * n / total:.1f} % | {k} |" for k, n in calls.most_common(top)]
    out += ["", "| share | importing package |", "|---|---|"]
    out += [f"| {100 * n / total:.1f} % | {k} |" for k, n in imports.most_common(top)]
    out += ["", "| share | leaf function |", "|---|---|"]
    out += [f"| {100 * n / total:.1f} % | {k} |" for k, n in leaves.most_common(top)]
    return "\n".join(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profile", type=Path)
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args()
    print(summarise(args.profile, args.top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
