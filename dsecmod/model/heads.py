"""MOC heads ("Actions as Moving Points"): on the K frames' features concatenated along channels, the key-frame
centre heatmap and the per-frame movement of the centre; the per-frame box size from each frame's own features."""

from __future__ import annotations

import torch
from torch import nn

HEATMAP_PRIOR_BIAS = -2.19  # CenterNet's: sigmoid(-2.19) = 0.1, so the focal loss starts stable


def head(c_in: int, hidden: int, c_out: int) -> nn.Sequential:
    """One head: a 3x3 convolution to `hidden` channels, ReLU, and a 1x1 convolution to `c_out` channels."""
    return nn.Sequential(nn.Conv2d(c_in, hidden, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(hidden, c_out, 1))


class MocHeads(nn.Module):
    """(B, K, C, h, w) frame features -> hm (B, classes, h, w) logits, mov (B, 2K, h, w), wh (B, 2K, h, w).

    mov and wh channels are per frame: [x_0, y_0, x_1, y_1, ...] (movement) and [w_0, h_0, w_1, h_1, ...] (size),
    in output-grid pixels."""

    def __init__(self, channels: int, K: int, num_classes: int, hidden: int) -> None:
        super().__init__()
        self.hm = head(K * channels, hidden, num_classes)
        self.mov = head(K * channels, hidden, 2 * K)
        self.wh = head(channels, hidden, 2)
        nn.init.constant_(self.hm[-1].get_parameter("bias"), HEATMAP_PRIOR_BIAS)

    def forward(self, features: torch.Tensor) -> dict[str, torch.Tensor]:
        b, k, c, h, w = features.shape
        stacked = features.reshape(b, k * c, h, w)
        wh = self.wh(features.reshape(b * k, c, h, w)).reshape(b, 2 * k, h, w)
        return {"hm": self.hm(stacked), "mov": self.mov(stacked), "wh": wh}
