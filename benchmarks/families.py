"""Print a dataset family's `cli.py collect` flags, for the shell scripts (the families: learning/families.py).

    .venv/bin/python benchmarks/families.py FAMILY
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learning.families import FAMILIES      # noqa: E402

if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] not in FAMILIES:
        sys.exit(f"usage: families.py {{{','.join(FAMILIES)}}}")
    print(" ".join(FAMILIES[sys.argv[1]]))
