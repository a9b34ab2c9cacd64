"""One training step and the optimiser of a `TrainConfig`: the training CLI is a thin loop over these."""

from __future__ import annotations

import torch
from torch import nn

from dsecmod.model.config import TrainConfig
from dsecmod.model.loss import moc_loss


def make_optimizer(model: nn.Module, config: TrainConfig) -> torch.optim.Adam:
    """Adam over the model's parameters with the config's learning rate and weight decay."""
    return torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)


def make_scheduler(optimizer: torch.optim.Optimizer, config: TrainConfig) -> torch.optim.lr_scheduler.MultiStepLR:
    """Learning rate x lr_decay at each epoch of lr_steps (step it once per epoch)."""
    return torch.optim.lr_scheduler.MultiStepLR(optimizer, list(config.lr_steps), config.lr_decay)


def to_device(batch: dict[str, torch.Tensor], model: nn.Module) -> dict[str, torch.Tensor]:
    """The batch on the model's device (CPU, or CUDA when the model was moved there)."""
    device = next(model.parameters()).device
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def train_step(model: nn.Module, batch: dict[str, torch.Tensor], optimizer: torch.optim.Optimizer) -> dict[str, float]:
    """Forward, MOC loss, backward, optimiser step on one batch (docs/model.md, moved to the model's device); the
    loss parts as floats."""
    model.train()
    batch = to_device(batch, model)
    losses = moc_loss(model(batch["rgb"], batch["events"]), batch)
    optimizer.zero_grad(set_to_none=True)
    losses["loss"].backward()
    optimizer.step()
    return {k: float(v.detach()) for k, v in losses.items()}
