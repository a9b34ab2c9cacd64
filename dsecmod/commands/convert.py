"""`dsecmod convert`: raw DSEC sequences -> DSEC-MOD inputs (aligned RGB, event windows, labels)."""

from __future__ import annotations

import argparse
import sys

from dsecmod.commands.arguments import deprecated_alias, frame_range
from dsecmod.executor import EXECUTORS
from dsecmod.geometry.targets import TARGETS

SUMMARY = "convert raw DSEC sequences into DSEC-MOD inputs"
DESCRIPTION = """\
For each sequence write OUT/<seq>/: meta.yaml, frames.csv, rgb/%06d.png (aligned 640x480 RGB),
events.h5 (one dataset per window, frames x C x 480 x 640) and labels carried over. Windows default to
DSEC-MOD's exposure, 2x exposure and frame interval, all ending at the exposure end. A rerun skips finished
sequences with the same config and resumes an interrupted (even killed) one where it stopped; a finished
conversion of other inputs, config or frames is replaced. A folder in OUT that dsecmod did not write is never
removed (the run is refused), and a second run into the same OUT fails at once (docs/convert.md).

example: dsecmod convert data/synth_day data/synth_night --out converted --workers 2"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod convert`: the raw sequence folders, OUT, the conversion config and target, workers
    and executor, a frame range, and labels to carry instead of each sequence's own."""
    parser.add_argument("sequences", nargs="+", metavar="SEQ_DIR", help="raw DSEC sequence folders")
    parser.add_argument("--out", required=True, help="output root: OUT/<seq>/ per sequence")
    convert_config = parser.add_argument(
        "--convert-config",
        metavar="FILE",
        help="YAML: windows (preset name or list), representation, representation_params,"
        " target (default: dsec-mod windows, polarity histograms, rectified)",
    )
    deprecated_alias(parser, "--config", convert_config)
    parser.add_argument(
        "--target",
        choices=TARGETS,
        help="event frame of the output: rectified (default) or the raw sensor's (DSEC-Detection)",
    )
    parser.add_argument("--workers", type=int, default=1, help="processes (default: %(default)s)")
    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local process pool (default) or Ray tasks on the cluster RAY_ADDRESS names (docs/export.md)",
    )
    parser.add_argument("--frames", metavar="A:B", help="convert only frames A..B-1 (0-based, as DSEC)")
    parser.add_argument(
        "--labels",
        help="labels to carry over instead of each sequence's own: a labels.csv, a "
        "folder of <seq>/labels.csv such as `dsecmod labels import` writes, or a folder holding one labels.csv "
        "(its labels.yaml must name the sequence)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod convert`: convert (or resume, skip, replace) each sequence into OUT/<seq>/ and print a line per
    sequence, the throughput and the config; exit status 0 (label boxes past a sequence's end are a warning on
    stderr)."""
    from pathlib import Path

    from dsecmod.convert import ConvertConfig, convert

    config = ConvertConfig.load(args.convert_config, args.target)
    reports = convert(
        [Path(s) for s in args.sequences],
        Path(args.out),
        config,
        workers=args.workers,
        frames=frame_range(args.frames),
        labels=Path(args.labels) if args.labels else None,
        progress=not args.quiet,
        executor=args.executor,
    )
    print(f"{'sequence':24} {'status':11} {'frames':>7} {'events read':>12}")
    for r in reports:
        print(f"{r.name:24} {r.status:11} {r.frames:7d} {r.events_read:12,d}")
    for r in reports:
        if r.boxes_past_end:
            print(
                f"warning: {r.name}: {r.boxes_past_end:,} label boxes lie on frames past the sequence's last frame "
                "and were not carried (labels of a longer recording?)",
                file=sys.stderr,
            )
    for r in reports:
        if r.status == "replaced":
            print(f"replaced the earlier conversion in {Path(args.out) / r.name} (other inputs, config or frames)")
    frames_done = sum(r.frames for r in reports if r.status != "up to date")
    events_done = sum(r.events_read for r in reports)
    seconds = max((r.seconds for r in reports), default=0.0)
    if seconds:
        print(
            f"converted {frames_done} frames and read {events_done / 1e6:.1f} M events in {seconds:.1f} s with "
            f"{args.workers} worker(s): {frames_done / seconds:.1f} frames/s, {events_done / seconds / 1e6:.1f} M events/s"
        )
    print(
        f"output: {args.out}  (config {config.hash}, target {config.target}, windows "
        f"{', '.join(w.name for w in config.windows)}, {config.representation})"
    )
    return 0
