"""The named models: every fusion alternative of the paper's Table I and the ablations, on one backbone,
decoder, heads and training. `build_model(name, config)` gives the network; `MODELS` lists the names."""

from __future__ import annotations

from dataclasses import dataclass, replace

from dsecmod.model.config import ModelConfig
from dsecmod.model.network import MocNet
from dsecmod.registry import Registry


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


MODELS: Registry[Variant] = Registry("model")
"""Every named model, in the order of docs/model.md's table."""
MODELS.register("rgb-only", Variant("RGB stream only", "none", "none", "rgb", paper="RGB only"))
MODELS.register("event-only", Variant("event stream only (E-TMA stem)", "none", "none", "events", paper="Event only"))
MODELS.register(
    "early-fusion",
    Variant("RGB and the event windows concatenated at the input, one ResNet", "none", "input", paper="Early fusion"),
)
MODELS.register(
    "late-fusion",
    Variant("two streams decoded separately, concat-conv once at stride 4", "concat", "output", paper="Late fusion"),
)
MODELS.register(
    "fpn-fusion",
    Variant("concat-conv at every stage, cross-stage aggregation", "concat", paper="FPN-Fusion (concat-conv)"),
)
MODELS.register("senet", Variant("SE on the concatenation at every stage", "se", paper="SENet"))
MODELS.register("cbam", Variant("CBAM on the concatenation at every stage", "cbam", paper="CBAM"))
MODELS.register("ecanet", Variant("ECA on the concatenation at every stage", "eca", paper="ECANet"))
MODELS.register(
    "efnet",
    Variant(
        "EFNet-style channel cross-attention at every stage", "cross_attention", paper="EFNet (channel cross-attention)"
    ),
)
MODELS.register(
    "renet", Variant("Bi-Directional Calibration at every stage, E-TMA (the paper's model)", "bdc", paper="RENet")
)
MODELS.register(
    "ablation-concat",
    Variant(
        "concat-conv fusion, windows summed at the input (no E-TMA)",
        "concat",
        etma=False,
        paper="ablation: concat baseline",
    ),
)
MODELS.register(
    "ablation-ca",
    Variant("BDC with channel attention only", "bdc", spatial_attention=False, paper="ablation: + E-TMA + CA"),
)
MODELS.register(
    "ablation-sa",
    Variant("BDC with spatial attention only", "bdc", channel_attention=False, paper="ablation: + E-TMA + SA (no CA)"),
)
MODELS.register(
    "ablation-accumulation",
    Variant(
        "RENet with the windows summed at the input instead of E-TMA",
        "bdc",
        etma=False,
        paper="ablation: input accumulation instead of E-TMA",
    ),
)


def variant_config(name: str, config: ModelConfig | None = None) -> ModelConfig:
    """`config` (sizes, depths, classes; the small reference by default) with the fields of model `name`."""
    v = MODELS[name]  # an unknown name lists the known ones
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
    """The network of model `name` (a name of MODELS; an unknown one is a DsecmodError listing them) at the sizes of
    `config` (the small reference by default)."""
    return MocNet(variant_config(name, config))
