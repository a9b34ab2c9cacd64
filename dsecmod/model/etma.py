"""E-TMA (event temporal multi-scale aggregation) and its ablation, input accumulation.

E-TMA: one shared projection (3x3 stride-2 conv, BN, ReLU) applied to every window, max-pool with kernel =
stride 2, 3, 4 for the short, middle and long window (longer windows carry more motion blur, so coarser scales),
nearest upsampling to the finest size, concatenation, 3x3 conv + BN + ReLU. The output has the stride (4) and
channel count of a ResNet stem, so it replaces the event encoder's stem.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from dsecmod.model.resnet import conv_bn_relu, resnet_stem


def pool_kernels(windows: int) -> tuple[int, ...]:
    """2, 3, 4 for three windows; more windows continue the sequence."""
    return tuple(range(2, 2 + windows))


class ETMA(nn.Module):
    """(N, W_n, C, H, W) -> (N, width, H/4, W/4)."""

    def __init__(self, windows: int, channels: int, width: int) -> None:
        super().__init__()
        self.projection = conv_bn_relu(channels, width, 3, 2)
        self.pools = nn.ModuleList(nn.MaxPool2d(k, k) for k in pool_kernels(windows))
        self.merge = conv_bn_relu(windows * width, width, 3)

    def forward(self, events: torch.Tensor) -> torch.Tensor:
        n, w, c, h, wd = events.shape
        projected = self.projection(events.reshape(n * w, c, h, wd)).reshape(n, w, -1, h // 2, wd // 2)
        finest = (h // 4, wd // 4)
        scales = [
            F.interpolate(pool(projected[:, i]), size=finest, mode="nearest") for i, pool in enumerate(self.pools)
        ]
        merged: torch.Tensor = self.merge(torch.cat(scales, dim=1))
        return merged


class InputAccumulation(nn.Module):
    """The ablation of E-TMA: the windows are summed into one C-channel image before a standard ResNet stem."""

    def __init__(self, channels: int, width: int) -> None:
        super().__init__()
        self.stem = resnet_stem(channels, width)

    def forward(self, events: torch.Tensor) -> torch.Tensor:
        stem: torch.Tensor = self.stem(events.sum(dim=1))
        return stem
