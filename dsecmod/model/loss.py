"""MOC's loss: CenterNet focal loss on the heatmap (alpha 2, beta 4) and masked L1 on movement and box size,
weighted 1 / 1 / 0.1."""

from __future__ import annotations

import functools
import operator

import torch
import torch.nn.functional as F

LOSS_WEIGHTS = {"hm": 1.0, "mov": 1.0, "wh": 0.1}
SIGMOID_CLAMP = 1e-4  # CenterNet's: keeps log() finite


def focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float = 2.0, beta: float = 4.0) -> torch.Tensor:
    """Penalty-reduced pixel-wise focal loss, normalised by the number of object centres (target == 1)."""
    pred = torch.sigmoid(logits).clamp(SIGMOID_CLAMP, 1 - SIGMOID_CLAMP)
    positive = target.eq(1).float()
    positive_loss = torch.log(pred) * (1 - pred) ** alpha * positive
    negative_loss = torch.log(1 - pred) * pred**alpha * (1 - target) ** beta * (1 - positive)
    return -(positive_loss.sum() + negative_loss.sum()) / positive.sum().clamp(min=1)


def gather_at(dense: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """(B, C, h, w) maps at flat cells index (B, M) -> (B, M, C)."""
    b, c = dense.shape[:2]
    flat = dense.reshape(b, c, -1)
    return flat.gather(2, index[:, None, :].expand(b, c, index.shape[1])).transpose(1, 2)


def masked_l1(dense: torch.Tensor, index: torch.Tensor, mask: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L1 between the prediction at the objects' cells and `target` (B, M, C), mean over the valid entries."""
    pred = gather_at(dense, index)
    weight = mask[:, :, None].expand_as(pred)
    return F.l1_loss(pred * weight, target * weight, reduction="sum") / (weight.sum() + 1e-4)


def moc_loss(outputs: dict[str, torch.Tensor], batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """{'hm', 'mov', 'wh'} parts and their weighted sum 'loss'."""
    parts = {
        "hm": focal_loss(outputs["hm"], batch["hm"]),
        "mov": masked_l1(outputs["mov"], batch["index"], batch["mask"], batch["mov"]),
        "wh": masked_l1(outputs["wh"], batch["index"], batch["mask"], batch["wh"]),
    }
    parts["loss"] = functools.reduce(operator.add, (LOSS_WEIGHTS[k] * v for k, v in parts.items()))
    return parts
