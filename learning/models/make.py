"""A model from its training configuration: what training builds and what loading a run fills with weights."""
from __future__ import annotations

import numpy as np

from core.errors import BadInput
from learning.config import AUTOENCODERS, SIAMESE, TrainConfig


def seed_everything(seed: int) -> None:
    import torch
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    torch.use_deterministic_algorithms(True, warn_only=True)


def make_model(cfg: TrainConfig, seeded: bool = True):
    """A fresh model, its weights initialised from `cfg.seed` (same seed, same model).

    `seeded=False` for a model whose weights are loaded next: seeding turns on
    torch's deterministic mode, whose first call imports torch._inductor (~3 s
    of every `plan`).
    """
    if seeded:
        seed_everything(cfg.seed)
    if cfg.model == "pca":
        from learning.models.pca import PCAModel
        return PCAModel(cfg)
    if cfg.model == "raw":
        from learning.models.raw import RawModel
        return RawModel(cfg)
    if cfg.model in AUTOENCODERS:
        from learning.models.autoencoder import AutoEncoderModel
        return AutoEncoderModel(cfg)
    if cfg.model in SIAMESE:
        from learning.models.siamese import SiameseModel
        return SiameseModel(cfg)
    raise BadInput(f"unknown model {cfg.model!r}")
