"""Writing files so that a reader never sees half of one."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


MADE_BY = {"made-by": "visual-tamp"}    # a PNG text chunk on the images our commands write as their output


def made_by_us(path: str | Path) -> bool:
    """Whether an existing file is a PNG one of our commands wrote (so that replacing it loses nothing)."""
    try:
        from PIL import Image
        with Image.open(path) as im:
            return (getattr(im, "text", {}) or {}).get("made-by") == MADE_BY["made-by"]
    except Exception:       # not an image, unreadable: not ours
        return False


def atomic_write(path: str | Path, data: bytes) -> None:
    """Write to a temporary file beside `path`, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())    # mkstemp makes files private; ours are ordinary outputs
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_json(path: str | Path, data) -> None:
    atomic_write(path, (json.dumps(data, indent=2) + "\n").encode())
