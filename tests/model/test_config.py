"""The shipped model and training configs load; unknown keys and names are clear errors."""

from __future__ import annotations

import pytest

from dsecmod.errors import DsecmodError
from dsecmod.model.config import ModelConfig, TrainConfig, config_from_dict, load_model_config, load_train_config


def test_shipped_configs() -> None:
    small = load_model_config("small")
    assert small == ModelConfig() and small.input_size == (288, 288) and small.K == 3 and small.num_classes == 1
    assert small.output_size == (72, 72) and small.key_frame == 1
    fast = load_model_config("cpu-fast")
    assert fast.width == 16 and fast.input_size == (96, 96)
    paper = load_train_config("paper")
    assert (paper.lr, paper.lr_steps, paper.lr_decay, paper.epochs, paper.batch_size) == (5e-4, (10, 15), 0.1, 30, 7)
    assert load_train_config("cpu-fast").epochs < paper.epochs
    assert not load_model_config("small", streams="rgb", fusion_stage="none", fusion_module="none").uses_events
    assert paper.crop_size is None and paper.view_config(small) == small  # the paper trains on whole views


def test_earlier_fusion_key_is_read() -> None:
    """Configs and checkpoints written before the split: `fusion: VALUE` maps to the three keys."""
    where = "old.yaml"
    assert config_from_dict(ModelConfig, {"fusion": "bdc"}, where) == ModelConfig()
    late = config_from_dict(ModelConfig, {"fusion": "late"}, where)
    assert (late.streams, late.fusion_stage, late.fusion_module) == ("both", "output", "concat")
    event = config_from_dict(ModelConfig, {"fusion": "event"}, where)
    assert (event.streams, event.uses_rgb) == ("events", False)
    with pytest.raises(DsecmodError, match="fusion 'sum' cannot be read"):
        config_from_dict(ModelConfig, {"fusion": "sum"}, where)
    with pytest.raises(DsecmodError, match="cannot be read"):
        config_from_dict(ModelConfig, {"fusion": "bdc", "fusion_module": "se"}, where)


def test_training_views_are_crops_of_the_prediction_scale() -> None:
    model, train = load_model_config("sanity"), load_train_config("sanity")
    assert model.input_size == (256, 320) and train.crop_size == (128, 160)
    view = train.view_config(model)
    assert view.input_size == train.crop_size and view.output_size == (32, 40)
    assert view == ModelConfig(**{**model.__dict__, "input_size": (128, 160)})
    # the zoom range keeps objects at about the scale the whole frame is predicted at (640x480 -> 320x256)
    assert train.zoom[0] < 160 / 320 < train.zoom[1]
    with pytest.raises(DsecmodError, match="crop_size \\(100, 160\\) is not \\(H, W\\) in positive multiples of 32"):
        TrainConfig(crop_size=(100, 160))
    with pytest.raises(DsecmodError, match="shuffle_buffer must be >= 1"):
        TrainConfig(shuffle_buffer=0)
    with pytest.raises(DsecmodError, match="^mine.yaml: train zoom"):  # a bad value names its file
        config_from_dict(TrainConfig, {"zoom": [2.0, 1.0]}, "mine.yaml")


def test_config_errors() -> None:
    with pytest.raises(DsecmodError, match="unknown model config keys \\['depth'\\]"):
        config_from_dict(ModelConfig, {"depth": 18}, "x.yaml")
    with pytest.raises(DsecmodError, match="^x.yaml: model config K is '3', expected int"):
        config_from_dict(ModelConfig, {"K": "3"}, "x.yaml")
    with pytest.raises(
        DsecmodError, match="unknown train config keys \\['learning_rate'\\]. Fix: use only: batch_size"
    ):
        config_from_dict(TrainConfig, {"learning_rate": 1.0}, "x.yaml")
    with pytest.raises(DsecmodError, match="unknown model config 'huge'"):
        load_model_config("huge")
    with pytest.raises(DsecmodError, match="rgb_depth '20' is unknown"):
        ModelConfig(rgb_depth=20)
    with pytest.raises(DsecmodError, match="train zoom \\(1.5, 0.5\\) is not a range"):
        TrainConfig(zoom=(1.5, 0.5))
