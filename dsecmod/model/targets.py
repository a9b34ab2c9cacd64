"""MOC training targets from the boxes of K frames: the key-frame centre heatmap (CenterNet Gaussian), the movement
of each frame's centre from the key-frame centre, each frame's box size, and the index/mask of the objects."""

from __future__ import annotations

import math

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.model.config import ModelConfig


def gaussian_radius(height: float, width: float, min_overlap: float = 0.7) -> float:
    """CenterNet's radius: the smallest of its three corner-shift cases keeping IoU >= `min_overlap` (the formula
    as CenterNet and MOC use it, so targets match theirs)."""
    b1 = height + width
    c1 = width * height * (1 - min_overlap) / (1 + min_overlap)
    r1 = (b1 + math.sqrt(b1**2 - 4 * c1)) / 2
    b2 = 2 * (height + width)
    c2 = (1 - min_overlap) * width * height
    r2 = (b2 + math.sqrt(b2**2 - 16 * c2)) / 2
    a3 = 4 * min_overlap
    b3 = -2 * min_overlap * (height + width)
    c3 = (min_overlap - 1) * width * height
    r3 = (b3 + math.sqrt(b3**2 - 4 * a3 * c3)) / 2
    return min(r1, r2, r3)


def draw_gaussian(heatmap: np.ndarray, center: tuple[int, int], radius: int) -> None:
    """Max a (2r+1)^2 Gaussian (sigma = diameter / 6) into `heatmap` (h, w) at integer `center` (x, y), in place."""
    diameter = 2 * radius + 1
    sigma = diameter / 6
    offsets = np.arange(-radius, radius + 1, dtype=np.float32)
    kernel = np.exp(-(offsets[None, :] ** 2 + offsets[:, None] ** 2) / (2 * sigma * sigma))
    kernel[kernel < np.finfo(np.float32).eps * kernel.max()] = 0
    x, y = center
    h, w = heatmap.shape
    left, right = min(x, radius), min(w - x, radius + 1)
    top, bottom = min(y, radius), min(h - y, radius + 1)
    region = heatmap[y - top : y + bottom, x - left : x + right]
    np.maximum(region, kernel[radius - top : radius + bottom, radius - left : radius + right], out=region)


def encode_targets(boxes: np.ndarray, classes: np.ndarray, config: ModelConfig) -> dict[str, np.ndarray]:
    """Targets of one clip. boxes (n, K, 4) x1, y1, x2, y2 in network-input pixels (objects present in all K
    frames), classes (n,) -> hm (classes, h, w) float32, mov and wh (max_objects, 2K) float32 in output-grid
    pixels, index (max_objects,) int64 (y * w + x of the key-frame centre cell), mask (max_objects,) float32."""
    if boxes.ndim != 3 or boxes.shape[1:] != (config.K, 4) or classes.shape != boxes.shape[:1]:
        raise DsecmodError(
            f"targets need boxes (n, {config.K}, 4) and classes (n,), got {boxes.shape} and {classes.shape}",
            fix="pass the boxes of the objects present in all K frames",
        )
    n, k = boxes.shape[:2]
    if n > config.max_objects:
        raise DsecmodError(
            f"{n} objects in one clip exceed max_objects {config.max_objects}",
            fix="raise max_objects in the model config",
        )
    oh, ow = config.output_size
    hm = np.zeros((config.num_classes, oh, ow), np.float32)
    mov = np.zeros((config.max_objects, 2 * k), np.float32)
    wh = np.zeros((config.max_objects, 2 * k), np.float32)
    index = np.zeros(config.max_objects, np.int64)
    mask = np.zeros(config.max_objects, np.float32)
    grid = np.clip(boxes / config.down_ratio, 0, [ow - 1, oh - 1, ow - 1, oh - 1])
    centres = (grid[..., :2] + grid[..., 2:]) / 2  # (n, K, 2)
    sizes = grid[..., 2:] - grid[..., :2]
    for i in range(n):
        key_centre = centres[i, config.key_frame]
        cell = key_centre.astype(np.int64)
        kw, kh = sizes[i, config.key_frame]
        radius = max(0, int(gaussian_radius(math.ceil(kh), math.ceil(kw))))
        draw_gaussian(hm[int(classes[i])], (int(cell[0]), int(cell[1])), radius)
        mov[i] = (centres[i] - cell).reshape(-1)
        wh[i] = sizes[i].reshape(-1)
        index[i] = cell[1] * ow + cell[0]
        mask[i] = 1
    return {"hm": hm, "mov": mov, "wh": wh, "index": index, "mask": mask}
