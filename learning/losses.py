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


def nt_xent_records(z_i: torch.Tensor, z_j: torch.Tensor, tau: float, l_i: torch.Tensor,
                    l_j: torch.Tensor) -> torch.Tensor:
    """NT-Xent that asks the robot's records (`learning.record_labels`) who is who, instead of guessing.

    l_*: (N, C) cell labels, 1 / 0 / -1 unknown.  Two images whose known cells all agree and are all known
    show the same state: both are positives of each other (as the pair itself is), not negatives.  Every
    other image is a negative, as in plain NT-Xent.  With 12 states a batch of 64 pairs holds ~5 other
    pairs of each state, which plain NT-Xent pushes apart.  With nothing known it is plain NT-Xent.
    """
    z = F.normalize(torch.cat([z_i, z_j]), dim=1, eps=1e-8)
    labels = torch.cat([l_i, l_j])
    n = z_i.shape[0]
    known = labels >= 0
    full = known.all(dim=1)
    same = full[:, None] & full[None, :] & (labels[:, None, :] == labels[None, :, :]).all(dim=2)
    eye = torch.eye(2 * n, dtype=torch.bool, device=z.device)
    partner = eye.roll(n, dims=1)
    positive = (same | partner) & ~eye
    sim = (z @ z.t() / tau).masked_fill(eye, float("-inf"))
    log_prob = sim - torch.logsumexp(sim, dim=1, keepdim=True)
    log_prob = log_prob.masked_fill(~positive, 0.0)
    return (-(log_prob.sum(dim=1) / positive.sum(dim=1))).mean()
