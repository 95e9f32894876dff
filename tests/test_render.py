"""Rendering: determinism, variation, object placement, PNG text chunks."""
import json

import numpy as np
import pytest

from conftest import run_cli
from scenes.images import read_png_text, read_rgb
from scenes.layout import get_layout, state_from_positions
from scenes.observe import object_poses, render_seeded, sample_factors
from scenes.rules import get_task
from scenes.world import N_LIGHT_RIGS, PALETTE_SIZE

CASES = [("box_manipulation", "110100100", "top"), ("box_manipulation", "000011011", "side"),
         ("box_stacking", "110100100", "front"), ("box_stacking", "111100000", "left"),
         ("box_stacking", "011011000", "right"), ("shelf_arrangement", "10100110", "front")]


@pytest.mark.parametrize("task,state,view", CASES)
def test_same_seed_same_pixels_other_seed_other_image(renderers, task, state, view):
    r = renderers(task)
    a, _ = render_seeded(r, state, view, seed=5, distractors=5 if task == "shelf_arrangement" else 0, size=96)
    b, _ = render_seeded(r, state, view, seed=6, distractors=5 if task == "shelf_arrangement" else 0, size=96)
    render_seeded(r, get_task(task).states()[0], view, seed=99, size=96)   # something else in between
    a2, _ = render_seeded(r, state, view, seed=5, distractors=5 if task == "shelf_arrangement" else 0, size=96)
    assert a.shape == (96, 96, 3) and a.dtype == np.uint8
    assert np.array_equal(a, a2)
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 4.0     # visibly different image of the same state
    assert a.std() > 10                                             # not a blank frame


def test_different_states_render_differently(renderers):
    r = renderers("box_manipulation")
    f = sample_factors("box_manipulation", "110100100", "top", np.random.default_rng(1))
    a = r.render("110100100", f, 96)
    f2 = sample_factors("box_manipulation", "000001111", "top", np.random.default_rng(1))
    b = r.render("000001111", f2, 96)
    assert np.abs(a.astype(int) - b.astype(int)).max() > 100


@pytest.mark.parametrize("task", ["box_manipulation", "box_stacking", "shelf_arrangement"])
def test_objects_stand_in_their_cells_and_identities_shuffle(task):
    rules = get_task(task)
    orders = set()
    for seed, state in enumerate(rules.states()[:40]):
        f = sample_factors(task, state, get_layout(task).cameras and list(get_layout(task).cameras)[0],
                           np.random.default_rng(seed), distractors=5)
        poses = object_poses(task, state, f)
        assert len(poses) == 4 and len({obj for obj, _ in poses}) == 4
        assert state_from_positions(task, [X.translation() for _, X in poses]) == state
        orders.add(tuple(f.object_order))
    assert len(orders) > 10


def test_factors_vary_as_documented():
    fs = [sample_factors("shelf_arrangement", "10100110", "front", np.random.default_rng(s), distractors=5)
          for s in range(300)]
    present = np.mean([d is not None for f in fs for d in f.distractors])
    assert 0.7 < present < 0.9                                 # each distractor with p = 0.8
    assert 0.03 < np.mean([f.blur_sigma > 0 for f in fs]) < 0.2
    assert len({f.rig for f in fs}) == N_LIGHT_RIGS and len({f.table for f in fs}) == PALETTE_SIZE
    assert {s for f in fs for s in f.shelf_side if s} == {-1, 1}
    side = [sample_factors("box_manipulation", "110100100", "side", np.random.default_rng(s)) for s in range(20)]
    assert all(any(c is not None for c in f.clutter) for f in side)
    top = sample_factors("box_manipulation", "110100100", "top", np.random.default_rng(0))
    assert top.clutter == []


