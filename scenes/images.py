"""PNG files that carry what they show (task, state, view, seed) in text chunks."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from core.files import atomic_write


def write_png(path: str | Path, rgb: np.ndarray, text: dict | None = None, compress_level: int = 1) -> None:
    """Write atomically: a reader sees either no file or the whole image."""
    from PIL import Image, PngImagePlugin
    info = PngImagePlugin.PngInfo()
    for key, value in (text or {}).items():
        info.add_text(str(key), str(value))
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="PNG", pnginfo=info, compress_level=compress_level)
    atomic_write(path, buffer.getvalue())


def read_png_text(path: str | Path) -> dict:
    from PIL import Image
    with Image.open(path) as im:
        return dict(getattr(im, "text", {}) or {})


def read_rgb(path: str | Path) -> np.ndarray:
    from PIL import Image
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))
