"""`dsecmod preview`: contact sheets (PNG) and an MP4 of a converted sequence with its boxes, no rerun needed."""

from __future__ import annotations

import argparse

from dsecmod.commands.arguments import frame_range
from dsecmod.commands.review import review_inputs

SUMMARY = "contact sheets (PNG) and an MP4 of a converted sequence with its boxes"
DESCRIPTION = """\
A quick look without rerun: PNG contact sheets, one row per N-th frame (RGB | each window, boxes and
findings drawn), and an MP4 of every frame (RGB | longest window).

example: dsecmod preview converted/synth_night --out preview/night --every 5"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod preview`: the review inputs (as `dsecmod review`'s), the output folder, the
    contact-sheet row spacing and `--no-video`."""
    review_inputs(parser)
    parser.add_argument("--out", required=True, help="folder for sheet_NNN.png and <seq>.mp4")
    parser.add_argument(
        "--every", type=int, default=10, help="one contact-sheet row every N frames (default: %(default)s)"
    )
    parser.add_argument("--no-video", action="store_true", help="contact sheets only")


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod preview`: write the sequence's contact sheets (and its MP4) and print where; exit status 0."""
    from dsecmod.review.inputs import load_review_inputs
    from dsecmod.review.preview import preview

    inputs = load_review_inputs(
        args.sequence, args.labels, args.pred, args.report, frame_range(args.frames), args.min_score
    )
    summary = preview(inputs, args.out, args.every, not args.no_video, not args.quiet)
    print(
        f"{inputs.seq.name}: {len(summary.sheets)} contact sheet(s) of every {args.every}th frame in {args.out}"
        + (f"; {summary.frames_in_video} frames in {summary.video}" if summary.video else "")
    )
    return 0
