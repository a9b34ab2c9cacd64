"""Fusion modules, one interface: `Fusion(channels)` and `forward(rgb, event) -> fused`, all (N, channels, h, w).

Bi-Directional Calibration (BDC, RENet) and the alternatives of the paper's Table I that fuse features:
concat-conv (FPN-Fusion style), SE, CBAM, ECA (each applied to the concatenation, then a 1x1 conv back to
`channels`) and EFNet-style channel cross-attention.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from dsecmod.model.resnet import conv_bn_relu


class ChannelAttention(nn.Module):
    """CBAM channel attention: sigmoid(MLP(avg-pool) + MLP(max-pool)), reduction 16; (N, C, 1, 1) weights."""

    def __init__(self, channels: int, reduction: int = 16) -> None:
        super().__init__()
        hidden = max(channels // reduction, 1)
        self.mlp = nn.Sequential(
            nn.Conv2d(channels, hidden, 1, bias=False),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, channels, 1, bias=False),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.mlp(x.mean((2, 3), keepdim=True)) + self.mlp(x.amax((2, 3), keepdim=True)))


class SpatialAttention(nn.Module):
    """CBAM spatial attention: sigmoid(7x7 conv of [channel max, channel mean]); (N, 1, h, w) weights."""

    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Conv2d(2, 1, 7, padding=3, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.conv(torch.cat([x.amax(1, keepdim=True), x.mean(1, keepdim=True)], dim=1)))


class SqueezeExcitation(nn.Module):
    """SE: sigmoid(FC(ReLU(FC(avg-pool)))), reduction 16; (N, C, 1, 1) weights."""

    def __init__(self, channels: int, reduction: int = 16) -> None:
        super().__init__()
        hidden = max(channels // reduction, 1)
        self.fc = nn.Sequential(nn.Conv2d(channels, hidden, 1), nn.ReLU(inplace=True), nn.Conv2d(hidden, channels, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.fc(x.mean((2, 3), keepdim=True)))


class EfficientChannelAttention(nn.Module):
    """ECA: a 1D conv across the pooled channels, kernel size adapted to the channel count; (N, C, 1, 1)."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        k = int(abs(math.log2(channels) / 2 + 0.5))
        k = k if k % 2 else k + 1
        self.conv = nn.Conv1d(1, 1, k, padding=k // 2, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = x.mean((2, 3))[:, None, :]  # (N, 1, C)
        return torch.sigmoid(self.conv(pooled))[:, 0, :, None, None]


class BDCFusion(nn.Module):
    """Bi-Directional Calibration as RENet defines it (see docs/model.md); CA and SA can be switched off."""

    def __init__(self, channels: int, channel_attention: bool = True, spatial_attention: bool = True) -> None:
        super().__init__()
        self.rgb_in = nn.Conv2d(channels, channels, 1)
        self.event_in = nn.Conv2d(channels, channels, 1)
        self.ca = nn.ModuleList([ChannelAttention(channels), ChannelAttention(channels)]) if channel_attention else None
        self.sa = nn.ModuleList([SpatialAttention(), SpatialAttention()]) if spatial_attention else None
        self.rgb_out = conv_bn_relu(channels, channels)
        self.event_out = conv_bn_relu(channels, channels)
        self.merge = conv_bn_relu(2 * channels, channels)

    def forward(self, rgb: torch.Tensor, event: torch.Tensor) -> torch.Tensor:
        r, e = self.rgb_in(rgb), self.event_in(event)
        m = r * e
        r, e = r + m, e + m
        for attention in (self.ca, self.sa):
            if attention is not None:  # each modality's attention calibrates the other, with a residual
                of_rgb, of_event = attention
                r, e = r + r * of_event(e), e + e * of_rgb(r)
        r, e = self.rgb_out(r), self.event_out(e)
        merged: torch.Tensor = self.merge(torch.cat([r * e, torch.maximum(r, e)], dim=1))
        return merged


class ConcatFusion(nn.Module):
    """Concat-conv (FPN-Fusion style): 3x3 conv + BN + ReLU of the concatenation."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.merge = conv_bn_relu(2 * channels, channels)

    def forward(self, rgb: torch.Tensor, event: torch.Tensor) -> torch.Tensor:
        merged: torch.Tensor = self.merge(torch.cat([rgb, event], dim=1))
        return merged


class AttentionOnConcat(nn.Module):
    """SE / CBAM / ECA fusion: the attention reweights the concatenation, a 1x1 conv + BN + ReLU merges it."""

    def __init__(self, channels: int, kind: str) -> None:
        super().__init__()
        both = 2 * channels
        self.channel = {"se": SqueezeExcitation, "cbam": ChannelAttention, "eca": EfficientChannelAttention}[kind](both)
        self.spatial = SpatialAttention() if kind == "cbam" else None
        self.merge = conv_bn_relu(both, channels, 1)

    def forward(self, rgb: torch.Tensor, event: torch.Tensor) -> torch.Tensor:
        x = torch.cat([rgb, event], dim=1)
        x = x * self.channel(x)
        if self.spatial is not None:
            x = x * self.spatial(x)
        merged: torch.Tensor = self.merge(x)
        return merged


class ChannelCrossAttention(nn.Module):
    """EFNet-style cross-modal attention over channels (transposed attention: a C x C map per head), both ways:
    each modality queries the other; the two calibrated maps are merged by a 1x1 conv."""

    def __init__(self, channels: int, heads: int = 4) -> None:
        super().__init__()
        self.heads = heads if channels % heads == 0 else 1
        self.query = nn.ModuleList([nn.Conv2d(channels, channels, 1), nn.Conv2d(channels, channels, 1)])
        self.key_value = nn.ModuleList([nn.Conv2d(channels, 2 * channels, 1), nn.Conv2d(channels, 2 * channels, 1)])
        self.temperature = nn.Parameter(torch.ones(2, self.heads, 1, 1))
        self.project = nn.ModuleList([nn.Conv2d(channels, channels, 1), nn.Conv2d(channels, channels, 1)])
        self.merge = conv_bn_relu(2 * channels, channels, 1)

    def attend(self, i: int, x: torch.Tensor, other: torch.Tensor) -> torch.Tensor:
        n, c, h, w = x.shape
        q = self.query[i](x).reshape(n, self.heads, c // self.heads, h * w)
        k, v = (t.reshape(n, self.heads, c // self.heads, h * w) for t in self.key_value[i](other).chunk(2, dim=1))
        q, k = nn.functional.normalize(q, dim=-1), nn.functional.normalize(k, dim=-1)
        attention = torch.softmax(q @ k.transpose(-2, -1) * self.temperature[i], dim=-1)
        attended: torch.Tensor = x + self.project[i]((attention @ v).reshape(n, c, h, w))
        return attended

    def forward(self, rgb: torch.Tensor, event: torch.Tensor) -> torch.Tensor:
        merged: torch.Tensor = self.merge(torch.cat([self.attend(0, rgb, event), self.attend(1, event, rgb)], dim=1))
        return merged


def make_fusion(kind: str, channels: int, channel_attention: bool = True, spatial_attention: bool = True) -> nn.Module:
    """The fusion module of `kind` (one of config.FUSION_MODULES but none) for `channels`-channel maps."""
    if kind == "bdc":
        return BDCFusion(channels, channel_attention, spatial_attention)
    if kind == "concat":
        return ConcatFusion(channels)
    if kind == "cross_attention":
        return ChannelCrossAttention(channels)
    return AttentionOnConcat(channels, kind)
