"""`dsecmod export shards | renet | verify`: training shards, the RENet layout, and checking shards."""

from __future__ import annotations

import argparse
from pathlib import Path

from dsecmod.commands.arguments import deprecated_alias, name_list
from dsecmod.executor import EXECUTORS
from dsecmod.shardformat.images import DEFAULT_IMAGE_FORMAT, IMAGE_FORMATS

SUMMARY = "write training shards (WebDataset) or the RENet layout"
DESCRIPTION = """\
From converted sequences write WebDataset tar shards per split (each frame once, as one sample: RGB and
event windows compressed with Blosc2, labels and metadata as JSON; a clip for each labelled key frame,
assembled when read; index.json last), or the layout
RENet's training code reads (RGB-images/, Event-images*/, DSEC-GT.pkl). Deterministic and resumable;
--executor ray fans out over a Ray cluster (docs/export.md).

example: dsecmod export shards converted --out shards --split-file synthetic"""

EXAMPLES = {
    "shards": "dsecmod export shards converted --out shards --split-file synthetic --shard-size 64",
    "renet": "dsecmod export renet converted --out renet --split-file synthetic",
    "verify": "dsecmod export verify shards",
}


def _run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", metavar="CONVERTED_ROOT", help="a converted sequence or a folder of them")
    parser.add_argument("--out", required=True, help="output folder")
    split = parser.add_argument(
        "--split-file",
        default="dsec-mod",
        metavar="NAME|FILE",
        help="split name in annotations/splits/ or a split YAML file (default: %(default)s)",
    )
    deprecated_alias(parser, "--split", split)
    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local process pool (default) or Ray tasks on the cluster RAY_ADDRESS names",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes (default: 1); with ray, 2 x N tasks in flight (0: twice the cluster's CPUs)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod export`: its actions shards, renet and verify, each with its own."""
    sub = parser.add_subparsers(dest="export_command", metavar="ACTION", required=True)
    shards = sub.add_parser(
        "shards",
        help="WebDataset tar shards per split, each frame once, a clip per key frame",
        description="Write WebDataset tar shards per split: each frame once as one sample (RGB, "
        "event windows, labels and metadata), and a K-frame clip for each labelled key frame, "
        "assembled from the frames when read (ShardDataset); index.json last. About a tenth of "
        "the raw bytes; deterministic; a rerun of a killed export resumes (docs/export.md)."
        f"\n\nexample: {EXAMPLES['shards']}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _run_options(shards)
    shards.add_argument("--clip", type=int, default=3, help="frames per clip, K (default: %(default)s, as RENet)")
    shards.add_argument("--stride", type=int, default=1, help="a clip every S-th frame (default: %(default)s)")
    shards.add_argument(
        "--shard-size",
        type=float,
        default=256.0,
        metavar="MB",
        help="shard size bound in MB (estimated; default: %(default)s)",
    )
    shards.add_argument(
        "--image-format",
        choices=IMAGE_FORMATS,
        default=DEFAULT_IMAGE_FORMAT,
        help="blosc2 (default): lossless Blosc2 LZ4HC, ~1.1-1.2x the PNG bytes, decodes ~10x "
        "faster than PNG; png: the converted PNGs as they are, smallest lossless, slow to "
        "decode; jpg: quality 95, lossy, ~0.2x the PNG bytes; npy: raw uint8 RGB "
        "(docs/export.md)",
    )
    shards.add_argument(
        "--windows",
        type=name_list,
        default=(),
        metavar="NAMES",
        help="comma-separated event windows (default: all converted)",
    )
    renet = sub.add_parser(
        "renet",
        help="the RENet training layout and DSEC-GT.pkl",
        description="Write RGB-images/, Event-images/ (shortest window), Event-images_30ms/, "
        "Event-images_50ms/ as <seq>/%%06d.png numbered from 1, and DSEC-GT.pkl in the release "
        f"format.\n\nexample: {EXAMPLES['renet']}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _run_options(renet)
    renet.add_argument(
        "--windows",
        type=name_list,
        default=(),
        metavar="SHORT,MIDDLE,LONG",
        help="the windows of Event-images, _30ms and _50ms (default: the three by duration)",
    )
    verify = sub.add_parser(
        "verify",
        help="check an export's shards against index.json",
        description="Check that every shard index.json lists exists with its size and sha256.\n\n"
        f"example: {EXAMPLES['verify']}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    verify.add_argument("out", metavar="DIR", help="the folder dsecmod export shards wrote")


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod export ACTION`: write training shards, write the RENet layout, or verify shards against their
    index.json; exit status 0 (a failed check or a user error is a DsecmodError, status 1)."""
    if args.export_command == "shards":
        return _shards(args)
    if args.export_command == "renet":
        return _renet(args)
    return _verify(args)


def _shards(args: argparse.Namespace) -> int:
    from dsecmod.export.shards import ShardOptions, export_shards

    options = ShardOptions(
        clip=args.clip,
        stride=args.stride,
        shard_bytes=int(args.shard_size * 1e6),
        image_format=args.image_format,
        windows=args.windows,
        split=args.split_file,
    )
    report = export_shards(args.root, args.out, options, args.executor, args.workers, progress=not args.quiet)
    manifest = report.manifest
    assert manifest is not None  # only a test's stop_after_shards interrupts
    for split, part in manifest.splits.items():
        print(f"{split:8} {part.samples:7d} samples in {len(part.shards):4d} shards  {Path(args.out) / part.pattern}")
    print(
        f"{report.status}: {report.shards_written} shards written, {report.shards_kept} kept "
        f"(config {manifest.config_hash}); manifest {Path(args.out) / 'index.json'}"
    )
    return 0


def _renet(args: argparse.Namespace) -> int:
    from dsecmod.export.renet_layout import export_renet

    report = export_renet(
        args.root, args.out, args.split_file, args.windows, args.executor, args.workers, progress=not args.quiet
    )
    for warning in report.warnings:
        print(f"warning: {warning}")
    for name, part in sorted(report.sequences.items()):
        print(f"{name:24} {part}")
    print(f"wrote {report.frames} frames x (RGB + 3 event images) and DSEC-GT.pkl into {args.out}")
    return 0


def _verify(args: argparse.Namespace) -> int:
    from dsecmod.shardformat.manifest import shard_entries, verify_shards

    manifest = verify_shards(args.out)
    entries = shard_entries(args.out, manifest)
    print(
        f"ok: {len(entries)} shards, {sum(e.samples for e in entries)} samples, "
        f"{sum(e.bytes for e in entries) / 1e6:.1f} MB match index.json (config {manifest.config_hash})"
    )
    return 0
