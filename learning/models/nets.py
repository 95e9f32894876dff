"""Network bodies: the ResNet encoder/decoder of the (PC-)AE/VAE family and the paper's shallow Siamese encoder."""
from __future__ import annotations

import torch
from torch import nn

from core.errors import BadInput


class BasicBlock(nn.Module):
    """He et al.'s two-conv residual block; `stride` 2 halves the image."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.skip = (nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))
                     if stride != 1 or c_in != c_out else nn.Identity())

    def forward(self, x):
        y = torch.relu(self.bn1(self.conv1(x)))
        return torch.relu(self.bn2(self.conv2(y)) + self.skip(x))


class UpBlock(nn.Module):
    """Decoder mirror of a stage: upsample x2, then a residual block."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.block = BasicBlock(c_in, c_out)

    def forward(self, x):
        return self.block(self.up(x))


def stage_channels(stages: int, base: int) -> list[int]:
    return [min(base * 2 ** k, 256) for k in range(stages)]


class ResNetEncoder(nn.Module):
    """`stages` stages of two residual blocks each (the paper's 'depth two per block'), then FC."""

    def __init__(self, image_size: int, out_dim: int, stages: int = 4, base: int = 16, depth: int = 2):
        super().__init__()
        chans = stage_channels(stages, base)
        layers: list[nn.Module] = [nn.Conv2d(3, base, 3, 1, 1, bias=False), nn.BatchNorm2d(base), nn.ReLU()]
        c = base
        for c_out in chans:
            layers.append(BasicBlock(c, c_out, stride=2))
            layers += [BasicBlock(c_out, c_out) for _ in range(depth - 1)]
            c = c_out
        self.body = nn.Sequential(*layers)
        self.side = image_size // 2 ** stages
        if self.side < 1:
            raise BadInput(f"{stages} ResNet stages need images of at least {2 ** stages} px")
        self.fc = nn.Linear(c * self.side * self.side, out_dim)

    def forward(self, x):
        return self.fc(self.body(x).flatten(1))


class ResNetDecoder(nn.Module):
    def __init__(self, image_size: int, latent_dim: int, stages: int = 4, base: int = 16, depth: int = 2):
        super().__init__()
        chans = stage_channels(stages, base)[::-1]
        self.side = image_size // 2 ** stages
        self.c0 = chans[0]
        self.fc = nn.Linear(latent_dim, self.c0 * self.side * self.side)
        layers: list[nn.Module] = []
        c = self.c0
        for c_out in chans[1:] + [base]:
            layers.append(UpBlock(c, c_out))
            layers += [BasicBlock(c_out, c_out) for _ in range(depth - 1)]
            c = c_out
        layers += [nn.Conv2d(c, 3, 3, 1, 1), nn.Sigmoid()]
        self.body = nn.Sequential(*layers)

    def forward(self, z):
        return self.body(torch.relu(self.fc(z)).view(-1, self.c0, self.side, self.side))


class ShallowEncoder(nn.Module):
    """The paper's Siamese branch: MaxPool 2x2 -> Conv 4x4 ReLU -> Conv 4x4 ReLU -> MaxPool 7x7 -> FC 12 ReLU."""

    def __init__(self, image_size: int, latent_dim: int = 12, channels: int = 16, latent_relu: bool = False,
                 pool: int | None = None):
        super().__init__()
        # The paper's 7x7 pool is for 256 px input (a 17x17 map before the FC).  By default it is
        # scaled with the input so that smaller images keep that spatial resolution (64 px: pool 2,
        # 13x13); with 7x7 at 64 px PC-Siamese learnt almost nothing (README, Learning).
        pool = pool or max(1, round(7 * image_size / 256))
        self.body = nn.Sequential(
            nn.MaxPool2d(2), nn.Conv2d(3, channels, 4), nn.ReLU(),
            nn.Conv2d(channels, channels, 4), nn.ReLU(), nn.MaxPool2d(pool))
        with torch.no_grad():
            n = self.body(torch.zeros(1, 3, image_size, image_size)).numel()
        self.fc = nn.Linear(n, latent_dim)
        self.latent_relu = latent_relu

    def forward(self, x):
        # Centre the [0, 1] pixels: with all-positive inputs the ReLUs could all die at the first
        # steps, and the encoder then maps every image to one point (seen with NT-Xent).
        z = self.fc(self.body((x - 0.5) * 4.0).flatten(1))
        return torch.relu(z) if self.latent_relu else z

    encode = forward        # the latent state, as AutoEncoderNet.encode
