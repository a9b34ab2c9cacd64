"""Checkpoints: the model config, state dict, step and optimiser state in one torch file, written atomically."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from dsecmod.errors import DsecmodError
from dsecmod.files import atomic_path
from dsecmod.model.config import ModelConfig, config_from_dict, config_to_dict
from dsecmod.model.network import MocNet

FORMAT = "dsecmod-model-1"


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint: the rebuilt model (eval mode), its step, and the optimiser state (or None)."""

    model: MocNet
    step: int
    optimizer_state: dict[str, Any] | None


def save_checkpoint(path: str | Path, model: MocNet, step: int, optimizer: torch.optim.Optimizer | None = None) -> None:
    """Write `model` (its config and weights), `step` and the optimiser's state (when given) to `path`, atomically."""
    content = {
        "format": FORMAT,
        "config": config_to_dict(model.config),
        "state_dict": model.state_dict(),
        "step": step,
        "optimizer": None if optimizer is None else optimizer.state_dict(),
    }
    with atomic_path(path) as tmp:
        torch.save(content, tmp)


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> Checkpoint:
    """Rebuild the model of a checkpoint; a missing, foreign or damaged file is a `DsecmodError`."""
    path = Path(path)
    fix = "pass a checkpoint written by dsecmod (save_checkpoint / dsecmod baseline train)"
    if not path.is_file():
        raise DsecmodError("checkpoint not found", path, fix)
    try:
        content = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # torch raises many kinds for a damaged or foreign file
        raise DsecmodError(f"cannot read checkpoint ({type(exc).__name__})", path, fix) from None
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        raise DsecmodError("not a dsecmod model checkpoint", path, fix)
    model = MocNet(config_from_dict(ModelConfig, content["config"], str(path)))
    try:
        model.load_state_dict(content["state_dict"])
    except RuntimeError as exc:
        raise DsecmodError(
            f"checkpoint weights do not fit its config ({str(exc).splitlines()[0]})", path, fix
        ) from None
    return Checkpoint(model.to(device).eval(), int(content["step"]), content["optimizer"])
