"""The paper's dataset families, as `cli.py collect` flags: one place for every benchmark that names them.

    .venv/bin/python benchmarks/families.py FAMILY      # prints that family's collect flags
"""
import sys

FAMILIES = {
    "bm_t": ["--task", "box_manipulation", "--views", "top"],
    "bm_s": ["--task", "box_manipulation", "--views", "side"],
    "bm_st": ["--task", "box_manipulation", "--views", "top,side"],
    "bs_f": ["--task", "box_stacking", "--views", "front"],
    "bs_d": ["--task", "box_stacking", "--views", "front,left,right", "--different-views"],
    "sa_0d": ["--task", "shelf_arrangement", "--views", "front", "--distractors", "0"],
    "sa_5d": ["--task", "shelf_arrangement", "--views", "front", "--distractors", "5"],
}

if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] not in FAMILIES:
        sys.exit(f"usage: families.py {{{','.join(FAMILIES)}}}")
    print(" ".join(FAMILIES[sys.argv[1]]))
