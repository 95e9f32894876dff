"""Images -> latent encodings, the same way for training, evaluation and planning."""
from __future__ import annotations

import numpy as np


def model_input(rgb: np.ndarray, size: int) -> np.ndarray:
    """A square uint8 image resized as the training images were (INTER_AREA when shrinking), (size, size, 3)."""
    import cv2
    if rgb.shape[0] == size:
        return rgb
    interpolation = cv2.INTER_AREA if rgb.shape[0] > size else cv2.INTER_LINEAR
    return cv2.resize(rgb, (size, size), interpolation=interpolation)


def to_tensor(images: np.ndarray, device):
    import torch
    # contiguous NCHW: a permuted (channels-last) input crashed oneDNN convolutions with 8 channels
    return torch.from_numpy(images).to(device).permute(0, 3, 1, 2).contiguous().float().div_(255.0)


def encode(model, images: np.ndarray, device=None, batch: int = 256) -> np.ndarray:
    """(N, S, S, 3) uint8 -> (N, latent_dim) float32."""
    if model.net is None:
        return model.encode(images).astype(np.float32)
    import torch
    device = device or next(model.net.parameters()).device
    model.net.eval()
    with torch.no_grad():
        out = [model.net.encode(to_tensor(images[k:k + batch], device)).cpu().numpy()
               for k in range(0, len(images), batch)]
    return np.concatenate(out).astype(np.float32)
