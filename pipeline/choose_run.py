"""Which run plans a pair of images: the one asked for, or the shipped default whose task the images show.

The task is recognised from the pixels: each run keeps signatures of its
training images (`RUN/appearance.npz`, learning/nodes.py) and an image
belongs to the task whose training images it lies nearest, if it lies
within their own spread at all.  A roadmap's radius alone lets some
pictures through (an encoder maps every image somewhere); the scenes
themselves differ plainly.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from core import defaults
from core.defaults import APPEARANCE_MARGIN, BLANK_STD
from core.errors import Refused
from learning.run import Run
from learning.run import load_planning_run as _load
from pipeline.observation import Observation
from scenes.rules import get_task

DEFAULTS_DIR = Path(__file__).resolve().parents[1] / "models"

_RUNS: dict = {}            # path -> (config.json mtime, Run): a process plans many times from one run


def default_run(task: str) -> Path:
    return DEFAULTS_DIR / task


def shipped_defaults() -> list[Path]:
    return [f for f in sorted(DEFAULTS_DIR.iterdir()) if (f / "config.json").exists()] if DEFAULTS_DIR.exists() else []


def load_planning_run(path: str | Path) -> Run:
    """`learning.run.load_planning_run`, cached per process while the run's config.json is unchanged."""
    path = Path(path)
    try:
        stamp = (path / "config.json").stat().st_mtime_ns
    except OSError:
        stamp = None
    key = str(path.resolve())
    cached = _RUNS.get(key)
    if cached is not None and stamp is not None and cached[0] == stamp:
        return cached[1]
    loaded = _load(path)
    _RUNS[key] = (stamp, loaded)
    return loaded


def _appearance_reach(run: Run) -> float:
    """How far from its nearest neighbour a training image of this run can lie (leave one out, max)."""
    if run.appearance_reach is None:            # a run written before appearance.npz kept it
        from learning.nodes import layout_reach
        run.appearance_reach = layout_reach(run.appearance)
    return run.appearance_reach


def recognise_task(obs: Observation, runs: list[Run], role: str) -> str:
    """The task whose training images the observation's layout is nearest to (signatures, pixels).

    Refuses a flat (blank) image or one farther from every task's images than
    their own spread (noise, another world); `role` ("start"/"goal") names it.
    A box-manipulation side view can lie about as near the box-stacking images
    as its own: when two tasks' layouts lie within core.defaults.TASK_TIE of
    each other, both within their spread, the colours decide (the boxes are the
    same colours, the rest of the two scenes is not), and where they do not
    plainly, the image is refused.
    """
    import cv2
    grey = cv2.cvtColor(np.ascontiguousarray(obs.rgb), cv2.COLOR_RGB2GRAY)
    if float(grey.std()) < BLANK_STD:
        raise Refused(f"{role} image {obs.path} is blank (uniform): it shows no scene")
    return decide_task(task_evidence(obs, runs), runs, f"{role} image {obs.path}")


def task_evidence(obs: Observation, runs: list[Run]) -> dict:
    """Per run: the nearest training image's layout distance, whether that lies within the run's spread, and
    the nearest colour distance as a share of the run's colour reach (None for a run without colours)."""
    from learning.nodes import signature, signature_distances
    sig = signature(obs.rgb)[None, :]
    layout = np.array([float(signature_distances(run.appearance, sig).min()) for run in runs])
    return {"layout": layout,
            "known": layout <= np.array([_appearance_reach(run) for run in runs]) * APPEARANCE_MARGIN,
            "colour": [None if run.colours is None else _nearest_colours(run, obs.rgb) / _colour_reach(run)[0]
                       for run in runs]}


def decide_task(evidence: dict, runs: list[Run], what: str) -> str:
    """recognise_task's rule on `task_evidence`; `what` names the image in a refusal."""
    layout, colour = evidence["layout"], evidence["colour"]
    tied = np.flatnonzero(evidence["known"] & (layout <= defaults.TASK_TIE * layout.min()))
    if len(tied) == 0:
        raise Refused(f"{what} looks like none of the scenes the models know "
                      f"(no training image of any task is as far from it)")
    if len(tied) == 1 or any(colour[k] is None for k in tied):      # runs written before colour signatures
        return runs[tied[np.argmin(layout[tied])]].task
    order = sorted(tied, key=lambda k: colour[k])
    if colour[order[1]] < defaults.TASK_COLOUR_RATIO * max(colour[order[0]], 1e-9):
        raise Refused(f"{what} could show {runs[order[0]].task} or {runs[order[1]].task}: neither their "
                      f"layouts nor their colours tell them apart")
    return runs[order[0]].task


GREY_CHROMA = 3     # grey levels: an image whose pixels almost all have R, G and B this close is greyscale


def _nearest_colours(run: Run, rgb: np.ndarray) -> float:
    """The squared colour distance from `rgb` to the run's nearest training image (colour signatures)."""
    from learning.nodes import colour_signature
    return float(((run.colours - colour_signature(rgb)[None, :]) ** 2).sum(1).min())


