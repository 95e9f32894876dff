"""Reading a user's camera image: any size, PNG or JPEG, colour or not; one clear error when it is no image.

Only the pixels are kept: a camera frame carries no state, so nothing that
plans may read a PNG's text chunks (which `render` writes for scoring), the
file name or EXIF.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import BadInput


class BadImage(BadInput):
    """An input image that cannot be used (message names the file and why)."""


@dataclass
class Observation:
    path: str
    rgb: np.ndarray                              # uint8 (H, W, 3), square
    notes: list = field(default_factory=list)    # conversions made, in words
    squashed: np.ndarray | None = None           # a non-square frame resized whole to a square: the other reading


def read_observation(path: str | Path, role: str) -> Observation:
    """`role` ("start"/"goal") names the image in messages."""
    from PIL import Image, UnidentifiedImageError
    path = Path(path)
    if not path.exists():
        raise BadImage(f"{role} image {path} does not exist")
    if not path.is_file():
        raise BadImage(f"{role} image {path} is not a file")
    notes = []
    try:
        with Image.open(path) as im:
            im.load()                   # decodes now: a truncated file fails here, not later
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I"):
                a = np.asarray(im, dtype=np.float64)
                top = 65535.0 if a.max() > 255 else 255.0
                grey = np.clip(a / top * 255.0 + 0.5, 0, 255).astype(np.uint8)
                rgb = np.repeat(grey[:, :, None], 3, axis=2)
                notes.append(f"{role} image is 16-bit greyscale: converted to 8-bit RGB")
            else:
                if mode in ("L", "LA", "1"):
                    notes.append(f"{role} image is greyscale: converted to RGB")
                elif mode not in ("RGB",):
                    notes.append(f"{role} image is {mode}: converted to RGB")
                rgb = np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as error:
        kind = "truncated or corrupt" if isinstance(error, OSError) and "truncat" in str(error).lower() else "not an image"
        raise BadImage(f"{role} image {path} is {kind} ({str(error).splitlines()[0] if str(error) else type(error).__name__})") from None
    h, w = rgb.shape[:2]
    if h < 16 or w < 16:
        raise BadImage(f"{role} image {path} is {w}x{h} pixels: too small to show a scene")
    squashed = None
    if h != w:      # a wider field of view (crop it) or a stretched frame (squash it back)? Both are kept
        import cv2
        side = min(h, w)
        y0, x0 = (h - side) // 2, (w - side) // 2
        squashed = np.ascontiguousarray(cv2.resize(rgb, (side, side), interpolation=cv2.INTER_AREA))
        rgb = rgb[y0:y0 + side, x0:x0 + side]
        notes.append(f"{role} image is {w}x{h}: centre-cropped to {side}x{side}")
    return Observation(str(path), np.ascontiguousarray(rgb), notes, squashed)
