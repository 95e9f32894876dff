"""The Franka Panda from the `example-robot-data` wheel, made readable by Drake.

Drake 1.51 reads neither STL nor DAE, and Drake's own panda model needs a
download we cannot make.  On first use we convert the wheel's meshes once
(STL -> OBJ for collision, DAE -> glTF with embedded buffers for visuals)
into a cache folder and write a URDF copy that points at them.
"""
from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path

from core.files import atomic_write

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
# A rest pose that looks like a lab robot waiting over its table (hand down).
REST_POSE = (0.0, -0.6, 0.0, -2.4, 0.0, 1.8, 0.785)
FINGER_OPEN = 0.04  # metres per finger: the hand opens to 8 cm
CONVERSION_VERSION = "13"
VISUAL_KEEP = 0.1   # share of visual triangles kept


def cache_root() -> Path:
    base = os.environ.get("VTP_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "visual-tamp")
    return Path(base)


def source_dir() -> Path:
    """The panda_description folder shipped inside the example-robot-data wheel."""
    import sysconfig
    for root in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}:
        d = Path(root) / "cmeel.prefix/share/example-robot-data/robots/panda_description"
        if d.is_dir():
            return d
    raise FileNotFoundError("example-robot-data is not installed: pip install example-robot-data")


def _convert_collision(stl: Path, out: Path) -> None:
    import trimesh
    mesh = trimesh.load(stl, force="mesh")
    atomic_write(out, mesh.export(file_type="obj").encode())


def _convert_visual(dae: Path, out: Path) -> None:
    """DAE -> glTF with one welded, decimated mesh per material colour.

    The DAE's ~134k triangles share no vertices and come in up to 17 parts a
    link.  Software rendering pays per triangle and per drawn part, so we weld,
    keep a tenth of the triangles (it looks the same at 256 px) and merge the
    parts that share a colour.
    """
    import numpy as np
    import trimesh
    from trimesh.exchange.gltf import export_gltf
    by_colour: dict[tuple, list] = {}
    materials: dict[tuple, object] = {}
    for mesh in trimesh.load(dae, force="scene").dump():     # parts in the link frame
        material = getattr(mesh.visual, "material", None)
        colour = tuple(np.round(getattr(material, "baseColorFactor", None) if material is not None and
                                getattr(material, "baseColorFactor", None) is not None else [255, 255, 255, 255], 2))
        by_colour.setdefault(colour, []).append(trimesh.Trimesh(mesh.vertices, mesh.faces))  # process=True welds
        materials.setdefault(colour, material)
    scene = trimesh.Scene()
    for n, (colour, meshes) in enumerate(sorted(by_colour.items())):
        merged = trimesh.util.concatenate(meshes)
        merged.merge_vertices()
        if len(merged.faces) > 800:
            merged = merged.simplify_quadric_decimation(face_count=int(len(merged.faces) * VISUAL_KEEP))
        if materials[colour] is not None:
            merged.visual = trimesh.visual.TextureVisuals(material=materials[colour])
        scene.add_geometry(merged, geom_name=f"part{n}")
    # Drake reads glTF as Y-up; the DAE is Z-up.
    scene.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    files = export_gltf(scene, embed_buffers=True, include_normals=True)
    atomic_write(out, files["model.gltf"])


@lru_cache(maxsize=None)
def panda_urdf() -> Path:
    """Path of the converted Panda URDF (arm + hand + fingers), converting on first use."""
    src = source_dir()
    out_dir = cache_root() / f"panda-v{CONVERSION_VERSION}"
    urdf_out = out_dir / "panda.urdf"
    if urdf_out.exists():
        return urdf_out
    text = (src / "urdf/panda.urdf").read_text()
    for stl in sorted((src / "meshes/collision").glob("*.stl")):
        target = out_dir / "collision" / (stl.stem + ".obj")
        if not target.exists():
            _convert_collision(stl, target)
    for dae in sorted((src / "meshes/visual").glob("*.dae")):
        target = out_dir / "visual" / (dae.stem + ".gltf")
        if not target.exists():
            _convert_visual(dae, target)
    prefix = "package://example-robot-data/robots/panda_description/meshes/"
    text = re.sub(re.escape(prefix) + r"collision/(\w+)\.stl", lambda m: str(out_dir / "collision" / (m[1] + ".obj")), text)
    text = re.sub(re.escape(prefix) + r"visual/(\w+)\.dae", lambda m: str(out_dir / "visual" / (m[1] + ".gltf")), text)
    text = re.sub(r"\s*<safety_controller[^>]*/>", "", text)  # Drake ignores it, loudly
    if "package://" in text:
        raise RuntimeError("panda URDF still references a package:// path after conversion")
    atomic_write(urdf_out, text.encode())  # written last: its presence means the cache is complete
    return urdf_out


@lru_cache(maxsize=None)
def panda_urdf_fingers_open() -> Path:
    """A copy with the fingers welded open (7 DoF): what IK and motion planning use.

    The hand's pads stay 8 cm apart, so a held object never touches them in
    the planning model; the simulation closes real fingers.
    """
    full = panda_urdf()
    out = full.with_name("panda_fingers_open.urdf")
    if out.exists():
        return out
    text = full.read_text()

    def weld(m: re.Match) -> str:
        sign = "-" if m[1] == "2" else ""
        return (f'<joint name="panda_finger_joint{m[1]}" type="fixed">\n'
                f'        <parent link="panda_hand"/>\n        <child link="panda_{m[2]}finger"/>\n'
                f'        <origin rpy="0 0 0" xyz="0 {sign}{FINGER_OPEN} 0.0584"/>\n    </joint>')
    text, n = re.subn(r'<joint name="panda_finger_joint(\d)" type="prismatic">\s*<parent link="panda_hand"/>\s*'
                      r'<child link="panda_(left|right)finger"/>.*?</joint>', weld, text, flags=re.S)
    if n != 2:
        raise RuntimeError("panda URDF: expected two prismatic finger joints to weld")
    atomic_write(out, text.encode())
    return out


def disabled_collision_pairs() -> list[tuple[str, str]]:
    """The SRDF's disable_collisions pairs (link names), to apply as collision filters."""
    text = (source_dir() / "srdf/panda.srdf").read_text()
    return re.findall(r'<disable_collisions\s+link1="([^"]+)"\s+link2="([^"]+)"', text)
