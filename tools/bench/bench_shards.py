"""Shard writing and reading in samples/s: `dsecmod export shards`, then the same shards read by plain `tarfile`
(bytes only: the floor), by `dsecmod.export.sample.iter_samples` (its own tar header walk + numpy + OpenCV) and by `webdataset`
(bytes only, and decoded with its `rgb8` decoder), with the ratios.

A sample is a K = 3 clip: 3 aligned RGB PNGs and the three default windows as (3, 2, 480, 640) uint8 .npy (about
6.5 MB). Page cache warm.

    python tools/bench/bench_shards.py [--seconds 2] [--shard-size 64] [--image-format png|jpg|npy]
"""

from __future__ import annotations

import argparse
import tarfile
import tempfile
from pathlib import Path

from timing import best

from dsecmod.convert import ConvertConfig, convert
from dsecmod.export.manifest import load_manifest, shard_entries
from dsecmod.export.sample import iter_samples
from dsecmod.export.shards import ShardOptions, export_shards
from dsecmod.synth.generate import SynthConfig, synthesize


def tar_bytes(paths: list[Path]) -> int:
    """Every member's bytes through plain tarfile; returns the sample count."""
    keys = set()
    for path in paths:
        with tarfile.open(path) as tar:
            for info in tar:
                tar.extractfile(info).read()  # type: ignore[union-attr]
                keys.add(info.name.partition(".")[0])
    return len(keys)


def ours_decoded(paths: list[Path]) -> int:
    return sum(1 for path in paths for _ in iter_samples(path))


def webdataset_read(paths: list[Path], decode: bool) -> int:
    import webdataset as wds

    dataset = wds.WebDataset([str(p) for p in paths], shardshuffle=False, empty_check=False)
    return sum(1 for _ in (dataset.decode("rgb8") if decode else dataset))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--shard-size", type=float, default=64.0, help="MB")
    parser.add_argument("--image-format", choices=("png", "jpg", "npy"), default="png")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        raw = synthesize(tmp, "synth_day", SynthConfig(seconds=args.seconds), progress=False).path
        convert([raw], Path(tmp) / "converted", ConvertConfig.load(None), progress=False)
        options = ShardOptions(split="synthetic", shard_bytes=int(args.shard_size * 1e6),
                               image_format=args.image_format)
        runs = iter(range(100))

        def write() -> int:
            report = export_shards(Path(tmp) / "converted", Path(tmp) / f"shards{next(runs)}", options, progress=False)
            return sum(report.samples.values())

        t_write, n = best(write, 3)
        out = Path(tmp) / "shards0"
        paths = [e.path for e in shard_entries(out, load_manifest(out))]
        size = sum(p.stat().st_size for p in paths) / 1e6
        timings = {
            "tarfile, bytes only": best(lambda: tar_bytes(paths), 3),
            "webdataset, bytes only": best(lambda: webdataset_read(paths, False), 3),
            "dsecmod iter_samples (tar_members + numpy + OpenCV)": best(lambda: ours_decoded(paths), 3),
            "webdataset .decode('rgb8')": best(lambda: webdataset_read(paths, True), 3),
        }
    print(f"{n} samples ({size / n:.1f} MB each, RGB as {args.image_format}) in {len(paths)} shards of at most "
          f"{args.shard_size:g} MB")
    print(f"write (export shards, 1 worker): {n / t_write:8.1f} samples/s  {size / t_write:7.0f} MB/s")
    floor = timings["tarfile, bytes only"][0]
    for name, (seconds, count) in timings.items():
        assert count == n, (name, count, n)
        print(f"read, {name:48}: {n / seconds:8.1f} samples/s  {size / seconds:7.0f} MB/s  "
              f"{seconds / floor:5.2f}x tarfile's time")
    ratio = timings["webdataset .decode('rgb8')"][0] / timings["dsecmod iter_samples (tar_members + numpy + OpenCV)"][0]
    print(f"decoded: webdataset takes {ratio:.2f}x the time of iter_samples")


if __name__ == "__main__":
    main()
