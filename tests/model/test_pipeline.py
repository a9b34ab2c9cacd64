"""The model on real pipeline output: converted synthetic clips through dsecmod.torch into a train step, decoded
into the evaluation's tubelet table in the 640x480 frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dsecmod.evaluation.predictions import check_predictions
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.model.config import ModelConfig
from dsecmod.model.decode import decode, tubelets_to_original
from dsecmod.model.inputs import InputTransform
from dsecmod.model.records import tubelet_records
from dsecmod.model.registry import build_model
from dsecmod.model.train import train_step
from dsecmod.torch.collate import ModelInputs, collate
from dsecmod.torch.converted import ConvertedClips


def test_converted_clips_train_and_decode(converted_root: Path, tiny: ModelConfig) -> None:
    dataset = ConvertedClips(
        converted_root, "synthetic", part="train", clip=tiny.K, stride=6, transform=ModelInputs(tiny)
    )
    items = [0, len(dataset) // 2]
    batch = collate([dataset[i] for i in items])
    h, w = tiny.input_size
    assert batch["rgb"].shape == (2, tiny.K, 3, h, w) and batch["events"].shape == (2, tiny.K, 3, 2, h, w)
    assert batch["mask"].sum() > 0 and batch["rgb"].dtype == batch["events"].dtype == torch.uint8
    torch.manual_seed(0)
    model = build_model("renet", tiny)
    losses = train_step(model, batch, torch.optim.Adam(model.parameters(), lr=1e-3))
    assert np.isfinite(losses["loss"]) and losses["loss"] > 0
    with torch.no_grad():
        tubelets = decode(model.eval()(batch["rgb"], batch["events"]), tiny.down_ratio, top=10)
    to_frame = InputTransform.resize((480, 640), tiny.input_size)
    for item, found in zip(items, tubelets):
        clip = dataset.clip_at(item)
        original = tubelets_to_original(found, to_frame, (480, 640))
        table = tubelet_records(original, clip.meta.sequence, clip.meta.frames[0], load_taxonomy(tiny.taxonomy).classes)
        check_predictions(table)
        assert (
            len(table) == 10 and (table["boxes"][..., 0::2] <= 639).all() and (table["boxes"][..., 1::2] <= 479).all()
        )
