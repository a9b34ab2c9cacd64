"""Training-loader throughput in clips/s (K = 3, 288x288, the `small` model config): a naive baseline (webdataset
frames decoded with `.decode("rgb8")` and blosc2, clips of K consecutive frames gathered in Python, float
conversion of the full 640x480 frames, torch bilinear/area interpolation, flip, then float32 normalisation and
targets) against `dsecmod.torch` (ShardDataset + ModelInputs with the full augmentation:
view, flip, jitter; one uint8 warp per RGB frame, one resample + quantise pass per event plane, a uint8 batch) with
0 and 2 DataLoader workers. Every path ends in a batch the model takes (the naive one float32, ours uint8, which
the network normalises on its device: its CPU cost is printed apart). The data: a synthetic day sequence converted
and exported (page cache warm). Rates are overall (four epochs of ~240 clips, each ending in the pipeline's drain
and refill) and within the epochs (first batch to last: the steady rate a long training epoch sees).

    python tools/bench/bench_loader.py [--seconds 12] [--image-format blosc2|jpg|png|npy] [--epochs 4] [--batch 8]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import blosc2
import cv2
import numpy as np
import torch
import torch.nn.functional as F
from timing import Row, best
from torch.utils.data import DataLoader

from dsecmod.convert import ConvertConfig, convert
from dsecmod.export.shards import ShardOptions, export_shards
from dsecmod.model.config import ModelConfig, load_model_config
from dsecmod.model.inputs import InputNormalisation, InputTransform, normalise_events, normalise_rgb
from dsecmod.model.targets import encode_targets
from dsecmod.shardformat.images import IMAGE_FORMATS
from dsecmod.shardformat.manifest import load_manifest, shard_entries
from dsecmod.shardformat.reader import iter_clips
from dsecmod.shardformat.records import ClipLabels, ClipMeta, FrameLabels, FrameMeta
from dsecmod.synth.generate import SynthConfig, synthesize
from dsecmod.torch.augment import AugmentConfig, geometric, jitter_rgb, random_view, resample_events, resample_rgb
from dsecmod.torch.clips import Clip, make_clip
from dsecmod.torch.collate import DEFAULT_WINDOWS, ModelInputs, class_indices, collate, event_tensor, target_tracks
from dsecmod.torch.loader import make_loader
from dsecmod.torch.shards import ShardDataset, clip_from_arrays


def naive_clips(paths: list[str], layout: dict) -> Iterator[Clip]:
    """Clips the straightforward way: webdataset frames, blosc2 members decoded with numpy, the last K frames kept
    in a list and a clip made when the oldest starts one."""
    import webdataset as wds

    k, recent = layout["clip"], []
    for sample in wds.WebDataset(paths, shardshuffle=False, empty_check=False).decode("rgb8"):
        rgb = sample.get("rgb.png", sample.get("rgb.jpg", sample.get("rgb.npy")))
        if rgb is None:
            rgb = np.frombuffer(blosc2.decompress2(sample["rgb.blosc2"]), np.uint8).reshape(480, 640, 3)
        events = {
            w: np.frombuffer(blosc2.decompress2(sample[f"events_{w}.blosc2"]), spec["dtype"]).reshape(spec["shape"])
            for w, spec in layout["events"].items()
        }
        recent = (recent + [(sample["__key__"], rgb, events, sample["labels.json"], sample["meta.json"])])[-k:]
        if len(recent) == k and recent[0][4]["clip"]:
            metas = [FrameMeta.from_dict(m) for *_, m in recent]
            labels = ClipLabels.of(
                [m.frame for m in metas],
                [FrameLabels.from_dict(f[3]) for f in recent],
            )
            yield make_clip(
                recent[0][0],
                np.stack([f[1] for f in recent]),
                {w: np.stack([f[2][w] for f in recent]) for w in events},
                labels,
                ClipMeta.of(metas),
            )


def naive_sample(clip: Clip, config: ModelConfig, rng: np.random.Generator) -> dict[str, torch.Tensor]:
    """One clip the straightforward way: float first, then torch resizing of the full frames."""
    h, w = config.input_size
    rgb = torch.from_numpy(clip.rgb.astype(np.float32)).permute(0, 3, 1, 2)
    rgb = F.interpolate(rgb, size=(h, w), mode="bilinear", align_corners=False).numpy()
    events = torch.from_numpy(np.stack([clip.event_counts[n] for n in DEFAULT_WINDOWS], axis=1).astype(np.float32))
    events = F.interpolate(events.reshape(-1, 1, 480, 640), size=(h, w), mode="area").reshape(3, 3, 2, h, w)
    boxes = InputTransform.resize((480, 640), (h, w)).to_input(clip.boxes.astype(np.float64))
    if rng.random() < 0.5:
        rgb, events = rgb[..., ::-1], events.flip(-1)
        boxes = np.stack([w - boxes[..., 2], boxes[..., 1], w - boxes[..., 0], boxes[..., 3]], axis=-1)
    keep = target_tracks(clip)
    targets = encode_targets(boxes[keep], class_indices(tuple(np.array(clip.classes)[keep]), config.taxonomy), config)
    arrays = {"rgb": normalise_rgb(rgb), "events": normalise_events(events.numpy() * (640 * 480 / h / w)), **targets}
    return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()}


class NaiveDataset(torch.utils.data.IterableDataset):
    def __init__(self, paths: list[str], layout: dict, config: ModelConfig, rng: np.random.Generator) -> None:
        self.paths, self.layout, self.config, self.rng = paths, layout, config, rng

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        return (naive_sample(c, self.config, self.rng) for c in naive_clips(self.paths, self.layout))


def rate(loader: DataLoader, epochs: int, dataset: object) -> tuple[float, float]:
    """Clips/s over `epochs` epochs after one warm-up epoch (worker start, numba compilation): overall, and within
    the epochs (first batch to last: what a long training epoch sees, without the pipeline's drain and refill at
    each of these short epochs' ends)."""

    def run() -> list[tuple[float, int]]:
        return [(time.perf_counter(), batch["rgb"].shape[0]) for batch in loader]

    run()
    start = time.perf_counter()
    passes = []
    for epoch in range(1, epochs + 1):
        if hasattr(dataset, "set_epoch"):
            dataset.set_epoch(epoch)  # type: ignore[attr-defined]
        passes.append(run())
    overall = sum(n for stamps in passes for _, n in stamps) / (time.perf_counter() - start)
    within = sum(n for stamps in passes for _, n in stamps[1:]) / sum(s[-1][0] - s[0][0] for s in passes)
    return overall, within


def stages(paths: list[str], layout: dict, config: ModelConfig) -> tuple[dict[str, float], float]:
    """Milliseconds a clip per step of ours, in one process (where a worker's time goes), and of the network's
    input normalisation of a uint8 batch of 8 on this CPU (on a GPU it runs there)."""
    samples = [s for p in paths[:6] for s in iter_clips(p, layout)]
    clips = [clip_from_arrays(s) for s in samples]
    size, aug = config.input_size, AugmentConfig()
    rngs = [np.random.default_rng(i) for i in range(len(clips))]
    views = [random_view(c.size, aug.zoom, r) for c, r in zip(clips, rngs)]
    small = [geometric(c, v, size, True) for c, v in zip(clips, views)]
    inputs = ModelInputs(config)
    rows = [inputs(c) for c in clips]

    def targets(clip: object) -> dict:
        keep = target_tracks(clip)
        return encode_targets(clip.boxes[keep].astype(np.float64), np.zeros(int(keep.sum()), np.int64), config)

    steps = {
        "read + decode (tar, each frame once)": lambda: [list(iter_clips(p, layout)) for p in paths[:6]],
        "Clip records": lambda: [clip_from_arrays(s) for s in samples],
        "RGB: view, resize, flip (one warpAffine a frame)": lambda: [
            resample_rgb(c.rgb, v, size, True) for c, v in zip(clips, views)
        ],
        "events: resample + quantise (one pass a plane)": lambda: [
            [resample_events(e, v, size, True) for e in c.event_counts.values()] for c, v in zip(clips, views)
        ],
        "RGB jitter": lambda: [jitter_rgb(c.rgb, aug, r) for c, r in zip(small, rngs)],
        "batch row (window stack, targets)": lambda: [
            (event_tensor(c.event_levels, DEFAULT_WINDOWS), targets(c)) for c in small
        ],
        "collate (batches of 8, uint8)": lambda: [collate(rows[i : i + 8]) for i in range(0, len(rows), 8)],
    }
    times = {name: best(f, 3)[0] * 1e3 / len(clips) for name, f in steps.items()}
    batch = collate(rows[:8])
    normalise = InputNormalisation()
    network = best(lambda: normalise(batch["rgb"], batch["events"]), 5)[0] * 1e3 / len(batch["rgb"])
    return times, network


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=12.0)  # ~230 clips: an epoch long enough that the workers'
    # restart at each epoch (~0.2 s until the first batch) weighs little, as in training
    parser.add_argument("--image-format", choices=IMAGE_FORMATS, default=IMAGE_FORMATS[0])
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--batch", type=int, default=8)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    config = load_model_config("small")
    with tempfile.TemporaryDirectory() as tmp:
        raw = synthesize(tmp, "synth_day", SynthConfig(seconds=args.seconds), progress=False).path
        convert([raw], Path(tmp) / "converted", ConvertConfig.load(None), progress=False)
        out = Path(tmp) / "shards"
        export_shards(
            Path(tmp) / "converted",
            out,
            ShardOptions(split="synthetic", image_format=args.image_format, shard_bytes=24_000_000),
            progress=False,
        )
        paths = [str(e.path) for e in shard_entries(out, load_manifest(out)) if e.split == "train"]
        manifest = load_manifest(out)
        samples = manifest.splits["train"].samples
        breakdown, network = stages(paths, manifest.sample, config)

        rng = np.random.default_rng(0)
        naive = NaiveDataset(paths, manifest.sample, config, rng)
        results = {
            "naive (webdataset + float + torch interpolate), 0 workers": rate(
                DataLoader(naive, batch_size=args.batch, num_workers=0), args.epochs, naive
            )
        }
        for workers in (0, 2):
            dataset = ShardDataset(out, "train", ModelInputs(config, AugmentConfig()), shuffle=True, buffer=4)
            results[f"dsecmod.torch (augmented), {workers} workers"] = rate(
                make_loader(dataset, args.batch, workers), args.epochs, dataset
            )
    print("one process, ms a clip:")
    for name, ms in breakdown.items():
        print(f"  {name:48}: {ms:6.2f}")
    print(f"  {'sum':48}: {sum(breakdown.values()):6.2f}  ({1e3 / sum(breakdown.values()):.0f} clips/s a core)")
    print(f"  {'network input normalisation (CPU, not a worker)':48}: {network:6.2f}")
    print(
        f"{samples} train clips in {len(paths)} shards, RGB as {args.image_format}, K = 3 at 288x288, batch {args.batch}"
    )
    base = next(iter(results.values()))[0]
    for name, (clips_per_s, within) in results.items():
        print(
            f"{name:66}: {clips_per_s:7.1f} clips/s  {clips_per_s / base:5.2f}x the naive rate  "
            f"(within epochs {within:.1f})"
        )
    two = results["dsecmod.torch (augmented), 2 workers"][0]
    return [
        Row(
            "loader", f"dsecmod.torch, 2 workers vs naive, 0 workers (s a clip, {args.image_format})", 1 / base, 1 / two
        ),
        Row("loader", "dsecmod.torch, 2 workers vs the 200 clips/s target (s a clip)", 1 / 200, 1 / two, 1.0),
    ]


if __name__ == "__main__":
    main()
