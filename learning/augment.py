"""Camera jitter: what changes between a renderer and a real camera, drawn afresh for every training image.

An image and its jittered copy show the same state, so jitter is a free
similar pair, and the encoder learns to ignore what a camera adds: exposure
and contrast, sensor noise, a slight blur, and a camera a few pixels or
degrees off (shift, roll, zoom).  Pure torch on the batch, so it runs where
the model trains (CPU or CUDA).
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

# the ranges, at the 256 px the renders are made at (a shift in px scales with the input)
EXPOSURE = (0.75, 1.3)
CONTRAST = (0.85, 1.15)
NOISE_GREY_LEVELS = 6.0         # sensor noise: sigma drawn up to this many grey levels
SHIFT_PX_AT_256 = 8.0
ROLL_DEGREES = 3.0
ZOOM = (0.97, 1.03)
BLUR_SHARE = 0.3                # images given a 3x3 blur


def _uniform(n: int, low: float, high: float, like: torch.Tensor) -> torch.Tensor:
    return torch.empty(n, device=like.device, dtype=like.dtype).uniform_(low, high)


def camera_jitter(x: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) in [0, 1] -> the same scenes as another camera might take them (torch's global RNG)."""
    n, _, h, w = x.shape
    angle = _uniform(n, -ROLL_DEGREES, ROLL_DEGREES, x) * math.pi / 180
    zoom = _uniform(n, *ZOOM, x)
    shift = SHIFT_PX_AT_256 / 256 * 2            # in affine_grid's [-1, 1] coordinates
    theta = torch.zeros(n, 2, 3, device=x.device, dtype=x.dtype)
    theta[:, 0, 0] = torch.cos(angle) / zoom
    theta[:, 0, 1] = -torch.sin(angle) / zoom
    theta[:, 1, 0] = torch.sin(angle) / zoom
    theta[:, 1, 1] = torch.cos(angle) / zoom
    theta[:, :, 2] = _uniform(2 * n, -shift, shift, x).view(n, 2)
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    y = F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)
    blur = torch.rand(n, device=x.device) < BLUR_SHARE
    if blur.any():
        y[blur] = F.avg_pool2d(F.pad(y[blur], (1, 1, 1, 1), mode="replicate"), 3, stride=1)
    mean = y.mean(dim=(1, 2, 3), keepdim=True)
    y = (y - mean) * _uniform(n, *CONTRAST, x).view(n, 1, 1, 1) + mean
    y = y * _uniform(n, *EXPOSURE, x).view(n, 1, 1, 1)
    sigma = _uniform(n, 0.0, NOISE_GREY_LEVELS / 255, x).view(n, 1, 1, 1)
    return (y + torch.randn_like(y) * sigma).clamp_(0.0, 1.0)
