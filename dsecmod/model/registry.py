"""The named models: every fusion alternative of the paper's Table I and the ablations, on one backbone,
decoder, heads and training. `build_model(name, config)` gives the network; `MODELS` lists the names."""

from __future__ import annotations

from dataclasses import dataclass, replace

from dsecmod.errors import DsecmodError
from dsecmod.model.config import ModelConfig
from dsecmod.model.network import MocNet


@dataclass(frozen=True)
class Variant:
    """What a named model sets in its `ModelConfig`; `paper` is its row in the paper (docs/model.md)."""

    summary: str
    fusion_module: str  # config.FUSION_MODULES
    fusion_stage: str = "every_stage"  # config.FUSION_STAGES
    streams: str = "both"  # config.STREAMS
    etma: bool = True
    channel_attention: bool = True
    spatial_attention: bool = True
    paper: str = ""


MODELS: dict[str, Variant] = {
    "rgb-only": Variant("RGB stream only", "none", "none", "rgb", paper="RGB only"),
    "event-only": Variant("event stream only (E-TMA stem)", "none", "none", "events", paper="Event only"),
    "early-fusion": Variant(
        "RGB and the event windows concatenated at the input, one ResNet", "none", "input", paper="Early fusion"
    ),
    "late-fusion": Variant(
        "two streams decoded separately, concat-conv once at stride 4", "concat", "output", paper="Late fusion"
    ),
    "fpn-fusion": Variant(
        "concat-conv at every stage, cross-stage aggregation", "concat", paper="FPN-Fusion (concat-conv)"
    ),
    "senet": Variant("SE on the concatenation at every stage", "se", paper="SENet"),
    "cbam": Variant("CBAM on the concatenation at every stage", "cbam", paper="CBAM"),
    "ecanet": Variant("ECA on the concatenation at every stage", "eca", paper="ECANet"),
    "efnet": Variant(
        "EFNet-style channel cross-attention at every stage", "cross_attention", paper="EFNet (channel cross-attention)"
    ),
    "renet": Variant("Bi-Directional Calibration at every stage, E-TMA (the paper's model)", "bdc", paper="RENet"),
    "ablation-concat": Variant(
        "concat-conv fusion, windows summed at the input (no E-TMA)",
        "concat",
        etma=False,
        paper="ablation: concat baseline",
    ),
    "ablation-ca": Variant(
        "BDC with channel attention only", "bdc", spatial_attention=False, paper="ablation: + E-TMA + CA"
    ),
    "ablation-sa": Variant(
        "BDC with spatial attention only", "bdc", channel_attention=False, paper="ablation: + E-TMA + SA (no CA)"
    ),
    "ablation-accumulation": Variant(
        "RENet with the windows summed at the input instead of E-TMA",
        "bdc",
        etma=False,
        paper="ablation: input accumulation instead of E-TMA",
    ),
}


def variant_config(name: str, config: ModelConfig | None = None) -> ModelConfig:
    """`config` (sizes, depths, classes; the small reference by default) with the fields of model `name`."""
    if name not in MODELS:
        raise DsecmodError(f"unknown model '{name}'", fix=f"use one of: {', '.join(MODELS)}")
    v = MODELS[name]
    return replace(
        config or ModelConfig(),
        name=name,
        streams=v.streams,
        fusion_stage=v.fusion_stage,
        fusion_module=v.fusion_module,
        etma=v.etma,
        channel_attention=v.channel_attention,
        spatial_attention=v.spatial_attention,
    )


def build_model(name: str, config: ModelConfig | None = None) -> MocNet:
    return MocNet(variant_config(name, config))
