"""Decoding the MOC heads into K-frame tubelets: 3x3 max-pool peak NMS on the key-frame heatmap, the top N
peaks, each frame's box from the peak cell + that frame's movement and size.

A clip's tubelets are a float32 array (N, 4K + 2): K boxes x1, y1, x2, y2 (frame order), score, class index."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from dsecmod.model.inputs import InputTransform
from dsecmod.model.loss import gather_at


def peaks(heatmap: torch.Tensor) -> torch.Tensor:
    """Keep only the local maxima of a 3x3 neighbourhood (the NMS of CenterNet), others set to 0."""
    return heatmap * (F.max_pool2d(heatmap, 3, 1, 1) == heatmap)


@torch.no_grad()
def decode(outputs: dict[str, torch.Tensor], down_ratio: int = 4, top: int = 100) -> list[np.ndarray]:
    """One (N, 4K + 2) array per clip of the batch, boxes in network-input pixels, sorted by score."""
    hm = peaks(torch.sigmoid(outputs["hm"]))
    b, classes, h, w = hm.shape
    k = outputs["mov"].shape[1] // 2
    scores, flat = hm.reshape(b, -1).topk(min(top, classes * h * w))
    class_index, cell = flat // (h * w), flat % (h * w)
    mov, wh = gather_at(outputs["mov"], cell), gather_at(outputs["wh"], cell)  # (B, N, 2K)
    cx = (cell % w).float()[..., None] + mov[..., 0::2]
    cy = (cell // w).float()[..., None] + mov[..., 1::2]
    wh = wh.clamp(min=0)  # an untrained size head can be negative; a box is never inverted
    half_w, half_h = wh[..., 0::2] / 2, wh[..., 1::2] / 2
    boxes = torch.stack([cx - half_w, cy - half_h, cx + half_w, cy + half_h], dim=-1) * down_ratio  # (B, N, K, 4)
    rows = torch.cat([boxes.reshape(b, -1, 4 * k), scores[..., None], class_index.float()[..., None]], dim=-1)
    return [r.cpu().numpy().astype(np.float32) for r in rows]


def tubelets_to_original(tubelets: np.ndarray, transform: InputTransform, frame_hw: tuple[int, int]) -> np.ndarray:
    """Tubelets with their boxes mapped from network-input pixels back to the data's frame of `frame_hw` (e.g.
    480x640) and clipped to its pixels [0, w - 1] x [0, h - 1], as MOC's post-processing does."""
    n = tubelets.shape[0]
    k = (tubelets.shape[1] - 2) // 4
    boxes = transform.to_original(tubelets[:, : 4 * k].reshape(n, k, 4).astype(np.float64))
    h, w = frame_hw
    out = tubelets.copy()
    out[:, : 4 * k] = np.clip(boxes, 0, [w - 1, h - 1, w - 1, h - 1]).reshape(n, -1)
    return out
