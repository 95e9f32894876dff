"""The paper's dataset families: each one a `collect` configuration, and `_aug1` for its augmented table.

One place for the CLI's `grid` and every benchmark that names a family (benchmarks/families.py prints a
family's collect flags for the shell scripts).
"""
from __future__ import annotations

from core.errors import BadInput

# name: `cli.py collect` flags (the family's task, views and distractors)
FAMILIES = {
    "bm_t": ["--task", "box_manipulation", "--views", "top"],
    "bm_s": ["--task", "box_manipulation", "--views", "side"],
    "bm_st": ["--task", "box_manipulation", "--views", "top,side"],
    "bs_f": ["--task", "box_stacking", "--views", "front"],
    "bs_d": ["--task", "box_stacking", "--views", "front,left,right", "--different-views"],
    "sa_0d": ["--task", "shelf_arrangement", "--views", "front", "--distractors", "0"],
    "sa_5d": ["--task", "shelf_arrangement", "--views", "front", "--distractors", "5"],
}
AUGMENTED = "_aug1"         # the paper's augmented tables: the same dataset, one augmented tuple a similar pair


def split_name(name: str) -> tuple[str, int]:
    """'bs_f_aug1' -> ('bs_f', 1): the dataset family and the augmentation its table trains with."""
    if name.endswith(AUGMENTED) and name[:-len(AUGMENTED)] in FAMILIES:
        return name[:-len(AUGMENTED)], 1
    if name in FAMILIES:
        return name, 0
    known = ", ".join(list(FAMILIES) + [f + AUGMENTED for f in FAMILIES])
    raise BadInput(f"unknown family {name!r}: one of {known}", "families")


def collect_settings(family: str) -> dict:
    """A family's CollectConfig fields (task, views, different_views, distractors)."""
    flags = FAMILIES[family]
    settings = {"task": flags[flags.index("--task") + 1],
                "views": tuple(flags[flags.index("--views") + 1].split(",")),
                "different_views": "--different-views" in flags, "distractors": 0}
    if "--distractors" in flags:
        settings["distractors"] = int(flags[flags.index("--distractors") + 1])
    return settings
