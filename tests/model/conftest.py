"""A tiny model config and a synthetic clip batch (moving bright boxes in RGB and events) for the model tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dsecmod.model.config import ModelConfig
from dsecmod.model.targets import encode_targets

TINY = ModelConfig(input_size=(64, 64), width=16, head_channels=32, max_objects=4)


def clip_boxes(rng: np.random.Generator, config: ModelConfig, n: int) -> np.ndarray:
    """(n, K, 4) boxes moving a few pixels a frame, well inside the input, centres apart."""
    h, w = config.input_size
    boxes = []
    for i in range(n):
        size = rng.uniform(10, 18, 2)
        start = np.array([6 + i * (w - 12) / max(n, 1), rng.uniform(6, h - 24)])
        step = rng.uniform(-1.5, 1.5, 2)
        frames = [np.concatenate([start + f * step, start + f * step + size]) for f in range(config.K)]
        boxes.append(frames)
    return np.clip(np.array(boxes, np.float64), 1, min(h, w) - 2)


def make_batch(config: ModelConfig, batch: int = 2, seed: int = 0) -> dict[str, torch.Tensor]:
    """Inputs in the model convention and their MOC targets, collated to a batch."""
    rng = np.random.default_rng(seed)
    h, w = config.input_size
    items = []
    for _ in range(batch):
        boxes = clip_boxes(rng, config, 2)
        rgb = rng.normal(0, 0.3, (config.K, 3, h, w)).astype(np.float32)
        events = (rng.random((config.K, config.windows, config.event_channels, h, w)) < 0.02).astype(np.float32)
        for f in range(config.K):
            for x1, y1, x2, y2 in boxes[:, f].astype(int):
                rgb[f, :, y1:y2, x1:x2] += 1.5
                events[f, :, :, y1:y2, [x1, x2 - 1]] = 1.0
        item = encode_targets(boxes, np.zeros(len(boxes), np.int64), config)
        items.append({"rgb": rgb, "events": events, **item})
    return {k: torch.from_numpy(np.stack([it[k] for it in items])) for k in items[0]}


@pytest.fixture(scope="session")
def tiny() -> ModelConfig:
    """64x64, K = 3, width 16: every variant runs forward and backward in well under a second."""
    return TINY


@pytest.fixture(scope="session")
def tiny_batch() -> dict[str, torch.Tensor]:
    return make_batch(TINY)


@pytest.fixture(scope="session")
def clip_factory():
    """make_batch(config, batch, seed) and clip_boxes(rng, config, n) for tests that need their own clips."""
    return make_batch, clip_boxes


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    """One intra-op thread: on the shared 2-core machine, OpenMP's spinning threads slow down badly when other
    processes compete for the cores; one thread keeps the model tests' time steady."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
