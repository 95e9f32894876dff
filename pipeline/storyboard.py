"""A plan as one picture: start image, each node on the path with the action between, final render, goal."""
from __future__ import annotations

from pathlib import Path

import numpy as np

PANEL = 128
GAP = 64
TITLE = 30


def storyboard(panels: list[tuple[np.ndarray, str]], arrows: list[str], path: str | Path) -> None:
    """`panels`: (rgb, caption); `arrows[k]`: text between panel k and k+1.  Written atomically as PNG."""
    import io
    from PIL import Image, ImageDraw
    from core.files import atomic_write
    n = len(panels)
    per_row = min(n, 8)
    rows = (n + per_row - 1) // per_row
    width = per_row * PANEL + (per_row - 1) * GAP + 20
    height = rows * (PANEL + TITLE + 26) + 10
    canvas = Image.new("RGB", (width, height), (250, 250, 250))
    draw = ImageDraw.Draw(canvas)
    for k, (rgb, caption) in enumerate(panels):
        r, c = divmod(k, per_row)
        x = 10 + c * (PANEL + GAP)
        y = 10 + r * (PANEL + TITLE + 26)
        tile = Image.fromarray(np.ascontiguousarray(rgb)).convert("RGB").resize((PANEL, PANEL), Image.BILINEAR)
        canvas.paste(tile, (x, y + TITLE))
        for line_no, line in enumerate(caption.split("\n")[:2]):
            draw.text((x, y + line_no * 13), line, fill=(20, 20, 20))
        if k < len(arrows) and c < per_row - 1:
            ax, ay = x + PANEL + 6, y + TITLE + PANEL // 2
            draw.line([(ax, ay), (ax + GAP - 12, ay)], fill=(200, 40, 40), width=2)
            draw.polygon([(ax + GAP - 12, ay - 5), (ax + GAP - 4, ay), (ax + GAP - 12, ay + 5)], fill=(200, 40, 40))
            draw.text((ax, ay - 18), arrows[k], fill=(200, 40, 40))
        elif k < len(arrows):
            draw.text((x + PANEL + 6, y + TITLE + PANEL // 2), arrows[k] + " ->", fill=(200, 40, 40))
    buffer = io.BytesIO()
    canvas.save(buffer, format="PNG")
    atomic_write(path, buffer.getvalue())
