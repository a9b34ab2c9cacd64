"""The `dsecmod` command: one subcommand per stage; this module only parses arguments and calls `main`s.

User errors (`DsecmodError`) are printed as one line naming the file and the fix, with exit status 1; anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable, Sequence

from dsecmod import __version__
from dsecmod.commands import labels as labels_command
from dsecmod.errors import DsecmodError

DESCRIPTION = """\
dsecmod builds DSEC-MOD moving-object detection data from raw DSEC sequences.

typical session:
  dsecmod synth data --name synth_day --seconds 10 --illumination day   # a synthetic DSEC sequence
  dsecmod info data/synth_day                                           # what is in a sequence
  dsecmod convert data/synth_day --out converted                        # aligned RGB + event windows
"""


def _synth(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", help="folder to write the sequence into (created): OUT/NAME/")
    parser.add_argument("--name", default="synthetic_00_a", help="sequence name (default: %(default)s)")
    parser.add_argument("--seconds", type=float, default=10.0, help="duration in seconds (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="random seed; same seed, same files (default: %(default)s)")
    parser.add_argument("--illumination", choices=("day", "twilight", "night"), default="day",
                        help="light level: exposure, noise, lights (default: %(default)s)")
    parser.add_argument("--calib", help="a real cam_to_cam.yaml to render through instead of the synthetic rig")
    parser.add_argument("--sim-rate", type=float, default=500.0,
                        help="event-camera samples per second; higher is finer and slower (default: %(default)s)")
    parser.add_argument("--overwrite", action="store_true", help="replace OUT/NAME if it exists")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")



def _info(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sequence", help="a DSEC sequence folder (unzipped layout or per-sequence downloads)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--full", action="store_true",
                        help="also scan every event (monotonic t, ms_to_idx, coordinates): slow on big files")



def _align(parser: argparse.ArgumentParser) -> None:
    from dsecmod.geometry.align_cli import configure

    configure(parser)



def _convert(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sequences", nargs="+", metavar="SEQ_DIR", help="raw DSEC sequence folders")
    parser.add_argument("--out", required=True, help="output root: OUT/<seq>/ per sequence")
    parser.add_argument("--config", help="YAML: windows (preset name or list), representation, representation_params,"
                        " target (default: dsec-mod windows, polarity histograms, rectified)")
    parser.add_argument("--target", choices=("rectified", "distorted"),
                        help="event frame of the output: rectified (default) or the raw sensor's (DSEC-Detection)")
    parser.add_argument("--workers", type=int, default=1, help="processes (default: %(default)s)")
    parser.add_argument("--executor", choices=("local", "ray"), default="local",
                        help="local process pool (default) or Ray tasks on the cluster RAY_ADDRESS names (docs/export.md)")
    parser.add_argument("--frames", metavar="A:B", help="convert only frames A..B-1 (0-based, as DSEC)")
    parser.add_argument("--labels", help="labels.csv to carry over instead of the sequence's own")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")



def _eval(parser: argparse.ArgumentParser) -> None:
    from dsecmod.evaluation.cli import configure

    configure(parser)


def _export(parser: argparse.ArgumentParser) -> None:
    from dsecmod.export.cli import configure

    configure(parser)



def _review_inputs(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sequence", metavar="CONVERTED_SEQ", help="a converted sequence folder (dsecmod convert)")
    parser.add_argument("--labels", help="labels.csv to show instead of the sequence's own")
    parser.add_argument("--pred", help="per-frame detections to show beside the labels (docs/evaluation.md)")
    parser.add_argument("--min-score", type=float, default=0.2,
                        help="show predictions scoring at least this (default: %(default)s)")
    parser.add_argument("--report", metavar="CHECK_REPORT.json", help="findings of `dsecmod labels check --json`")
    parser.add_argument("--frames", metavar="A:B", help="only frames A..B-1 (original 0-based indices)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _review(parser: argparse.ArgumentParser) -> None:
    _review_inputs(parser)
    parser.add_argument("--points", action="store_true",
                        help="also the raw events of the longest window as points (needs the raw sequence)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--save", metavar="OUT.rrd", help="write a recording file (headless; default)")
    where.add_argument("--spawn", action="store_true", help="start the rerun viewer and stream into it")
    where.add_argument("--serve", action="store_true", help="serve to a web viewer and print the URL to open")
    parser.add_argument("--web-port", type=int, default=9090, help="web viewer port for --serve (default: %(default)s)")


def _preview(parser: argparse.ArgumentParser) -> None:
    _review_inputs(parser)
    parser.add_argument("--out", required=True, help="folder for sheet_NNN.png and <seq>.mp4")
    parser.add_argument("--every", type=int, default=10, help="one contact-sheet row every N frames (default: %(default)s)")
    parser.add_argument("--no-video", action="store_true", help="contact sheets only")


def _baseline(parser: argparse.ArgumentParser) -> None:
    from dsecmod.baseline.cli import configure

    configure(parser)


# name -> (one-line summary, --help text, adds the arguments, module whose main(args) runs the command; imported
# only when that command runs)
COMMANDS: dict[str, tuple[str, str, Callable[[argparse.ArgumentParser], None], str]] = {
    "synth": (
        "write a synthetic DSEC sequence with ground-truth labels",
        "Render a street with moving road users of every DSEC-MOD class through a DSEC calibration and write\n"
        "OUT/NAME/ in DSEC's exact layout: events/left/events.h5 (Blosc-ZSTD), events/left/rectify_map.h5,\n"
        "images/left/rectified/%06d.png (1440x1080), images/timestamps.txt, images/left/exposure_timestamps.txt,\n"
        "calibration/cam_to_cam.yaml, plus labels.csv and labels.yaml (boxes in the rectified event frame).\n\n"
        "example: dsecmod synth data --name night_00 --seconds 5 --illumination night --seed 3",
        _synth,
        "dsecmod.synth.cli",
    ),
    "info": (
        "summarise a DSEC sequence without reading its events",
        "Print duration, event count and rate, frames, exposure min/median/max and every problem found\n"
        "(missing files, count mismatches, a damaged ms_to_idx), in well under 2 s on any size of file.\n"
        "Exit status 1 when problems were found.\n\n"
        "example: dsecmod info data/interlaken_00_c",
        _info,
        "dsecmod.dsec.info",
    ),
    "align": (
        "warp a rectified RGB frame into the event camera",
        "Warp a rectified 1440x1080 DSEC RGB frame into the 640x480 event camera with the calibration's\n"
        "infinite-depth homography: into the rectified event frame (default) or into the distorted sensor frame\n"
        "that DSEC-Detection labels live in (through rectify_map.h5, or the map rebuilt from the calibration).\n\n"
        "example: dsecmod align images/left/rectified/000000.png --calib calibration/cam_to_cam.yaml \\\n"
        "           --target distorted --out frame0_distorted.png",
        _align,
        "dsecmod.geometry.align_cli",
    ),
    "convert": (
        "convert raw DSEC sequences into DSEC-MOD inputs",
        "For each sequence write OUT/<seq>/: meta.yaml, frames.csv, rgb/%06d.png (aligned 640x480 RGB),\n"
        "events.h5 (one dataset per window, frames x C x 480 x 640) and labels carried over. Windows default to\n"
        "DSEC-MOD's exposure, 2x exposure and frame interval, all ending at the exposure end. A rerun skips finished\n"
        "sequences with the same config and resumes an interrupted one where it stopped.\n\n"
        "example: dsecmod convert data/synth_day data/synth_night --out converted --workers 2",
        _convert,
        "dsecmod.convert",
    ),
    "labels": (labels_command.SUMMARY, labels_command.DESCRIPTION, labels_command.configure, "dsecmod.commands.labels"),
    "eval": (
        "score predictions: frame mAP and video mAP as the DSEC-MOD paper (ACT protocol)",
        "Score per-frame detections (CSV), K-frame tubelets (CSV) or a MOC/RENet inference folder against labels:\n"
        "F-mAP@0.5, V-mAP@0.2, V-mAP@0.5 and V-mAP@0.5:0.95 exactly as ACT computes them (tubes linked by MOC's\n"
        "rules), per class and optionally per illumination; --json writes every figure (docs/evaluation.md).\n\n"
        "example: dsecmod eval --pred detections.csv --gt converted --split test --by illumination --json eval.json",
        _eval,
        "dsecmod.evaluation.cli",
    ),
    "export": (
        "write training shards (WebDataset) or the RENet layout",
        "From converted sequences write WebDataset tar shards per split (one sample per labelled key frame: the\n"
        "K-frame clip of RGB, event windows as .npy, labels and metadata as JSON; index.json last), or the layout\n"
        "RENet's training code reads (RGB-images/, Event-images*/, DSEC-GT.pkl). Deterministic and resumable;\n"
        "--executor ray fans out over a Ray cluster (docs/export.md).\n\n"
        "example: dsecmod export shards converted --out shards --split synthetic",
        _export,
        "dsecmod.export.cli",
    ),
    "review": (
        "review a converted sequence in rerun: RGB, windows, labels, predictions, findings",
        "Log a converted sequence into rerun: timelines frame and time, the aligned RGB and every event window as\n"
        "ON/OFF images, ground-truth boxes (class colours, track ids; moving solid, static dimmed), predictions\n"
        "with scores, the checker's findings as log entries and highlighted boxes, per-frame counts as time\n"
        "series, and a default layout. --save writes a file with no display; --serve prints a URL to open.\n\n"
        "example: dsecmod labels check converted/night --converted converted/night --json night.json; \\\n"
        "         dsecmod review converted/night --report night.json --save night.rrd && rerun night.rrd",
        _review,
        "dsecmod.review.record",
    ),
    "preview": (
        "contact sheets (PNG) and an MP4 of a converted sequence with its boxes",
        "A quick look without rerun: PNG contact sheets, one row per N-th frame (RGB | each window, boxes and\n"
        "findings drawn), and an MP4 of every frame (RGB | longest window).\n\n"
        "example: dsecmod preview converted/synth_night --out preview/night --every 5",
        _preview,
        "dsecmod.review.preview",
    ),
    "baseline": (
        "train, predict and score the bundled RENet and its fusion alternatives",
        "The bundled models (docs/model.md) as sanity baselines: list them, train one on exported shards\n"
        "(resumable run folders), write its predictions in the evaluation formats, score them, or run the whole\n"
        "synthetic sanity check (docs/baselines.md).\n\n"
        "example: dsecmod baseline train --shards shards --model renet --config cpu-fast --out runs/renet && \\\n"
        "         dsecmod baseline eval runs/renet --data shards --gt converted --split synthetic",
        _baseline,
        "dsecmod.baseline.cli",
    ),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dsecmod", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"dsecmod {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (summary, description, configure, _) in COMMANDS.items():
        configure(sub.add_parser(name, help=summary, description=description,
                                 formatter_class=argparse.RawDescriptionHelpFormatter))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return importlib.import_module(COMMANDS[args.command][3]).main(args)
    except DsecmodError as exc:
        print(f"dsecmod {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"dsecmod {args.command}: interrupted; no finished output was left half-written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
