"""PCA baseline: scikit-learn's PCA with 12 components on the flattened training observations."""
from __future__ import annotations

import numpy as np

from learning.config import TrainConfig


class PCAModel:
    net = None

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.mean_ = None
        self.components_ = None

    def fit(self, images: np.ndarray) -> dict:
        from sklearn.decomposition import PCA
        x = images.reshape(len(images), -1).astype(np.float32) / 255.0
        pca = PCA(n_components=self.cfg.latent_dim, svd_solver="randomized", random_state=self.cfg.seed).fit(x)
        self.mean_ = pca.mean_.astype(np.float32)
        self.components_ = pca.components_.astype(np.float32)
        return {"explained_variance_ratio": float(pca.explained_variance_ratio_.sum())}

    def encode(self, images: np.ndarray) -> np.ndarray:
        x = images.reshape(len(images), -1).astype(np.float32) / 255.0
        return (x - self.mean_) @ self.components_.T

    def tensors(self) -> dict:
        return {"mean": self.mean_, "components": self.components_}

    def load_tensors(self, t: dict) -> None:
        self.mean_, self.components_ = t["mean"], t["components"]
