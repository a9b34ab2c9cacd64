"""ResNet-18/34/50/101 built here (torchvision does not import beside the CPU torch of this project).

`ResNet.stages(x)` returns the five stage outputs a two-stream network fuses: stem (stride 4), layer1 (4),
layer2 (8), layer3 (16), layer4 (32). The stem can be replaced (the event stream uses E-TMA as its stem).
"""

from __future__ import annotations

import torch
from torch import nn

LAYOUTS = {
    18: ("basic", (2, 2, 2, 2)),
    34: ("basic", (3, 4, 6, 3)),
    50: ("bottleneck", (3, 4, 6, 3)),
    101: ("bottleneck", (3, 4, 23, 3)),
}


def conv_bn_relu(c_in: int, c_out: int, kernel: int = 3, stride: int = 1) -> nn.Sequential:
    """A convolution (padding `kernel // 2`, no bias), batch norm and ReLU."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride, kernel // 2, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)
    )


class BasicBlock(nn.Module):
    """ResNet-18/34's residual block: two 3x3 convolutions (the first with `stride`), `planes` channels out."""

    expansion = 1

    def __init__(self, c_in: int, planes: int, stride: int) -> None:
        super().__init__()
        c_out = planes * self.expansion
        self.body = nn.Sequential(
            nn.Conv2d(c_in, planes, 3, stride, 1, bias=False),
            nn.BatchNorm2d(planes),
            nn.ReLU(inplace=True),
            nn.Conv2d(planes, c_out, 3, 1, 1, bias=False),
            nn.BatchNorm2d(c_out),
        )
        self.shortcut = shortcut(c_in, c_out, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.shortcut(x))


class Bottleneck(nn.Module):
    """ResNet-50/101's residual block: 1x1, 3x3 (with `stride`) and 1x1 convolutions, `4 * planes` channels out."""

    expansion = 4

    def __init__(self, c_in: int, planes: int, stride: int) -> None:
        super().__init__()
        c_out = planes * self.expansion
        self.body = nn.Sequential(
            nn.Conv2d(c_in, planes, 1, bias=False),
            nn.BatchNorm2d(planes),
            nn.ReLU(inplace=True),
            nn.Conv2d(planes, planes, 3, stride, 1, bias=False),
            nn.BatchNorm2d(planes),
            nn.ReLU(inplace=True),
            nn.Conv2d(planes, c_out, 1, bias=False),
            nn.BatchNorm2d(c_out),
        )
        self.shortcut = shortcut(c_in, c_out, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.shortcut(x))


def shortcut(c_in: int, c_out: int, stride: int) -> nn.Module:
    """A block's residual path: the identity where the shape is kept, else a strided 1x1 convolution with batch norm."""
    if stride == 1 and c_in == c_out:
        return nn.Identity()
    return nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))


def resnet_stem(c_in: int, width: int) -> nn.Sequential:
    """The standard stem: 7x7 stride-2 conv, BN, ReLU, 3x3 stride-2 max-pool (stride 4, `width` channels)."""
    return nn.Sequential(
        nn.Conv2d(c_in, width, 7, 2, 3, bias=False), nn.BatchNorm2d(width), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2, 1)
    )


class ResNet(nn.Module):
    """A ResNet of `depth` after `stem` (a module giving `width` channels at stride 4)."""

    def __init__(self, depth: int, stem: nn.Module, width: int = 64) -> None:
        super().__init__()
        kind, blocks = LAYOUTS[depth]
        block = BasicBlock if kind == "basic" else Bottleneck
        self.stem = stem
        self.channels = [width]  # channels of each stage output, stem first
        layers = []
        c_in = width
        for i, n in enumerate(blocks):
            planes = width * 2**i
            stage = []
            for j in range(n):
                stage.append(block(c_in, planes, 2 if (i > 0 and j == 0) else 1))
                c_in = planes * block.expansion
            layers.append(nn.Sequential(*stage))
            self.channels.append(c_in)
        self.layers = nn.ModuleList(layers)
        init_weights(self)

    def stages(self, x: torch.Tensor) -> list[torch.Tensor]:
        out = [self.stem(x)]
        for layer in self.layers:
            out.append(layer(out[-1]))
        return out


def init_weights(module: nn.Module) -> None:
    """He init for convolutions, BN at weight 1 / bias 0 (the ResNet paper's)."""
    for m in module.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
