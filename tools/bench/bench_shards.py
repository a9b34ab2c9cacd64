"""Shard size, writing and reading, on a synthetic day and a synthetic night sequence: `dsecmod export shards`, then
the same shards read by plain `tarfile` (bytes only: the floor), by `webdataset` (bytes only), and by
`dsecmod.shardformat.reader.iter_clips` (every clip decoded: each frame once, clips as views), with the ratios.

Bytes per clip are the shards' bytes over their clips (at stride 1, about one frame's samples a clip), against the
raw bytes a K = 3 clip holds (3 x (640x480 RGB + three 2x480x640 uint8 windows) = 8.29 MB). Page cache warm.

    python tools/bench/bench_shards.py [--seconds 2] [--shard-size 256] [--image-format blosc2|png|jpg|npy]
"""

from __future__ import annotations

import argparse
import tarfile
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from timing import Row, best

from dsecmod.convert import ConvertConfig, convert
from dsecmod.export.shards import ShardOptions, export_shards
from dsecmod.shardformat.images import IMAGE_FORMATS, RGB_SHAPE
from dsecmod.shardformat.manifest import load_manifest, shard_entries
from dsecmod.shardformat.reader import iter_clips
from dsecmod.synth.generate import SynthConfig, synthesize


def tar_bytes(paths: list[Path]) -> int:
    """Every member's bytes through plain tarfile; returns the frame count."""
    frames = 0
    for path in paths:
        keys = set()
        with tarfile.open(path) as tar:
            for info in tar:
                tar.extractfile(info).read()  # type: ignore[union-attr]
                keys.add(info.name.partition(".")[0])
        frames += len(keys)
    return frames


def webdataset_bytes(paths: list[Path]) -> int:
    import webdataset as wds

    return sum(1 for _ in wds.WebDataset([str(p) for p in paths], shardshuffle=False, empty_check=False))


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--shard-size", type=float, default=256.0, help="MB")
    parser.add_argument("--image-format", choices=IMAGE_FORMATS, default=IMAGE_FORMATS[0])
    args = parser.parse_args(argv)
    rows = []
    for illumination in ("day", "night"):
        with tempfile.TemporaryDirectory() as tmp:
            name = f"synth_{illumination}"
            raw = synthesize(
                tmp, name, SynthConfig(seconds=args.seconds, seed=7, illumination=illumination), progress=False
            ).path
            convert([raw], Path(tmp) / "converted", ConvertConfig.load(None), progress=False)
            options = ShardOptions(
                split="synthetic", shard_bytes=int(args.shard_size * 1e6), image_format=args.image_format
            )
            runs = iter(range(100))

            def write(runs: Iterator[int] = runs, options: ShardOptions = options) -> int:
                report = export_shards(
                    Path(tmp) / "converted", Path(tmp) / f"shards{next(runs)}", options, progress=False
                )
                return sum(report.samples.values())

            t_write, clips = best(write, 3)
            out = Path(tmp) / "shards0"
            manifest = load_manifest(out)
            paths = [e.path for e in shard_entries(out, manifest)]
            size = sum(p.stat().st_size for p in paths)
            frames = sum(r.frames for part in manifest.splits.values() for r in part.shards)
            windows = manifest.sample["events"]
            raw_clip = options.clip * (
                int(np.prod(RGB_SHAPE)) + sum(int(np.prod(w["shape"])) for w in windows.values())
            )
            timings = {
                "tarfile, bytes only": (best(lambda paths=paths: tar_bytes(paths), 3), frames),
                "webdataset, bytes only": (best(lambda paths=paths: webdataset_bytes(paths), 3), frames),
                "dsecmod iter_clips (every clip decoded)": (
                    best(
                        lambda paths=paths, manifest=manifest: sum(
                            1 for p in paths for _ in iter_clips(p, manifest.sample)
                        ),
                        3,
                    ),
                    clips,
                ),
            }
        print(
            f"{illumination}: {clips} clips ({frames} frame samples) in {len(paths)} shards, RGB as "
            f"{args.image_format}: {size / clips / 1e3:.0f} kB a clip = {size / clips / raw_clip:.3f} of the raw "
            f"{raw_clip / 1e6:.2f} MB"
        )
        print(f"  write (export shards, 1 worker): {clips / t_write:8.1f} clips/s  {size / t_write / 1e6:7.1f} MB/s")
        floor = timings["tarfile, bytes only"][0][0]
        rows.append(
            Row("shards", f"bytes a clip, shard vs raw ({illumination})", raw_clip, size / clips, 0.09, unit="B")
        )
        read_s = timings["dsecmod iter_clips (every clip decoded)"][0][0]
        rows.append(
            Row("shards", f"iter_clips (decoded) vs tarfile bytes only, a shard pass ({illumination})", floor, read_s)
        )
        for what, ((seconds, count), expected) in timings.items():
            assert count == expected, (what, count, expected)
            unit = "frames" if expected == frames else "clips"
            print(
                f"  read, {what:40}: {count / seconds:8.1f} {unit}/s  {size / seconds / 1e6:7.1f} MB/s  "
                f"{seconds / floor:5.2f}x tarfile's time"
            )
    return rows


if __name__ == "__main__":
    main()
