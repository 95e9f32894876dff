"""How an image is read as a roadmap node: the nearest node, its margin and radius, and, where the run has an
occupancy head, the cells it reads, which can name the node (`settle`).  `plan` reads its two images so, and
`evaluate --reader head` its holdout queries, so that the figure is the rule's."""
from __future__ import annotations

import numpy as np

from core import defaults
from learning.run import Run


def read_images(run: Run, z: np.ndarray, rgbs: list) -> list[dict]:
    """Each image's nearest node, its distance and radius, how clearly it reads as that node (margin), and, where
    the run has an occupancy head, the cells it reads, how sure it is, and the nearest node whose believed state
    those cells are (`cells_node`, -1 where none is)."""
    from learning.occupancy import read_cells
    from learning.roadmap import margin_between
    cells, sure = read_cells(run.occupancy, rgbs) if run.occupancy else (None, None)
    believed = np.array([n["believed_state"] or "" for n in run.nodes])
    readings = []
    for k, zk in enumerate(z):
        (node, dist), (_, second_dist) = run.roadmap.nearest_two(zk)
        reading = {"node": node, "distance": dist, "radius": float(run.roadmap.radius[node]),
                   "margin": margin_between(dist, second_dist), "read_by": "roadmap"}
        if cells is not None:
            reading |= {"cells": cells[k], "cell_confidence": round(float(sure[k]), 4)} | \
                _cells_node(run, zk, believed == cells[k])
        readings.append(reading)
    return readings


def _cells_node(run: Run, zk: np.ndarray, matches: np.ndarray) -> dict:
    """The nearest of the nodes whose believed state the cells read (`matches`), with its distance and radius."""
    from learning.roadmap import distances
    if not matches.any():
        return {"cells_node": -1, "cells_distance": float("inf"), "cells_radius": 0.0}
    d = distances(np.asarray(zk, np.float64)[None, :], run.roadmap.centers, run.roadmap.metric)[0]
    k = int(np.where(matches, d, np.inf).argmin())
    return {"cells_node": k, "cells_distance": float(d[k]), "cells_radius": float(run.roadmap.radius[k])}


def sure(reading: dict) -> bool:
    """The head is sure of the cells it read: every cell's p within 0.25 of 0 or 1 (MIN_CELL_CONFIDENCE)."""
    return "cells" in reading and reading["cell_confidence"] >= defaults.MIN_CELL_CONFIDENCE


def settle(reading: dict, believed: list) -> str:
    """Which node an image shows: "first" (its nearest), "near" (its nearest, lying beyond that node's radius
    but within CELLS_RADIUS_REACH of it, where a sure head reads that node's state), "other" (another node, the
    nearest whose believed state a sure head reads, within CELLS_RADIUS_REACH of its radius), or a refusal
    ("margin": about as near two nodes and the cells do not say which; "cells": a sure head reads a state no
    node within reach has).

    Without an occupancy head, or where it is not sure, only the roadmap decides: the radius, and the margin
    (at least MIN_READING_MARGIN).  A head is sure when every cell's p lies within 0.25 of 0 or 1; its word
    then settles the node, except at an undetermined nearest node it cannot contradict.  Chosen on val
    (core.defaults.MIN_CELL_CONFIDENCE, CELLS_RADIUS_REACH)."""
    first, margin = reading["node"], reading["margin"]
    within = reading["distance"] <= reading["radius"]
    clear = margin >= defaults.MIN_READING_MARGIN
    if not sure(reading) or (believed[first] is None and within and clear):
        return "first" if clear or not within else "margin"     # beyond the radius the roadmap refuses it
    match = reading["cells_node"]
    if match < 0 or reading["cells_distance"] > defaults.CELLS_RADIUS_REACH * reading["cells_radius"]:
        return "first" if not within else "cells" if clear else "margin"
    if match == first:
        return "first" if within else "near"
    return "other"


def settled(reading: dict, verdict: str, believed: list) -> dict:
    """What a reading becomes by `settle`'s verdict (not a refusal): its node, distance and radius where the
    verdict moves it, the reach of that radius, and how it was read (`read_by`)."""
    if verdict == "other":
        return {"node": reading["cells_node"], "distance": reading["cells_distance"],
                "radius": reading["cells_radius"], "reach": defaults.CELLS_RADIUS_REACH,
                "read_by": f"cells (the nearest node of their state, within {defaults.CELLS_RADIUS_REACH:g}x its radius)"}
    if verdict == "near":
        return {"reach": defaults.CELLS_RADIUS_REACH,
                "read_by": f"cells (within {defaults.CELLS_RADIUS_REACH:g}x its node's radius)"}
    if "cells" in reading and reading["cells"] == believed[reading["node"]]:
        return {"read_by": "roadmap and cells"}
    return {"read_by": "roadmap"}


def settled_readings(readings: list[dict], believed: list) -> list[dict | None]:
    """Each reading as `settle` leaves it (its node, distance, radius and reach), or None where the rule refuses
    it (the margin, the cells); an image beyond its node's radius x reach is the roadmap's own refusal."""
    out = []
    for reading in readings:
        verdict = settle(reading, believed)
        out.append(None if verdict in ("margin", "cells") else {**reading, **settled(reading, verdict, believed)})
    return out
