"""A network prepared for inference: every BatchNorm folded into the convolution before it, channels-last memory
(oneDNN's fast layout on CPU). Same outputs as the eval-mode network to float rounding (tested), fewer passes over
memory (tools/bench/bench_model.py)."""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from dsecmod.model.network import MocNet


def fold_batchnorm(module: nn.Module) -> None:
    """In place: each Conv2d directly followed by a BatchNorm2d in a Sequential becomes one Conv2d (+ Identity)."""
    for child in module.modules():
        if isinstance(child, nn.Sequential):
            for i in range(len(child) - 1):
                conv, norm = child[i], child[i + 1]
                if isinstance(conv, nn.Conv2d) and isinstance(norm, nn.BatchNorm2d):
                    child[i] = fuse_conv_bn_eval(conv, norm)
                    child[i + 1] = nn.Identity()


def prepare_for_inference(model: MocNet) -> MocNet:
    """A copy of `model` in eval mode with BatchNorm folded and channels-last weights; `model` is untouched."""
    fast = copy.deepcopy(model).eval()
    fold_batchnorm(fast)
    fast.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # in place; the stubs omit memory_format
    return fast
