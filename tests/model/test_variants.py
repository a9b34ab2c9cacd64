"""Every named model runs forward and backward with the heads' shapes; deeper encoders and classes configure."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from dsecmod.errors import DsecmodError
from dsecmod.model.config import ModelConfig
from dsecmod.model.loss import moc_loss
from dsecmod.model.registry import MODELS, build_model


def check_forward_backward(config: ModelConfig, name: str, batch: dict[str, torch.Tensor]) -> None:
    torch.manual_seed(0)
    model = build_model(name, config)
    out = model(batch["rgb"], batch["events"])
    b, (h, w), k = batch["rgb"].shape[0], config.output_size, config.K
    assert out["hm"].shape == (b, config.num_classes, h, w)
    assert out["mov"].shape == (b, 2 * k, h, w) and out["wh"].shape == (b, 2 * k, h, w)
    loss = moc_loss(out, batch)["loss"]
    assert torch.isfinite(loss)
    loss.backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None for g in grads), "a parameter takes no part in the loss"
    assert all(torch.isfinite(g).all() for g in grads)


@pytest.mark.parametrize("name", list(MODELS))
def test_variant_forward_backward(name: str, tiny: ModelConfig, tiny_batch: dict[str, torch.Tensor]) -> None:
    check_forward_backward(tiny, name, tiny_batch)


def test_variants_differ_in_what_they_read(tiny: ModelConfig, tiny_batch: dict[str, torch.Tensor]) -> None:
    """RGB-only ignores events, event-only ignores RGB, RENet reads both."""
    changed_events = {**tiny_batch, "events": torch.rand_like(tiny_batch["events"])}
    changed_rgb = {**tiny_batch, "rgb": torch.randn_like(tiny_batch["rgb"])}
    for name, same_with_events, same_with_rgb in (
        ("rgb-only", True, False),
        ("event-only", False, True),
        ("renet", False, False),
    ):
        torch.manual_seed(0)
        model = build_model(name, tiny).eval()
        with torch.no_grad():
            base = model(tiny_batch["rgb"], tiny_batch["events"])["hm"]
            events = model(changed_events["rgb"], changed_events["events"])["hm"]
            rgb = model(changed_rgb["rgb"], changed_rgb["events"])["hm"]
        assert torch.equal(base, events) == same_with_events, name
        assert torch.equal(base, rgb) == same_with_rgb, name
        if same_with_events or same_with_rgb:  # the stream it does not read may be left out
            with torch.no_grad():
                alone = model(
                    None if same_with_rgb else tiny_batch["rgb"], None if same_with_events else tiny_batch["events"]
                )["hm"]
            assert torch.equal(base, alone), name


def test_deeper_rgb_encoder_and_eight_classes(tiny: ModelConfig, tiny_batch: dict[str, torch.Tensor]) -> None:
    config = replace(tiny, rgb_depth=50, taxonomy="dsec-mod")
    assert config.num_classes == 8
    batch = {**tiny_batch, "hm": torch.zeros(2, 8, *config.output_size)}
    batch["hm"][:, 3] = tiny_batch["hm"][:, 0]
    check_forward_backward(config, "renet", batch)


def test_bad_names_are_clear_errors(tiny: ModelConfig) -> None:
    with pytest.raises(DsecmodError, match="unknown model 'resnet'.*renet"):
        build_model("resnet", tiny)
    with pytest.raises(DsecmodError, match="fusion_module 'sum' is unknown"):
        ModelConfig(fusion_module="sum")
    with pytest.raises(DsecmodError, match="streams 'rgb' with fusion_stage 'every_stage'"):
        ModelConfig(streams="rgb")
    with pytest.raises(DsecmodError, match="fusion_stage 'output' with fusion_module 'none'"):
        ModelConfig(fusion_stage="output", fusion_module="none")
    with pytest.raises(DsecmodError, match="multiple of 32"):
        ModelConfig(input_size=(100, 100))
    with pytest.raises(DsecmodError, match="unknown taxonomy"):
        ModelConfig(taxonomy="coco")
