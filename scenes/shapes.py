"""Geometry of task objects, distractors and clutter, attached to Drake bodies.

Each body's frame is at the centre of the object's base, so an object stands
in a cell when its frame is at the cell's position.  Bowls are
revolved meshes generated once into the cache (no downloads); the rest are
primitives.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenes.layout import ObjectSpec
from core.files import atomic_write
from scenes.panda import cache_root

SHAPES_VERSION = "3"


def _revolved_obj(name: str, profile: list[tuple[float, float]], sections: int = 48) -> Path:
    """Revolve a closed (radius, z) profile about z and cache it as an OBJ with normals."""
    key = "_".join(f"{r:.4f}-{z:.4f}" for r, z in profile) + ("" if sections == 48 else f"_s{sections}")
    digest = hashlib.sha1(key.encode()).hexdigest()[:10]
    out = cache_root() / f"shapes-v{SHAPES_VERSION}" / f"{name}_{digest}.obj"
    if not out.exists():
        import trimesh
        mesh = trimesh.creation.revolve(np.array(profile), sections=sections)
        atomic_write(out, mesh.export(file_type="obj", include_normals=True).encode())
    return out


# Round objects stand on a thin 8-sided foot (collision only; the body's own
# collision starts FOOT_LIFT_M above the base).  In the simulation every
# contact polygon on the support costs physics time, and a round body's fine
# pressure mesh (1 cm: ~60 polygons standing on the table, 142 for the bowl's
# 48-sided hull) is needed only where the fingers squeeze it; the foot stands
# on ~20.  The foot's flats lie within 2.4 mm of the base circle.
FOOT_HEIGHT_M = 0.003
FOOT_LIFT_M = 0.002
FOOT_SECTIONS = 8


def foot_mesh(radius: float) -> Path:
    return _revolved_obj("foot", [(0.0, 0.0), (radius, 0.0), (radius, FOOT_HEIGHT_M), (0.0, FOOT_HEIGHT_M)],
                         FOOT_SECTIONS)


def bowl_base_radius(rim_radius: float) -> float:
    return rim_radius * 0.45


def bowl_mesh(rim_radius: float, height: float) -> Path:
    t = 0.005
    base = bowl_base_radius(rim_radius)
    return _revolved_obj("bowl", [(0.0, 0.0), (base, 0.0), (rim_radius, height), (rim_radius - t, height),
                                  (base - t, t), (0.0, t)])


def bowl_hull_mesh(rim_radius: float, height: float) -> Path:
    """The bowl's convex hull from FOOT_LIFT_M up (it stands on its foot)."""
    base = bowl_base_radius(rim_radius)
    lifted = base + (rim_radius - base) * FOOT_LIFT_M / height
    return _revolved_obj("bowl_hull", [(0.0, FOOT_LIFT_M), (lifted, FOOT_LIFT_M), (rim_radius, height), (0.0, height)])


POT_LID_OVERHANG_M = 0.004     # a pot's lid stands out this far beyond its side


def widest_radius(spec: ObjectSpec) -> float:
    """How far a round object reaches from its axis, where a hand beside it could touch it (a pot's lid
    overhangs its side; a mug's handle points away from a hand that comes from the front)."""
    return spec.size[0] + (POT_LID_OVERHANG_M if spec.kind == "pot" else 0.0)


@dataclass
class Part:
    shape: object               # a pydrake.geometry Shape
    X_BG: object                # RigidTransform from the body frame
    rgba: tuple | None          # None: collision only
    collision: bool = True
    foot: bool = False          # what the object stands on (the simulation makes it the compliant part)


