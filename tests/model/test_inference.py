"""The network prepared for inference (BatchNorm folded, channels-last) gives the eval network's outputs."""

from __future__ import annotations

import torch
from torch import nn

from dsecmod.model.config import ModelConfig
from dsecmod.model.inference import prepare_for_inference
from dsecmod.model.registry import build_model
from dsecmod.model.train import train_step


def test_prepared_model_matches_eval_model(tiny: ModelConfig, tiny_batch: dict[str, torch.Tensor]) -> None:
    torch.manual_seed(0)
    model = build_model("renet", tiny)
    train_step(model, tiny_batch, torch.optim.Adam(model.parameters(), lr=1e-3))  # real BN statistics
    prepared = prepare_for_inference(model)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in prepared.modules())
    assert any(isinstance(m, nn.BatchNorm2d) for m in model.modules())  # the original is untouched
    model.eval()
    with torch.no_grad():
        expected = model(tiny_batch["rgb"], tiny_batch["events"])
        got = prepared(tiny_batch["rgb"], tiny_batch["events"])
    for key in expected:
        scale = float(expected[key].abs().max())
        assert float((expected[key] - got[key]).abs().max()) <= 1e-4 * scale, key
