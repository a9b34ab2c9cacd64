"""`dsecmod review`: a converted sequence in rerun (RGB, every window, labels, predictions, findings)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from dsecmod.commands.arguments import frame_range
from dsecmod.files import output_file

SUMMARY = "review a converted sequence in rerun: RGB, windows, labels, predictions, findings"
DESCRIPTION = """\
Log a converted sequence into rerun: timelines frame and time, the aligned RGB and every event window as
ON/OFF images, ground-truth boxes (class colours, track ids; moving solid, static dimmed), predictions
with scores, the checker's findings as log entries and highlighted boxes, per-frame counts as time
series, and a default layout. --save writes a file with no display; --serve prints a URL to open.

example: dsecmod labels check converted/night --converted converted/night --json night.json; \\
         dsecmod review converted/night --report night.json --save night.rrd && rerun night.rrd"""


def review_inputs(parser: argparse.ArgumentParser) -> None:
    """The arguments `review` and `preview` share: what to show."""
    parser.add_argument("sequence", metavar="CONVERTED_SEQ", help="a converted sequence folder (dsecmod convert)")
    parser.add_argument("--labels", help="labels.csv to show instead of the sequence's own")
    parser.add_argument("--pred", help="per-frame detections to show beside the labels (docs/evaluation.md)")
    parser.add_argument(
        "--min-score", type=float, default=0.2, help="show predictions scoring at least this (default: %(default)s)"
    )
    parser.add_argument("--report", metavar="CHECK_REPORT.json", help="findings of `dsecmod labels check --json`")
    parser.add_argument(
        "--motion",
        metavar="MOTION_REPORT.json",
        help="decisions of `dsecmod labels motion --json`: boxes in the colour of their track's "
        "decision (moving green, static grey, uncertain violet), score and evidence in the "
        "selection panel",
    )
    parser.add_argument("--frames", metavar="A:B", help="only frames A..B-1 (original 0-based indices)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod review`: the review inputs, the raw events as points, and where the recording goes
    (a file, the viewer, or a web viewer)."""
    review_inputs(parser)
    parser.add_argument(
        "--points",
        action="store_true",
        help="also the raw events of the longest window as points (needs the raw sequence)",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--save", metavar="OUT.rrd", help="write a recording file (headless; default)")
    where.add_argument("--spawn", action="store_true", help="start the rerun viewer and stream into it")
    where.add_argument("--serve", action="store_true", help="serve to a web viewer and print the URL to open")
    parser.add_argument("--web-port", type=int, default=9090, help="web viewer port for --serve (default: %(default)s)")


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod review`: log the sequence to an .rrd file, a spawned viewer or a served web viewer (served until
    Ctrl-C) and print what was logged; exit status 0."""
    from dsecmod.review.inputs import load_review_inputs
    from dsecmod.review.record import save, serve, spawn

    if args.save:
        output_file(args.save, "--save recording")
    inputs = load_review_inputs(
        args.sequence, args.labels, args.pred, args.report, frame_range(args.frames), args.min_score, args.motion
    )
    if args.spawn:
        summary = spawn(inputs, args.points, not args.quiet)
        where = "sent to the rerun viewer"
    elif args.save:
        summary = save(inputs, args.save, args.points, not args.quiet)
        where = f"saved {args.save} ({Path(args.save).stat().st_size / 1e6:.1f} MB); open it with: rerun {args.save}"
    else:
        summary, url = serve(inputs, args.web_port, args.points, not args.quiet)
        where = f"serving: open http://localhost:{args.web_port}/?url={url} (or `rerun {url}`); Ctrl-C stops"
    print(
        f"{inputs.seq.name}: {summary.frames} frames, {summary.boxes} boxes, {summary.predictions} predictions, "
        f"{summary.findings} findings logged in {summary.seconds:.1f} s; {where}",
        flush=True,
    )
    if not (args.spawn or args.save):
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            return 0
    return 0
