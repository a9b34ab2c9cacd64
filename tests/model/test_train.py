"""A tiny batch is overfitted by train_step (the loss falls by more than 10x) and then decodes to its boxes."""

from __future__ import annotations

import numpy as np
import torch

from dsecmod.model.config import ModelConfig, load_train_config
from dsecmod.model.decode import decode
from dsecmod.model.registry import build_model
from dsecmod.model.train import make_optimizer, make_scheduler, train_step


def box_iou_continuous(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two continuous boxes (area (x2 - x1) * (y2 - y1)), the decoder's convention."""
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def test_overfit_tiny_batch(tiny: ModelConfig, tiny_batch: dict[str, torch.Tensor]) -> None:
    torch.manual_seed(0)
    model = build_model("renet", tiny)
    optimizer = torch.optim.Adam(model.parameters(), lr=2e-3)
    losses = [train_step(model, tiny_batch, optimizer)["loss"] for _ in range(45)]
    assert losses[-1] < losses[0] / 10, losses
    with torch.no_grad():  # train mode: batch statistics, as while fitting
        tubelets = decode(model(tiny_batch["rgb"], tiny_batch["events"]), tiny.down_ratio)
    for clip, found in enumerate(tubelets):
        index, mask = tiny_batch["index"][clip], tiny_batch["mask"][clip]
        w = tiny.output_size[1]
        for i in np.flatnonzero(mask.numpy()):
            cx, cy = int(index[i]) % w, int(index[i]) // w
            mov, wh = tiny_batch["mov"][clip, i].numpy(), tiny_batch["wh"][clip, i].numpy()
            key = 2 * tiny.key_frame
            centre = np.array([cx + mov[key], cy + mov[key + 1]]) * tiny.down_ratio
            size = wh[key : key + 2] * tiny.down_ratio
            truth = np.concatenate([centre - size / 2, centre + size / 2])
            best = max(box_iou_continuous(row[4 * tiny.key_frame : 4 * tiny.key_frame + 4], truth) for row in found[:4])
            assert best > 0.5


def test_schedule_steps_the_learning_rate() -> None:
    config = load_train_config("paper")
    model = torch.nn.Linear(2, 2)
    optimizer = make_optimizer(model, config)
    scheduler = make_scheduler(optimizer, config)
    rates = []
    for _ in range(config.epochs):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert rates[0] == 5e-4 and np.isclose(rates[10], 5e-5) and np.isclose(rates[15], 5e-6) and len(rates) == 30
