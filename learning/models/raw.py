"""The paper's "-" row: no model at all, the raw observation (downsampled, flattened) as the latent state."""
from __future__ import annotations

import numpy as np

from learning.config import TrainConfig

RAW_SIDE = 16   # 16x16x3 = 768 numbers: HDBSCAN on full-size pixels would take hours


class RawModel:
    net = None

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg

    def fit(self, images: np.ndarray) -> dict:
        return {"explained_variance_ratio": 1.0}

    def encode(self, images: np.ndarray) -> np.ndarray:
        import cv2
        small = np.stack([cv2.resize(im, (RAW_SIDE, RAW_SIDE), interpolation=cv2.INTER_AREA) for im in images])
        return small.reshape(len(images), -1).astype(np.float32) / 255.0

    def tensors(self) -> dict:
        return {"side": np.array([RAW_SIDE], dtype=np.int64)}

    def load_tensors(self, t: dict) -> None:
        pass