def shape_parts(spec: ObjectSpec, analytic_feet: bool = False) -> list[Part]:
    """The primitives (or meshes) that make up one object, as Parts.

    `analytic_feet`: for the motion planner's checker, where adding a shape costs milliseconds and objects are
    added at every stage: each 8-sided collision foot as the cylinder around it (a superset), and a round
    body with its foot as one cylinder (their exact union); only the bowl keeps a separate foot."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, Sphere
    from pydrake.math import RigidTransform

    def at(z, x=0.0, y=0.0):
        return RigidTransform([x, y, z])

    def foot(r):
        if analytic_feet:
            return Part(Cylinder(r, FOOT_HEIGHT_M), at(FOOT_HEIGHT_M / 2), None)
        return Part(Convex(str(foot_mesh(r))), at(0.0), None, foot=True)

    def standing(r, h, rgba):
        """A cylinder of radius r, height h from the base: drawn whole, colliding from its foot up (for the
        planner, whose foot is the cylinder around it, the body and foot are that one cylinder)."""
        drawn = Part(Cylinder(r, h), at(h / 2), rgba, collision=False)
        if analytic_feet:
            return [drawn, Part(Cylinder(r, h), at(h / 2), None)]
        body = h - FOOT_LIFT_M
        return [drawn, Part(Cylinder(r, body), at(FOOT_LIFT_M + body / 2), None), foot(r)]

    c = spec.color
    s = spec.size
    if spec.kind in ("box", "book"):
        return [Part(Box(*s), at(s[2] / 2), c)]
    if spec.kind == "can":
        return [Part(Cylinder(s[0], s[1]), at(s[1] / 2), c)]
    if spec.kind == "ball":
        return [Part(Sphere(s[0]), at(s[0]), c)]
    if spec.kind == "toy":
        return [Part(Capsule(s[0], s[1]), at(s[1] / 2 + s[0]), c)]
    if spec.kind == "bottle":
        r, h = s
        return [Part(Cylinder(r, 0.7 * h), at(0.35 * h), c),
                Part(Cylinder(0.4 * r, 0.3 * h), at(0.85 * h), (0.9, 0.9, 0.9, 1.0))]
    if spec.kind == "mug":
        r, h = s
        return [*standing(r, h, c), Part(Box(0.012, 0.03, 0.6 * h), at(h / 2, x=r + 0.01), c)]
    if spec.kind == "jar":
        r, h = s
        return [*standing(r, 0.88 * h, c), Part(Cylinder(r * 0.9, 0.12 * h), at(0.94 * h), (0.85, 0.75, 0.2, 1.0))]
    if spec.kind == "pot":
        # A lidded pot with a knob: side handles would sit where the fingers pass.
        r, h = s
        dark = (0.1, 0.1, 0.1, 1.0)
        return [*standing(r, h, c),
                Part(Cylinder(r + POT_LID_OVERHANG_M, 0.006), at(h + 0.003), dark),
                Part(Cylinder(0.008, 0.012), at(h + 0.012), dark)]
    if spec.kind == "bowl":
        return [Part(Mesh(str(bowl_mesh(*s))), at(0.0), c, collision=False),
                Part(Convex(str(bowl_hull_mesh(*s))), at(0.0), None),
                foot(bowl_base_radius(s[0]))]
    if spec.kind == "person":
        r, h = s
        return [Part(Capsule(r, h - 2 * r - 0.25), at((h - 0.25) / 2), c),
                Part(Sphere(0.11), at(h - 0.11), (0.85, 0.7, 0.6, 1.0))]
    raise ValueError(f"unknown object kind {spec.kind!r}")


def _trimesh_of(part: Part):
    import trimesh
    from pydrake.geometry import Box, Capsule, Cylinder, Sphere
    g = part.shape
    if isinstance(g, Box):
        mesh = trimesh.creation.box(extents=[g.width(), g.depth(), g.height()])
    elif isinstance(g, Cylinder):
        mesh = trimesh.creation.cylinder(radius=g.radius(), height=g.length(), sections=32)
    elif isinstance(g, Sphere):
        mesh = trimesh.creation.uv_sphere(radius=g.radius(), count=[16, 16])
    elif isinstance(g, Capsule):
        mesh = trimesh.creation.capsule(height=g.length(), radius=g.radius(), count=[16, 16])
    else:
        raise TypeError(type(g))
    return mesh.apply_transform(part.X_BG.GetAsMatrix4())


def merged_visual(spec: ObjectSpec) -> Path | None:
    """One coarse cached OBJ for an object's visual primitives, or None where Drake's shape is cheap.

    Software rendering pays per drawn geometry; a pot of four primitives costs
    four draw calls.  The merged mesh takes the object's colour.
    """
    parts = [p for p in shape_parts(spec) if p.rgba is not None]
    if spec.kind in ("box", "book", "bowl"):
        return None     # already one cheap shape
    # Drake tessellates a Sphere or Cylinder finely (thousands of triangles);
    # ours are coarse, which a 256 px camera cannot tell.
    key = hashlib.sha1(repr((spec.kind, spec.size)).encode()).hexdigest()[:10]
    out = cache_root() / f"shapes-v{SHAPES_VERSION}" / f"{spec.kind}_{key}.obj"
    if not out.exists():
        import trimesh
        mesh = trimesh.util.concatenate([_trimesh_of(p) for p in parts])
        mesh.unmerge_vertices()     # crisp rims: a cap's normal must not bleed into the side
        atomic_write(out, mesh.export(file_type="obj", include_normals=True).encode())
    return out
