"""PC-Siamese and CE-Siamese: two shared branches of the paper's shallow encoder.

    PC-Siamese  L = L_pc(z_i, z_j, s)           with d_m = 0.5: similar pairs pulled together,
                                                action pairs pushed beyond d_m
    CE-Siamese  L = NT-Xent over batches of N similar pairs: for each pair the other
                2(N-1) encodings are the negatives (SimCLR); action pairs are not used
"""
from __future__ import annotations

from learning.config import TrainConfig
from learning.losses import nt_xent, pairwise_contrastive
from learning.models.nets import ShallowEncoder


class SiameseModel:
    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.net = ShallowEncoder(cfg.image_size, cfg.latent_dim, cfg.channels, cfg.latent_relu, cfg.pool)
        self.d_m = cfg.d_m

    def select_tuples(self, tuples):
        """CE-Siamese learns from similar pairs only (its negatives come from the batch)."""
        return tuples[tuples[:, 2] == 1] if self.cfg.model == "ce-siamese" else tuples

    def on_epoch_start(self, epoch: int, measure_action_distance) -> None:
        pass

    def loss(self, x_i, x_j, s, epoch: int):
        z_i, z_j = self.net(x_i), self.net(x_j)
        if self.cfg.model == "ce-siamese":
            loss = nt_xent(z_i, z_j, self.cfg.tau)
        else:
            loss = pairwise_contrastive(z_i, z_j, s, self.d_m)
        return loss, {self.cfg.model: loss.item()}

    def extra_state(self) -> dict:
        return {"d_m": self.d_m}

    def load_extra_state(self, state: dict) -> None:
        self.d_m = state.get("d_m")
