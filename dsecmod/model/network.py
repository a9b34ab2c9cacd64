"""The two-stream MOC network of RENet and its fusion alternatives, one class configured by `ModelConfig`
(streams, fusion_stage, fusion_module).

Per frame (the backbone is shared over the K frames): RGB ResNet and event ResNet (E-TMA stem), event features
projected to the RGB channel count, each stream decoded by three upsampling stages to stride 4; middle fusions
fuse at every stage (stem, layer1..4, upsampled output) and aggregate across stages; the K frames' features are
concatenated along channels before the MOC heads. See docs/model.md for the variants.
"""

from __future__ import annotations

from typing import cast

import torch
import torch.nn.functional as F
from torch import nn

from dsecmod.model.config import ModelConfig
from dsecmod.model.etma import ETMA, InputAccumulation
from dsecmod.model.fusion import make_fusion
from dsecmod.model.heads import MocHeads
from dsecmod.model.inputs import InputNormalisation
from dsecmod.model.resnet import ResNet, conv_bn_relu, init_weights, resnet_stem


def resize(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear up, average-pool down."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    if x.shape[-1] < size[-1]:
        return F.interpolate(x, size=size, mode="bilinear", align_corners=False)
    return F.adaptive_avg_pool2d(x, size)


class Decoder(nn.Module):
    """Three upsampling stages (x2 bilinear, 3x3 conv + BN + ReLU): stride 32 -> 4, 4w / 2w / w channels
    (256 / 128 / 64 for the standard width)."""

    def __init__(self, c_in: int, width: int) -> None:
        super().__init__()
        widths = (4 * width, 2 * width, width)
        self.stages = nn.ModuleList(conv_bn_relu(a, b) for a, b in zip((c_in, *widths[:-1]), widths))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for stage in self.stages:
            x = stage(F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False))
        return x


class MocNet(nn.Module):
    """forward(rgb (B, K, 3, H, W), events (B, K, W_n, C, H, W)) -> {'hm', 'mov', 'wh'} (see heads.MocHeads).
    Inputs: uint8 as the batch of docs/model.md, or float32 already normalised (inputs.InputNormalisation)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.normalise = InputNormalisation()
        w, stage = config.width, config.fusion_stage
        attention_switches = config.channel_attention, config.spatial_attention  # BDC's
        event_inputs = config.windows * config.event_channels
        self.rgb: ResNet | None = None
        self.event: ResNet | None = None
        self.rgb_decoder: Decoder | None = None
        self.event_decoder: Decoder | None = None
        if config.uses_rgb:
            self.rgb = ResNet(config.rgb_depth, resnet_stem(3 + (event_inputs if stage == "input" else 0), w), w)
            self.rgb_decoder = Decoder(self.rgb.channels[-1], w)
        if config.uses_events and stage != "input":
            stem = (
                ETMA(config.windows, config.event_channels, w)
                if config.etma
                else InputAccumulation(config.event_channels, w)
            )
            self.event = ResNet(config.event_depth, stem, w)
            target = self.rgb.channels if self.rgb is not None else self.event.channels
            self.event_projection = nn.ModuleList(
                nn.Identity() if a == b else nn.Conv2d(a, b, 1) for a, b in zip(self.event.channels, target)
            )
            self.event_decoder = Decoder(target[-1], w)
        self.fusions: nn.ModuleList | None = None
        self.aggregation: nn.ModuleList | None = None
        self.late_fusion: nn.Module | None = None
        if stage == "every_stage":
            assert self.rgb is not None  # a fusion reads both streams (ModelConfig.uses_rgb)
            channels = [*self.rgb.channels, w]  # stem, layer1..4, upsampled output
            self.fusions = nn.ModuleList(make_fusion(config.fusion_module, c, *attention_switches) for c in channels)
            self.aggregation = nn.ModuleList(conv_bn_relu(c + prev, c) for prev, c in zip(channels, channels[1:]))
        elif stage == "output":
            self.late_fusion = make_fusion(config.fusion_module, w, *attention_switches)
        self.heads = MocHeads(w, config.K, config.num_classes, config.head_channels)
        for part in (self.rgb_decoder, self.event_decoder, self.fusions, self.aggregation, self.late_fusion):
            if part is not None:
                init_weights(part)

    def frame_features(self, rgb: torch.Tensor | None, events: torch.Tensor | None) -> torch.Tensor:
        """Per-frame features (N, w, H/4, W/4) of N frames: rgb (N, 3, H, W), events (N, W_n, C, H, W), uint8 as
        the batch carries them (normalised here, on the model's device) or float32 already normalised."""
        rgb, events = self.normalise(rgb, events)
        if self.config.fusion_stage == "input":
            rgb = torch.cat([rgb, events.flatten(1, 2)], dim=1)
        rgb_stages = self.rgb.stages(rgb) if self.rgb is not None else None
        event_stages = None
        if self.event is not None:
            event_stages = [p(x) for p, x in zip(self.event_projection, self.event.stages(events))]
        if rgb_stages is None:
            assert self.event_decoder is not None and event_stages is not None  # an events-only variant
            return cast(torch.Tensor, self.event_decoder(event_stages[-1]))
        assert self.rgb_decoder is not None  # built with self.rgb
        if event_stages is None:
            return cast(torch.Tensor, self.rgb_decoder(rgb_stages[-1]))
        assert self.event_decoder is not None  # built with self.event
        rgb_up, event_up = self.rgb_decoder(rgb_stages[-1]), self.event_decoder(event_stages[-1])
        if self.late_fusion is not None:
            return cast(torch.Tensor, self.late_fusion(rgb_up, event_up))
        assert self.fusions is not None and self.aggregation is not None  # both streams, fused at every stage
        fused = [f(r, e) for f, r, e in zip(self.fusions, [*rgb_stages, rgb_up], [*event_stages, event_up])]
        features: torch.Tensor = fused[0]
        for aggregate, current in zip(self.aggregation, fused[1:]):
            features = aggregate(torch.cat([current, resize(features, current.shape[-2:])], dim=1))
        return features

    def forward(self, rgb: torch.Tensor | None, events: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """The stream a variant does not read may be None (and is ignored if given)."""
        rgb = rgb if self.config.uses_rgb else None
        events = events if self.config.uses_events else None
        first = rgb if rgb is not None else events
        if first is None:
            raise ValueError(f"the {self.config.name} variant needs its input stream(s), got None")
        b, k = first.shape[:2]
        features = self.frame_features(
            None if rgb is None else rgb.flatten(0, 1), None if events is None else events.flatten(0, 1)
        )
        outputs: dict[str, torch.Tensor] = self.heads(features.reshape(b, k, *features.shape[1:]))
        return outputs
