"""Artefact folders (a run, a dataset, a plan, an execution, a benchmark) and the one rule for replacing them.

Each folder the tool writes ends with `manifest.json`: its kind and the
SHA-256 of every file in it.  It is what makes a folder "ours": a folder is
replaced only when its manifest says it is an artefact of the same kind, and
loading checks every listed file, so an edited, truncated or missing file
is named instead of used.  Anything else (the user's files, another kind of
artefact, a file where a folder should be) is refused and left untouched.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

from core.errors import BadInput
from core.files import atomic_write_json

MANIFEST = "manifest.json"
FORMAT = "visual-tamp"
KINDS = ("run", "dataset", "plan", "execution", "benchmark", "grid")


class BadArtefact(BadInput):
    """An artefact folder that is not ours, incomplete, or changed since it was written (exit 2)."""


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _listed(folder: Path) -> list[Path]:
    return [f for f in sorted(folder.rglob("*")) if f.is_file() and f.name != MANIFEST
            and not any(part.startswith(".") for part in f.relative_to(folder).parts)]


def write_manifest(folder: str | Path, kind: str, names: list[str] | None = None) -> dict:
    """FOLDER/manifest.json over `names` (default: every file in it, hidden ones aside); written last.

    A folder that may also hold the user's own files (a plan folder) lists only what it wrote, so that
    replacing it later removes nothing else.
    """
    assert kind in KINDS, kind
    folder = Path(folder)
    paths = _listed(folder) if names is None else [folder / n for n in names if (folder / n).is_file()]
    doc = {"format": FORMAT, "kind": kind, "files": {f.relative_to(folder).as_posix(): sha256(f) for f in paths}}
    atomic_write_json(folder / MANIFEST, doc)
    return doc


def read_manifest(folder: str | Path) -> dict | None:
    """The manifest of a folder of ours, or None (no manifest, unreadable, or not our format)."""
    try:
        doc = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("files"), dict):
        return None
    return doc


def kind_of(folder: str | Path) -> str | None:
    doc = read_manifest(folder)
    return doc.get("kind") if doc else None


def check_manifest(folder: str | Path, kind: str, required: tuple = ()) -> dict:
    """Every file the manifest lists is there and unchanged, and it lists the `required` files.

    Raises BadArtefact naming the file otherwise.  Returns the manifest.
    """
    folder = Path(folder)
    doc = read_manifest(folder)
    if doc is None or doc.get("kind") != kind:
        raise BadArtefact(f"{folder} has no readable {kind} {MANIFEST}: it is not a whole {kind} of ours")
    files = doc["files"]
    unlisted = [name for name in required if name not in files]
    if unlisted:
        raise BadArtefact(f"{kind} {folder}: its {MANIFEST} does not cover {', '.join(unlisted)}")
    for name, digest in files.items():
        path = folder / name
        if not path.is_file():
            raise BadArtefact(f"{kind} {folder} is incomplete: {name} is missing")
        if sha256(path) != digest:
            raise BadArtefact(f"{path} does not match its SHA-256 in {MANIFEST}: the {kind} was changed after "
                              f"it was written")
    return doc


def check_output_folder(out: str | Path, kind: str, replace: bool, inputs: tuple = (),
                        what: str = "output") -> None:
    """Refuse, before any work, an output folder that writing `kind` there would damage.

    Fine: a folder that does not exist yet (in a place we can write), an empty folder, or, when `replace`
    is set, an artefact of the same kind (its manifest says so).  Refused, replace or not: a file, a
    folder of anything else, and an output that overlaps one of the `inputs`.
    """
    out = Path(out)
    target = out.resolve()
    for source in inputs:
        source = Path(source).resolve()
        if target == source or source in target.parents or target in source.parents:
            raise BadInput(f"the {what} {out} would overlap the input {source}: choose another place")
    if out.exists() and not out.is_dir():
        raise BadInput(f"the {what} {out} exists and is a file, not a {kind} folder: it is left as it is")
    check_writable(out, what)
    if not out.exists() or not any(out.iterdir()):
        return
    found = kind_of(out)
    if found != kind:
        said = f"a {found} folder" if found else "not a folder this tool wrote"
        raise BadInput(f"the {what} {out} exists and is {said}: it is left as it is; choose another place")
    if not replace:
        raise BadInput(f"the {what} {out} is a {kind} folder already; pass --force to replace it")


def nearest_existing(path: str | Path) -> Path:
    """`path`, or the nearest folder above it that exists (where an output not yet made will go)."""
    probe = Path(path)
    while not probe.exists():
        probe = probe.parent
    return probe


def check_writable(path: str | Path, what: str = "output") -> None:
    """The folder `path`, or the nearest existing folder above it, takes a new file (really tried: root
    passes os.access everywhere)."""
    probe = nearest_existing(path)
    if not probe.is_dir():
        raise BadInput(f"cannot write the {what} {path}: {probe} is a file")
    try:
        tempfile.TemporaryDirectory(dir=probe).cleanup()
    except OSError as e:
        raise BadInput(f"cannot write the {what} {path}: {e.strerror or e} in {probe}") from None


def clear_artefact(folder: str | Path, kind: str, keep: tuple = ()) -> None:
    """Remove the files a previous artefact of `kind` listed, but `keep`, and its manifest; nothing else."""
    folder = Path(folder)
    doc = read_manifest(folder)
    if doc is None or doc.get("kind") != kind:
        return
    for name in doc["files"]:
        path = folder / name
        if path.is_file() and name not in keep:
            path.unlink()
    (folder / MANIFEST).unlink(missing_ok=True)
    for sub in sorted((p for p in folder.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
        if not any(sub.iterdir()):
            sub.rmdir()


def replace_folder(tmp: Path, out: Path) -> None:
    """Move the finished folder `tmp` to `out`, swapping out a previous artefact whole."""
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old)
    else:
        os.replace(tmp, out)