def test_render_cli_writes_png_with_state_chunks(tmp_path):
    out = tmp_path / "s.png"
    r = run_cli("render", "--task", "box_stacking", "--state", "110100100", "--view", "left", "--seed", "3",
                "--size", "80", "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["state"] == "110100100"
    text = read_png_text(out)
    assert (text["task"], text["state"], text["view"], text["seed"]) == ("box_stacking", "110100100", "left", "3")
    assert read_rgb(out).shape == (80, 80, 3)


def test_a_wider_frame_shows_more_at_the_sides_and_its_centre_square_is_the_square_render(renderers):
    """`render --width W --height H`: the same vertical field of view, so the centre H x H crop is the scene
    the H x H render shows (the rule `plan` reads a non-square frame by)."""
    from scenes.observe import render_seeded
    r = renderers("box_stacking")
    square, _ = render_seeded(r, "110100100", "front", 4, size=120)
    wide, _ = render_seeded(r, "110100100", "front", 4, size=120, width=160)
    assert wide.shape == (120, 160, 3)
    centre = wide[:, 20:140].astype(float)
    assert np.abs(centre - square).mean() < 2.0
    assert np.abs(wide[:, :120].astype(float) - square).mean() > 5.0


def test_tasks_cli_json():
    r = run_cli("tasks", "--json")
    assert r.returncode == 0
    rows = {t["name"]: t for t in json.loads(r.stdout)["tasks"]}
    assert rows["shelf_arrangement"]["transitions"] == 320 and rows["box_stacking"]["views"] == ["front", "left", "right"]


def _inside(point, part, tol=1e-6) -> bool:
    """`point` (object frame) lies in the primitive `part` (Box, Cylinder, Sphere or Capsule), to 1 um (meshes
    are written to 8 digits)."""
    from pydrake.geometry import Box, Capsule, Cylinder, Sphere
    x, y, z = part.X_BG.inverse().multiply(point)
    g = part.shape
    if isinstance(g, Box):
        return abs(x) <= g.width() / 2 + tol and abs(y) <= g.depth() / 2 + tol and abs(z) <= g.height() / 2 + tol
    if isinstance(g, Cylinder):
        return np.hypot(x, y) <= g.radius() + tol and abs(z) <= g.length() / 2 + tol
    if isinstance(g, Sphere):
        return np.linalg.norm([x, y, z]) <= g.radius() + tol
    assert isinstance(g, Capsule)
    return np.linalg.norm([x, y, z - np.clip(z, -g.length() / 2, g.length() / 2)]) <= g.radius() + tol


def test_the_planners_object_shapes_hold_every_colliding_part_of_the_simulated_object():
    """The planner checks each object with fewer, analytic parts (adding a shape costs milliseconds); they must
    contain the simulation's collision geometry, so a motion free for the planner is free for the physics."""
    import trimesh
    from pydrake.geometry import Convex, Mesh
    from scenes.rules import TASKS
    from scenes.shapes import _trimesh_of, shape_parts
    for task in TASKS:
        for spec in get_layout(task).objects:
            planner = [p for p in shape_parts(spec, analytic_feet=True) if p.collision]
            for part in (p for p in shape_parts(spec) if p.collision):
                if isinstance(part.shape, (Convex, Mesh)):
                    points = trimesh.load(str(part.shape.source().path()), force="mesh").vertices
                    points = [part.X_BG.multiply(v) for v in points]
                else:
                    points = _trimesh_of(part).vertices
                outside = [v for v in points if not any(_inside(v, q) for q in planner
                                                        if not isinstance(q.shape, (Convex, Mesh)))]
                convex = [q for q in planner if isinstance(q.shape, Convex)]
                if outside and convex:      # the bowl's hull is shared as it is: the same file
                    assert any(q.shape.source().path() == part.shape.source().path() for q in convex), spec.name
                    continue
                assert not outside, f"{task} {spec.name}: {len(outside)} points of a colliding part lie outside"
            assert len(planner) <= len([p for p in shape_parts(spec) if p.collision])


def test_round_objects_stand_on_a_thin_foot_and_look_whole():
    """Only the foot touches the support (cheap contact); the fingers squeeze the fine body; the look is one cylinder."""
    from pydrake.geometry import Convex, Cylinder
    from scenes.shapes import FOOT_HEIGHT_M, FOOT_LIFT_M, shape_parts
    layout = get_layout("shelf_arrangement")
    for spec in layout.objects:
        parts = shape_parts(spec)
        collision = [p for p in parts if p.collision]
        feet = [p for p in collision if p.foot]
        assert all(isinstance(p.shape, Convex) and p.X_BG.translation()[2] == 0.0
                   and "foot" in str(p.shape.source().path()) for p in feet), spec.name
        assert len(feet) == 1, spec.name
        rest = [p for p in collision if p not in feet]
        assert rest, spec.name
        for p in rest:            # every other collision part starts at or above the lift
            if isinstance(p.shape, Cylinder):
                assert p.X_BG.translation()[2] - p.shape.length() / 2 >= FOOT_LIFT_M - 1e-12
        assert FOOT_LIFT_M < FOOT_HEIGHT_M       # body and foot overlap: no gap to catch on
        if spec.kind != "bowl":
            body = next(p for p in parts if p.rgba is not None)
            assert not body.collision and isinstance(body.shape, Cylinder)
            assert abs(body.X_BG.translation()[2] - body.shape.length() / 2) < 1e-12     # drawn from the base


def test_a_renderer_of_the_first_rig_renders_as_the_full_one_under_that_rig(renderers):
    """plan's checks build one light rig only: its images must be the full renderer's under rig 0, and a
    rig it lacks must not be drawn."""
    from scenes.observe import Renderer
    one = Renderer("box_stacking", light_rig_count=1)
    full = renderers("box_stacking")
    a, fa = render_seeded(one, "110100100", "front", seed=3, size=96, rig=0)
    b, fb = render_seeded(full, "110100100", "front", seed=3, size=96, rig=0)
    assert fa.rig == fb.rig == 0 and np.array_equal(a, b)
    c, fc = render_seeded(full, "110100100", "front", seed=3, size=96, rig=1)
    assert fc.rig == 1 and np.abs(a.astype(int) - c.astype(int)).mean() > 1.0    # another rig lights it otherwise
    with pytest.raises(IndexError):
        one.render("110100100", fc, 96)
