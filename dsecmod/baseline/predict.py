"""Predictions of a trained run: `dsecmod baseline predict` and `baseline eval`.

Every clip of the data (shards of an export, or converted sequences read directly) goes through the network once;
its decoded K-frame tubelets, mapped back to the 640x480 frame, form the tubelet table that the ACT metrics score
(PRED.tubelets.csv). PRED.csv holds the per-frame detections that frame AP scores (each tubelet on each of its
frames after the paper's soft NMS 0.6: overlapping boxes kept with lowered scores), for `dsecmod review --pred`
and frame-based tools; score the tubelets (PRED.csv through `dsecmod eval` would go through the NMS again).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from dsecmod.errors import DsecmodError
from dsecmod.evaluation.frame_ap import frame_detection_table
from dsecmod.evaluation.predictions import empty_tubelets, write_detections_csv, write_tubelets_csv
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.model.checkpoint import load_checkpoint
from dsecmod.model.config import ModelConfig
from dsecmod.model.decode import decode, tubelets_to_original
from dsecmod.model.inputs import InputTransform
from dsecmod.model.network import MocNet
from dsecmod.model.records import tubelet_records
from dsecmod.shardformat.manifest import MANIFEST
from dsecmod.torch.clips import Clip
from dsecmod.torch.collate import collate_clips
from dsecmod.torch.converted import ConvertedClips
from dsecmod.torch.shards import ShardDataset

BATCH = 8
TOP_PER_CLIP = 20  # tubelets kept per clip (the paper's inference keeps N = 100); the tube builder takes 10 after NMS


@dataclass(frozen=True)
class PredictReport:
    """What `predict` wrote: the clips, tubelets and per-frame detections counted, the seconds it took, both CSV paths
    and the model's taxonomy."""

    clips: int
    tubelets: int
    detections: int
    seconds: float
    tubelets_path: Path
    detections_path: Path
    taxonomy: str  # the model's: 'moving' is the release's one class


def clips_of(data: str | Path, split: str, part: str, clip: int) -> Iterator[Clip]:
    """The clips of part `part`: from shards (DIR with index.json; their own split) or from converted sequences
    (`split` names the split file; key frames every row, so every start frame yields a tubelet)."""
    data = Path(data)
    if (data / MANIFEST).is_file():
        yield from ShardDataset(data, part).clips()
        return
    dataset = ConvertedClips(data, split=split, part=part, clip=clip)
    if not len(dataset):
        raise DsecmodError(
            f"no labelled converted sequence in part '{part}' of split '{split}'",
            data,
            "pass the split the sequences belong to (--split-file) or another --part",
        )
    for i in range(len(dataset)):
        yield dataset.clip_at(i)


def target_outputs(batch: dict[str, torch.Tensor], config: ModelConfig) -> dict[str, torch.Tensor]:
    """Head outputs that are the batch's own targets (a centre logit of +10 where the heatmap target is a peak,
    -10 elsewhere; movement and size at the centre cells): what a perfect network would output. Decoding them
    through the same path as a model's scores the decoder, the box mapping and the metrics, not the network."""
    b, h, w = batch["hm"].shape[0], *config.output_size
    mov = torch.zeros(b, 2 * config.K, h * w)
    wh = torch.zeros(b, 2 * config.K, h * w)
    for i in range(b):
        valid = batch["mask"][i] > 0
        mov[i][:, batch["index"][i][valid]] = batch["mov"][i][valid].T
        wh[i][:, batch["index"][i][valid]] = batch["wh"][i][valid].T
    return {
        "hm": torch.where(batch["hm"] >= 1.0, 10.0, -10.0),
        "mov": mov.view(b, -1, h, w),
        "wh": wh.view(b, -1, h, w),
    }


Outputs = Callable[[dict[str, torch.Tensor]], dict[str, torch.Tensor]]  # a collated batch -> head outputs


def predict_tubelets(
    model: MocNet, clips: Iterator[Clip], device: str = "cpu", progress: bool = True, top: int = TOP_PER_CLIP
) -> tuple[np.ndarray, int]:
    """The network's `top` tubelets of each of `clips` as one tubelet table (boxes in the clips' frame), and the
    number of clips."""
    config = model.config

    def outputs(inputs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        with torch.no_grad():
            result: dict[str, torch.Tensor] = model(
                inputs["rgb"].to(device) if config.uses_rgb else None,
                inputs["events"].to(device) if config.uses_events else None,
            )
        return result

    return decoded_tubelets(config, clips, outputs, progress, top)


def oracle_tubelets(
    config: ModelConfig, clips: Iterator[Clip], progress: bool = True, top: int = TOP_PER_CLIP
) -> tuple[np.ndarray, int]:
    """As `predict_tubelets`, from the clips' own targets (`target_outputs`): what a perfect network of `config`
    would predict, a reference that scores the decoder, the box mapping and the metrics."""
    return decoded_tubelets(config, clips, lambda inputs: target_outputs(inputs, config), progress, top)


def decoded_tubelets(
    config: ModelConfig, clips: Iterator[Clip], outputs: Outputs, progress: bool, top: int
) -> tuple[np.ndarray, int]:
    """The clips in batches of BATCH through `outputs`, decoded and mapped back to each clip's frame."""
    classes = load_taxonomy(config.taxonomy).classes
    tables, n, batch = [], 0, []
    bar = tqdm(desc="predict", unit="clip", disable=not progress, mininterval=1.0)

    def run(batch: list[Clip]) -> None:
        for clip, tubelets in zip(batch, decode(outputs(collate_clips(batch, config)), config.down_ratio, top=top)):
            original = tubelets_to_original(tubelets, InputTransform.resize(clip.size, config.input_size), clip.size)
            tables.append(tubelet_records(original, clip.meta.sequence, clip.meta.frames[0], classes))
        bar.update(len(batch))

    for clip in clips:
        batch.append(clip)
        n += 1
        if len(batch) == BATCH:
            run(batch)
            batch = []
    if batch:
        run(batch)
    bar.close()
    return (np.concatenate(tables) if tables else empty_tubelets(config.K)), n


def predict(
    run: str | Path,
    data: str | Path,
    out: str | Path,
    split: str = "dsec-mod",
    part: str = "test",
    device: str = "cpu",
    progress: bool = True,
    top: int | None = None,
) -> PredictReport:
    """Write OUT (per-frame detections) and OUT's .tubelets.csv sibling for the clips of `data` (`top` tubelets a
    clip)."""
    started = time.perf_counter()
    model = load_checkpoint(checkpoint_of(run), device).model.eval()
    tubelets, n = predict_tubelets(
        model, clips_of(data, split, part, model.config.K), device, progress, top or TOP_PER_CLIP
    )
    out = Path(out)
    tubelets_path = out.with_name(out.stem + ".tubelets.csv")
    write_tubelets_csv(tubelets_path, tubelets)
    detections = frame_detection_table(tubelets)
    write_detections_csv(out, detections)
    return PredictReport(
        n, len(tubelets), len(detections), time.perf_counter() - started, tubelets_path, out, model.config.taxonomy
    )


def checkpoint_of(run: str | Path) -> Path:
    """RUN/checkpoint.pt, or the checkpoint file itself."""
    run = Path(run)
    return run / "checkpoint.pt" if run.is_dir() else run
