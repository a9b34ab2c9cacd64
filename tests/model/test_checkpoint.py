"""Checkpoints round-trip (same outputs, step and optimiser state after load); bad files are clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from dsecmod.errors import DsecmodError
from dsecmod.model.checkpoint import load_checkpoint, save_checkpoint
from dsecmod.model.config import ModelConfig
from dsecmod.model.registry import build_model
from dsecmod.model.train import train_step


def test_checkpoint_round_trip(tmp_path: Path, tiny: ModelConfig, tiny_batch: dict[str, torch.Tensor]) -> None:
    torch.manual_seed(0)
    model = build_model("ablation-sa", tiny)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    for _ in range(2):
        train_step(model, tiny_batch, optimizer)  # moves BN statistics and fills the optimiser state
    path = tmp_path / "model.pt"
    save_checkpoint(path, model, 2, optimizer)
    assert not (tmp_path / "model.pt.tmp").exists()
    loaded = load_checkpoint(path)
    assert loaded.step == 2 and loaded.model.config == model.config
    model.eval()
    with torch.no_grad():
        before = model(tiny_batch["rgb"], tiny_batch["events"])
        after = loaded.model(tiny_batch["rgb"], tiny_batch["events"])
    assert all(torch.equal(before[k], after[k]) for k in before)
    resumed = torch.optim.Adam(loaded.model.parameters(), lr=1e-3)
    resumed.load_state_dict(loaded.optimizer_state)
    assert resumed.state_dict()["state"][0]["step"] == 2


def test_bad_checkpoints_are_clear_errors(tmp_path: Path, tiny: ModelConfig) -> None:
    with pytest.raises(DsecmodError, match="checkpoint not found"):
        load_checkpoint(tmp_path / "missing.pt")
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(b"not a torch file")
    with pytest.raises(DsecmodError, match="cannot read checkpoint"):
        load_checkpoint(damaged)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(DsecmodError, match="not a dsecmod model checkpoint"):
        load_checkpoint(foreign)
    mismatched = tmp_path / "mismatched.pt"
    save_checkpoint(mismatched, build_model("renet", tiny), 0)
    content = torch.load(mismatched, weights_only=True)
    content["config"]["fusion_module"] = "concat"
    torch.save(content, mismatched)
    with pytest.raises(DsecmodError, match="do not fit its config"):
        load_checkpoint(mismatched)
