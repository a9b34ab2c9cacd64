"""Model and training configurations: frozen dataclasses, loaded from YAML in annotations/model/.

`ModelConfig` fixes the network (streams and their fusion, encoder depths, K, input size, classes); `TrainConfig`
the schedule. The shipped files: `small` (the reference model: ResNet-18 for both streams, 288x288, K = 3), `paper`
(the paper's schedule) and `cpu-fast` (a schedule small enough for a CPU).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any, TypeVar

from dsecmod.errors import DsecmodError
from dsecmod.files import load_annotation
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.records import config_from_data

STREAMS = ("rgb", "events", "both")
FUSION_STAGES = ("none", "input", "output", "every_stage")
"""none: one stream; input: RGB and event channels concatenated into one ResNet; output: the two decoded streams
fused once at stride 4; every_stage: fused at the stem, layer1..4 and the upsampled output, aggregated across
stages."""
FUSION_MODULES = ("none", "concat", "se", "cbam", "eca", "cross_attention", "bdc")
"""The module that fuses two feature maps (model.fusion.make_fusion); none where no module fuses (one stream, or
the input concatenation)."""
RESNET_DEPTHS = (18, 34, 50, 101)

LEGACY_FUSION: dict[str, tuple[str, str, str]] = {
    "rgb": ("rgb", "none", "none"),
    "event": ("events", "none", "none"),
    "early": ("both", "input", "none"),
    "late": ("both", "output", "concat"),
    **{module: ("both", "every_stage", module) for module in FUSION_MODULES[1:]},
}
"""The one `fusion:` key of earlier configs and checkpoints -> (streams, fusion_stage, fusion_module)."""


@dataclass(frozen=True)
class ModelConfig:
    """The two-stream MOC network. Sizes are in pixels of the network input (H, W)."""

    name: str = "renet"
    streams: str = "both"
    fusion_stage: str = "every_stage"
    fusion_module: str = "bdc"
    rgb_depth: int = 18
    event_depth: int = 18
    width: int = 64  # the ResNet base width (64 in the standard ResNet); decoder and heads scale with it
    K: int = 3  # frames per clip; the key frame is frame K // 2
    input_size: tuple[int, int] = (288, 288)  # (H, W)
    windows: int = 3  # event windows per frame, ordered shortest to longest
    event_channels: int = 2  # channels per window (2: OFF/ON polarity histogram)
    taxonomy: str = "moving"  # annotations/taxonomies/<name>; 'moving' is the class-agnostic release
    etma: bool = True  # E-TMA over the windows; False: the windows are summed into one image (input accumulation)
    channel_attention: bool = True  # BDC switches
    spatial_attention: bool = True
    head_channels: int = 256
    max_objects: int = 32  # target slots per clip (the DSEC-MOD release has at most 10 objects in a frame)
    down_ratio: int = 4  # output stride of the heads

    def __post_init__(self) -> None:
        check_choice("streams", self.streams, STREAMS)
        check_choice("fusion_stage", self.fusion_stage, FUSION_STAGES)
        check_choice("fusion_module", self.fusion_module, FUSION_MODULES)
        check_fusion(self.streams, self.fusion_stage, self.fusion_module)
        check_choice("rgb_depth", self.rgb_depth, RESNET_DEPTHS)
        check_choice("event_depth", self.event_depth, RESNET_DEPTHS)
        load_taxonomy(self.taxonomy)  # an unknown taxonomy fails here, with the known ones listed
        h, w = self.input_size
        if h % 32 or w % 32:
            raise DsecmodError(
                f"model input_size {self.input_size} is not a multiple of 32",
                fix="use e.g. 288x288 (the paper) or 96x96",
            )
        if self.K < 1 or self.windows < 1 or self.event_channels < 1 or self.width < 8:
            raise DsecmodError(
                "model K, windows, event_channels must be >= 1 and width >= 8", fix="correct the model config"
            )

    @property
    def output_size(self) -> tuple[int, int]:
        return self.input_size[0] // self.down_ratio, self.input_size[1] // self.down_ratio

    @property
    def num_classes(self) -> int:
        return len(load_taxonomy(self.taxonomy).classes)

    @property
    def key_frame(self) -> int:
        return self.K // 2

    @property
    def uses_rgb(self) -> bool:
        return self.streams != "events"

    @property
    def uses_events(self) -> bool:
        return self.streams != "rgb"


@dataclass(frozen=True)
class TrainConfig:
    """An optimisation schedule (Adam, step decay of the learning rate at the given epochs) and the training views.

    Training views are windows of the frame `zoom` times its size (< 1 crops, > 1 expands past the borders),
    resampled to `crop_size` (None: the model's input_size). The network is fully convolutional: with a crop_size
    below input_size and zoom ~ crop_size / input_size it trains on crops at the scale it predicts whole frames at
    (objects keep their size in cells, at a fraction of the cost per step)."""

    name: str = "paper"
    lr: float = 5e-4
    lr_steps: tuple[int, ...] = (10, 15)  # epochs at which lr is multiplied by lr_decay
    lr_decay: float = 0.1
    epochs: int = 30
    batch_size: int = 7
    weight_decay: float = 0.0
    crop_size: tuple[int, int] | None = None  # (H, W), multiples of 32
    zoom: tuple[float, float] = (0.6, 1.5)
    shuffle_buffer: int = 64  # clips drawn at random from a buffer of this many (shards hold consecutive clips)

    def __post_init__(self) -> None:
        if not 0 < self.zoom[0] <= self.zoom[1]:
            raise DsecmodError(
                f"train zoom {self.zoom} is not a range of positive factors (low <= high)",
                fix="use e.g. zoom: [0.6, 1.5]",
            )
        if self.crop_size is not None and (len(self.crop_size) != 2 or any(v <= 0 or v % 32 for v in self.crop_size)):
            raise DsecmodError(
                f"train crop_size {self.crop_size} is not (H, W) in positive multiples of 32",
                fix="use e.g. crop_size: [128, 160], or leave it out to train on input_size views",
            )
        if self.shuffle_buffer < 1:
            raise DsecmodError("train shuffle_buffer must be >= 1", fix="use e.g. shuffle_buffer: 64")

    def view_config(self, model: ModelConfig) -> ModelConfig:
        """The model config seen by training's inputs and targets: input_size replaced by crop_size."""
        return model if self.crop_size is None else replace(model, input_size=self.crop_size)


Config = TypeVar("Config", ModelConfig, TrainConfig)


def check_choice(field: str, value: Any, choices: tuple[object, ...]) -> None:
    """Refuse a model config value that is none of `choices`: a DsecmodError listing them."""
    if value not in choices:
        raise DsecmodError(f"model {field} '{value}' is unknown", fix=f"use one of: {', '.join(map(str, choices))}")


def check_fusion(streams: str, stage: str, module: str) -> None:
    """One stream fuses nothing; two fuse at a stage, with a module unless the stage is the input."""
    if (streams == "both") != (stage != "none"):
        raise DsecmodError(
            f"model streams '{streams}' with fusion_stage '{stage}'",
            fix="fusion_stage none for one stream; input, output or every_stage for both",
        )
    if (stage in ("none", "input")) != (module == "none"):
        raise DsecmodError(
            f"model fusion_stage '{stage}' with fusion_module '{module}'",
            fix="fusion_module none for fusion_stage none or input; a module for output or every_stage",
        )


def legacy_fusion(data: dict[str, Any], where: str) -> dict[str, Any]:
    """`data` with an earlier config's `fusion: VALUE` replaced by the three keys of LEGACY_FUSION."""
    if "fusion" not in data:
        return data
    value = data["fusion"]
    if value not in LEGACY_FUSION or {"streams", "fusion_stage", "fusion_module"} & set(data):
        raise DsecmodError(
            f"model fusion '{value}' cannot be read",
            where,
            fix="give streams, fusion_stage and fusion_module (docs/model.md) instead of fusion",
        )
    rest = {k: v for k, v in data.items() if k != "fusion"}
    return {**rest, **dict(zip(("streams", "fusion_stage", "fusion_module"), LEGACY_FUSION[value]))}


def config_from_dict(
    cls: type[Config], data: dict[str, Any], where: str, defaults: dict[str, Any] | None = None
) -> Config:
    """A frozen config from a plain dict (YAML or a checkpoint), keys it leaves out from `defaults` (else the
    fields' defaults): unknown keys and values of the wrong type are an error naming `where` (records.config_from_data).
    A model config's earlier `fusion` key is read through LEGACY_FUSION."""
    if cls is ModelConfig and isinstance(data, dict):
        data = legacy_fusion(data, where)
    return config_from_data(cls, data, where, "model config" if cls is ModelConfig else "train config", None, defaults)


def config_to_dict(config: ModelConfig | TrainConfig) -> dict[str, Any]:
    """`config` as a plain dict, as a checkpoint and run.yaml hold it."""
    return asdict(config)


def load_model_config(name: str = "small", **overrides: Any) -> ModelConfig:
    """annotations/model/<name>.yaml (its `model:` section), then `overrides`."""
    data = load_annotation("model", name, "model config")
    if "model" not in data:
        raise DsecmodError(f"model config '{name}' has no 'model' section", fix="use a file with a model: section")
    return replace(config_from_dict(ModelConfig, data["model"] or {}, f"annotations/model/{name}.yaml"), **overrides)


def load_train_config(name: str = "paper") -> TrainConfig:
    """annotations/model/<name>.yaml (its `train:` section)."""
    data = load_annotation("model", name, "training config")
    if "train" not in data:
        raise DsecmodError(f"config '{name}' has no 'train' section", fix="use paper or cpu-fast")
    return config_from_dict(TrainConfig, data["train"] or {}, f"annotations/model/{name}.yaml", {"name": name})