def _colour_reach(run: Run) -> tuple[float, float]:
    """How far from its nearest neighbour a training image's colours lie (leave one out): the farthest, and
    the COLOUR_FLOOR_QUANTILE of them (an ordinary picture's distance)."""
    if run.colour_reach is None:                # a run written before appearance.npz kept it
        from learning.nodes import colour_reaches
        run.colour_reach = colour_reaches(run.colours)
    return run.colour_reach


def check_colours(obs: Observation, run: Run, role: str) -> None:
    """Refuse a picture whose colours are unlike every training image's (greyscale, swapped channels, a hue
    shift): the encoder may map it to another state, and with confidence."""
    rgb = obs.rgb.astype(np.int16)
    chroma = np.maximum(np.abs(rgb[..., 0] - rgb[..., 1]), np.abs(rgb[..., 1] - rgb[..., 2]))
    if float(np.percentile(chroma, 99.5)) <= GREY_CHROMA:
        raise Refused(f"{role} image {obs.path} is greyscale: the model reads colour images and cannot tell "
                      f"this scene's state with confidence")
    if run.colours is None:         # a run written before colour signatures were kept
        return
    own = _nearest_colours(run, obs.rgb)
    reach, floor = _colour_reach(run)
    if own > reach * defaults.COLOUR_MARGIN:
        raise Refused(f"{role} image {obs.path} has colours unlike every training image of {run.task}: the model "
                      f"cannot read it with confidence")
    # Relative to itself: a picture that looks much more like the training images with its red and blue
    # swapped back, or its hues turned back, is most likely a swapped or hue-shifted one.
    for undo, what in ((_swap_red_blue, "red and blue swapped"), (lambda x: _turn_hue(x, 30), "hues turned"),
                       (lambda x: _turn_hue(x, -30), "hues turned")):
        if own > floor and own > COLOUR_RATIO * _nearest_colours(run, undo(obs.rgb)):
            raise Refused(f"{role} image {obs.path} looks like a {run.task} scene with its colours changed "
                          f"({what}?): the model cannot read it with confidence")


# Chosen on the validation splits of the defaults' datasets (120 images a task; benchmarks/colour_check.py):
# no render, JPEG 70 or 0.8-exposure copy refused, 0-2 % of noise-sigma-8 copies; 98-100 % of red-blue swaps
# and 86-100 % of +-30 degree hue turns refused (docs/results.md).
COLOUR_RATIO = 3.0              # the undone picture must be this much nearer the training images, and the
                                # picture itself farther than learning.nodes.COLOUR_FLOOR_QUANTILE of them are


def _swap_red_blue(rgb: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(rgb[:, :, ::-1])


def _turn_hue(rgb: np.ndarray, degrees: int) -> np.ndarray:
    import cv2
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
    hsv[:, :, 0] = ((hsv[:, :, 0].astype(np.int16) + degrees // 2) % 180).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def _other_task_check(chosen: Run, start: Observation, goal: Observation) -> None:
    """Refuse an image that looks like another task's scene more than like this run's."""
    runs = [chosen] + [r for r in (load_planning_run(f) for f in shipped_defaults()) if r.task != chosen.task]
    if len(runs) < 2:
        return
    for obs, role in ((start, "start"), (goal, "goal")):
        seen = recognise_task(obs, runs, role)
        if seen != chosen.task:
            raise Refused(f"{role} image {obs.path} looks like a {seen} scene, not {chosen.task}")


def choose_run(start: Observation, goal: Observation, task: str | None, run: str | Path | None,
               notes: list) -> Run:
    """The run given, else the shipped default of the task given, else of the task both images show."""
    if run is not None:
        chosen = load_planning_run(run)
        if task is not None and task != chosen.task:
            raise Refused(f"run {run} is a {chosen.task} model, not {task}")
    elif task is not None:
        get_task(task)
        if not (default_run(task) / "config.json").exists():
            raise Refused(f"no shipped default run for {task} (models/{task}); give a run folder")
        chosen = load_planning_run(default_run(task))
    else:
        runs = [load_planning_run(folder) for folder in shipped_defaults()]
        if not runs:
            raise Refused("no shipped default runs found (models/); give a run folder")
        seen = [recognise_task(start, runs, "start"), recognise_task(goal, runs, "goal")]
        if seen[0] != seen[1]:
            raise Refused(f"start and goal show different tasks ({seen[0]} and {seen[1]})")
        chosen = next(r for r in runs if r.task == seen[0])
        notes.append(f"recognised task {chosen.task}: using the shipped default run {chosen.path.name}")
    if run is not None or task is not None:
        _other_task_check(chosen, start, goal)
    for obs, role in ((start, "start"), (goal, "goal")):
        check_colours(obs, chosen, role)
    return chosen
