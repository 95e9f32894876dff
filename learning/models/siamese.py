"""PC-Siamese and CE-Siamese: two shared branches of the paper's shallow encoder.

    PC-Siamese  L = L_pc(z_i, z_j, s)           with d_m = 0.5: similar pairs pulled together,
                                                action pairs pushed beyond d_m
    CE-Siamese  L = NT-Xent over batches of N similar pairs: for each pair the other
                2(N-1) encodings are the negatives (SimCLR); action pairs are not used

Two options beyond the paper (`core.defaults.TRAINING`): `record_labels` lets CE-Siamese ask the robot's
action records which images in a batch show the same state (`losses.nt_xent_records`), and `jitter`
gives both branches camera-jittered inputs (`learning.augment`); with jitter every training image is
also a similar pair with itself, so the images only action pairs hold are learnt from too.
"""
from __future__ import annotations

import numpy as np

from learning.config import TrainConfig
from learning.losses import nt_xent, nt_xent_records, pairwise_contrastive
from learning.models.nets import ShallowEncoder


class SiameseModel:
    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.net = ShallowEncoder(cfg.image_size, cfg.latent_dim, cfg.channels, cfg.latent_relu, cfg.pool)
        self.d_m = cfg.d_m
        self.uses_cell_labels = cfg.model == "ce-siamese" and cfg.record_labels

    def select_tuples(self, tuples):
        """CE-Siamese learns from similar pairs only (its negatives come from the batch)."""
        if self.cfg.model != "ce-siamese":
            return tuples
        similar = tuples[tuples[:, 2] == 1]
        if not self.cfg.jitter:
            return similar
        images = np.unique(tuples[:, :2])                   # each image and its jittered self: a similar pair
        own = np.column_stack([images, images, np.ones_like(images), np.zeros_like(images)])
        return np.concatenate([similar, own])

    def on_epoch_start(self, epoch: int, measure_action_distance) -> None:
        pass

    def loss(self, x_i, x_j, s, epoch: int, l_i=None, l_j=None):
        if self.cfg.jitter:
            from learning.augment import camera_jitter
            x_i, x_j = camera_jitter(x_i), camera_jitter(x_j)
        z_i, z_j = self.net(x_i), self.net(x_j)
        if self.cfg.model == "ce-siamese" and l_i is not None:
            loss = nt_xent_records(z_i, z_j, self.cfg.tau, l_i, l_j)
        elif self.cfg.model == "ce-siamese":
            loss = nt_xent(z_i, z_j, self.cfg.tau)
        else:
            loss = pairwise_contrastive(z_i, z_j, s, self.d_m)
        return loss, {self.cfg.model: loss.item()}

    def extra_state(self) -> dict:
        return {"d_m": self.d_m}

    def load_extra_state(self, state: dict) -> None:
        self.d_m = state.get("d_m")
