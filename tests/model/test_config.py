"""The shipped model and training configs load; unknown keys and names are clear errors."""

from __future__ import annotations

import pytest

from dsecmod.errors import DsecmodError
from dsecmod.model.config import ModelConfig, config_from_dict, load_model_config, load_train_config


def test_shipped_configs() -> None:
    small = load_model_config("small")
    assert small == ModelConfig() and small.input_size == (288, 288) and small.K == 3 and small.num_classes == 1
    assert small.output_size == (72, 72) and small.key_frame == 1
    fast = load_model_config("cpu-fast")
    assert fast.width == 16 and fast.input_size == (96, 96)
    paper = load_train_config("paper")
    assert (paper.lr, paper.lr_steps, paper.lr_decay, paper.epochs, paper.batch_size) == (5e-4, (10, 15), 0.1, 30, 7)
    assert load_train_config("cpu-fast").epochs < paper.epochs
    assert load_model_config("small", fusion="rgb").fusion == "rgb"


def test_config_errors() -> None:
    with pytest.raises(DsecmodError, match="unknown ModelConfig keys \\['depth'\\]"):
        config_from_dict(ModelConfig, {"depth": 18}, "x.yaml")
    with pytest.raises(DsecmodError, match="unknown model config 'huge'"):
        load_model_config("huge")
    with pytest.raises(DsecmodError, match="rgb_depth '20' is unknown"):
        ModelConfig(rgb_depth=20)
