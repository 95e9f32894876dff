"""AE, beta-VAE, PC-AE and PC-VAE: one ResNet encoder/decoder, four losses.

    AE        L = 1/2 (MSE(o_i) + MSE(o_j))
    beta-VAE  L = 1/2 (MSE(o_i) + MSE(o_j)) + beta * KL            (beta ramps 0 -> final)
    PC-AE     AE loss    + alpha * L_pc(z_i, z_j, s)                (alpha ramps 0 -> final)
    PC-VAE    VAE loss   + gamma * L_pc(z_i, z_j, s)                (gamma ramps 0 -> final)

d_m for the PC models, as the paper: unless given, the first tenth of the
epochs trains the plain AE / beta-VAE, then d_m is set to the average squared
L1 distance of the training action pairs' encodings, and the PC loss ramps in.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from learning.config import TrainConfig, ramp
from learning.losses import kl_standard_normal, pairwise_contrastive, reconstruction
from learning.models.nets import ResNetDecoder, ResNetEncoder


class AutoEncoderNet(nn.Module):
    def __init__(self, cfg: TrainConfig):
        super().__init__()
        self.variational = cfg.model in ("beta-vae", "pc-vae")
        out = cfg.latent_dim * (2 if self.variational else 1)
        self.encoder = ResNetEncoder(cfg.image_size, out, cfg.stages, cfg.base_channels)
        self.decoder = ResNetDecoder(cfg.image_size, cfg.latent_dim, cfg.stages, cfg.base_channels)
        self.latent_dim = cfg.latent_dim

    def encode(self, x):
        """The latent state: the mean for a VAE (deterministic)."""
        return self.encoder(x)[:, :self.latent_dim]

    def forward(self, x):
        h = self.encoder(x)
        if not self.variational:
            return h, None, None, self.decoder(h)
        mu, logvar = h[:, :self.latent_dim], h[:, self.latent_dim:].clamp(-10, 10)
        z = mu + torch.randn_like(mu) * (0.5 * logvar).exp() if self.training else mu
        return mu, mu, logvar, self.decoder(z)


class AutoEncoderModel:
    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.net = AutoEncoderNet(cfg)
        self.contrastive = cfg.model in ("pc-ae", "pc-vae")
        self.d_m = cfg.d_m
        self.dm_epochs = 0 if (not self.contrastive or cfg.d_m is not None) else max(1, round(0.1 * cfg.epochs))

    def on_epoch_start(self, epoch: int, measure_action_distance) -> None:
        if self.contrastive and self.d_m is None and epoch == self.dm_epochs:
            self.d_m = float(measure_action_distance())

    def weights(self, epoch: int) -> dict:
        c = self.cfg
        w = {"beta": c.beta * ramp(epoch, c.epochs, c.warmup) if self.net.variational else 0.0, "pc": 0.0}
        if self.contrastive and epoch >= self.dm_epochs:
            final = c.alpha if c.model == "pc-ae" else c.gamma
            w["pc"] = final * ramp(epoch - self.dm_epochs, c.epochs - self.dm_epochs, c.warmup)
        return w

    def select_tuples(self, tuples):
        """Plain AE / beta-VAE learn from images, not pairs: each training image once an epoch."""
        if self.contrastive:
            return tuples
        images = np.unique(tuples[:, :2])
        return np.column_stack([images, images, np.ones_like(images), np.zeros_like(images)])

    def loss(self, x_i, x_j, s, epoch: int):
        w = self.weights(epoch)
        if not self.contrastive:      # tuples are (k, k): one image, 1/2 (L(o_i) + L(o_j)) = L(o_i)
            z_i, mu_i, lv_i, r_i = self.net(x_i)
            rec = reconstruction(x_i, r_i)
            total, parts = rec, {"reconstruction": rec.item()}
            if self.net.variational:
                kl = kl_standard_normal(mu_i, lv_i)
                total = total + w["beta"] * kl
                parts["kl"] = kl.item()
            return total, parts
        z_i, mu_i, lv_i, r_i = self.net(x_i)
        z_j, mu_j, lv_j, r_j = self.net(x_j)
        rec = 0.5 * (reconstruction(x_i, r_i) + reconstruction(x_j, r_j))
        total, parts = rec, {"reconstruction": rec.item()}
        if self.net.variational:
            kl = 0.5 * (kl_standard_normal(mu_i, lv_i) + kl_standard_normal(mu_j, lv_j))
            total = total + w["beta"] * kl
            parts["kl"] = kl.item()
        if self.contrastive and w["pc"] > 0:
            pc = pairwise_contrastive(z_i, z_j, s, self.d_m)
            total = total + w["pc"] * pc
            parts["pc"] = pc.item()
        return total, parts

    def extra_state(self) -> dict:
        return {"d_m": self.d_m}

    def load_extra_state(self, state: dict) -> None:
        self.d_m = state.get("d_m")


def mean_action_distance(z: np.ndarray, tuples: np.ndarray) -> float:
    """Average squared L1 distance between the encodings of the (non-augmented) action pairs."""
    act = tuples[(tuples[:, 2] == 0) & (tuples[:, 3] == 0)]
    if len(act) == 0:
        return 1.0
    return float((np.abs(z[act[:, 0]] - z[act[:, 1]]).sum(axis=1) ** 2).mean())
