"""The paper's losses, each a small pure function of tensors."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def pairwise_contrastive(z_i: torch.Tensor, z_j: torch.Tensor, s: torch.Tensor, d_m: float) -> torch.Tensor:
    """Eq. (1): squared L1 distance, pulled to 0 for similar pairs (s=1), pushed beyond d_m for action pairs."""
    d = (z_i - z_j).abs().sum(dim=1).pow(2)
    s = s.to(d.dtype)
    return (s * d + (1 - s) * F.relu(d_m - d)).mean()


def nt_xent(z_i: torch.Tensor, z_j: torch.Tensor, tau: float) -> torch.Tensor:
    """Eq. (2), SimCLR's NT-Xent: for each of the N similar pairs, the other 2(N-1) are negatives."""
    z = F.normalize(torch.cat([z_i, z_j]), dim=1, eps=1e-8)
    sim = z @ z.t() / tau
    n = z_i.shape[0]
    sim.fill_diagonal_(float("-inf"))                       # k != i
    target = torch.cat([torch.arange(n, 2 * n), torch.arange(0, n)]).to(z.device)
    return F.cross_entropy(sim, target)


def reconstruction(x: torch.Tensor, x_hat: torch.Tensor) -> torch.Tensor:
    """MSE per image (summed over pixels, mean over the batch): the Gaussian log-likelihood up to constants."""
    return (x - x_hat).pow(2).flatten(1).sum(dim=1).mean()


def kl_standard_normal(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    return (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(dim=1)).mean()
