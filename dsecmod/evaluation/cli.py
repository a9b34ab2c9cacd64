"""`dsecmod eval`: score predictions against labels with the paper's metrics and print the paper's table."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dsecmod.converted import ConvertedSequence
from dsecmod.errors import DsecmodError
from dsecmod.evaluation.evaluate import STATIC_POLICIES, EvalResult, Scores, evaluate
from dsecmod.evaluation.nms import NMS_MODES
from dsecmod.evaluation.predictions import is_tubelets, read_predictions
from dsecmod.files import write_bytes_atomic
from dsecmod.labels.collection import LabelSet, load_label_sets
from dsecmod.labels.illumination import sequence_illumination
from dsecmod.labels.split import load_split
from dsecmod.labels.taxonomy import load_taxonomy


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--pred", required=True, metavar="FILE",
                        help="predictions: a detections CSV, a tubelets CSV or a MOC/RENet inference folder "
                        "DIR/<video>/<frame>.pkl (docs/evaluation.md)")
    parser.add_argument("--gt", required=True, metavar="LABELS",
                        help="ground truth: a labels.csv, a folder holding one, DIR/<seq>/labels.csv or a converted root")
    parser.add_argument("--split", default="all",
                        help="evaluate only this part of --split-file (train, test) or all sequences given (default)")
    parser.add_argument("--split-file", default="dsec-mod",
                        help="a split of annotations/splits/ or a split YAML (default: %(default)s)")
    parser.add_argument("--by", choices=("illumination",), help="also score each illumination (day, twilight, night)")
    parser.add_argument("--json", metavar="OUT", help="also write every score as JSON (fractions in [0, 1])")
    parser.add_argument("--iou", type=float, default=0.5, help="IoU threshold of frame AP (default: %(default)s)")
    parser.add_argument("--class-agnostic", action="store_true",
                        help="score all classes as one (the release's single class 'Moving')")
    parser.add_argument("--static", choices=STATIC_POLICIES, default="false-positive",
                        help="a detection on a static object (moving=0): a false positive as in the paper (default), "
                        "or left out")
    parser.add_argument("--nms", choices=NMS_MODES, default="soft",
                        help="NMS 0.6 per frame (frame AP) and per start frame (tube building): soft, the paper's own "
                        "code (overlaps rescored by 1 - IoU, nothing dropped; default); hard (overlaps dropped, as "
                        "ACT describes it); none (scored as given, for detectors that did their own NMS)")
    parser.add_argument("--allow-unmatched", action="store_true",
                        help="score predictions of no ground-truth sequence, or past a sequence's last frame, as "
                        "false positives with a warning instead of stopping (the usual cause is a 1-based frame "
                        "number or a misnamed sequence)")
    parser.add_argument("--pickle-taxonomy", metavar="NAME",
                        help="the taxonomy whose classes a MOC/RENet pickle's 1-based label keys index; without it a "
                        "pickle folder is scored class-agnostic")


def main(args: argparse.Namespace) -> int:
    sets = _split_sets(load_label_sets(args.gt), args.split, args.split_file, Path(args.gt))
    pickle_folder = Path(args.pred).is_dir()
    classes = load_taxonomy(args.pickle_taxonomy).classes if args.pickle_taxonomy else None
    predictions = read_predictions(args.pred, classes)
    illumination = {name: _illumination(name, _folder(Path(args.gt), name)) for name in sets} if args.by else None
    if args.by and not any(illumination.values()):  # type: ignore[union-attr]
        raise DsecmodError("the illumination of no sequence is known", args.gt,
                           "convert the sequences (meta.yaml records it), or list them in annotations/illumination.yaml")
    agnostic = args.class_agnostic or (pickle_folder and classes is None)
    result = evaluate(predictions, sets, frame_iou=args.iou, illumination=illumination, static=args.static,
                      class_agnostic=agnostic, nms=args.nms, allow_unmatched=args.allow_unmatched)
    kind = "tubelets" if is_tubelets(predictions) else "per-frame detections"
    scored = "class-agnostic" if agnostic else "per class"
    print(f"{len(sets)} sequences; {len(predictions):,} {kind} from {args.pred}; scored {scored}, static objects: "
          f"{args.static}; {args.nms} NMS")
    print(format_table(result))
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        write_bytes_atomic(args.json, (json.dumps(result.to_json(), indent=2) + "\n").encode())
        print(f"wrote {args.json}")
    return 0


def _split_sets(sets: dict[str, LabelSet], part: str, split_file: str, gt: Path) -> dict[str, LabelSet]:
    """The label sets of one part of the split ('all': every one)."""
    if part == "all":
        return sets
    split = load_split(split_file)
    if part not in split.sequences:
        raise DsecmodError(f"split {split.name} has no part '{part}'", gt,
                           f"use --split all or one of {', '.join(split.sequences)}")
    chosen = {name: s for name, s in sets.items() if split.part_of(name) == part}
    if not chosen:
        raise DsecmodError(f"none of the {len(sets)} sequences ({', '.join(list(sets)[:4])}) is in {split.name}'s "
                           f"{part} part", gt, "use --split all (the default), or a --split-file naming them")
    return chosen


def _folder(gt: Path, name: str) -> Path:
    """The folder of sequence `name`'s labels.csv under LABELS (see load_label_sets)."""
    if gt.is_file():
        return gt.parent
    return gt if (gt / "labels.csv").is_file() else gt / name


def _illumination(name: str, folder: Path) -> str | None:
    """A converted sequence's meta.yaml, else the known or synthetic illumination."""
    if (folder / "meta.yaml").is_file():
        return ConvertedSequence.open(folder).illumination
    return sequence_illumination(name, folder)


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f}"


def _row(name: str, frame_ap: float | None, video: dict[str, float | None], extra: str = "") -> str:
    return f"{name:<14}{_percent(frame_ap):>10}" + "".join(f"{_percent(v):>15}" for v in video.values()) + extra


def format_table(result: EvalResult) -> str:
    """The paper's table (percent): all sequences, then each illumination, then each class with ground truth."""
    iou = f"{result.frame_iou:g}"
    header = f"{'':<14}{'F-mAP@' + iou:>10}" + "".join(f"{'V-mAP@' + k:>15}" for k in result.video_map)
    groups: dict[str, Scores] = {"all": result.overall, **result.per_illumination}
    lines = [header] + [_row(name, s.frame_map, s.video_map, f"   ({len(s.sequences)} sequence"
                             f"{'' if len(s.sequences) == 1 else 's'})") for name, s in groups.items()]
    lines += ["", f"{'class':<14}{'F-AP@' + iou:>10}" + "".join(f"{'V-AP@' + k:>15}" for k in result.video_map)
              + f"{'boxes':>9}{'tubes':>7}"]
    lines += [_row(name, c.frame_ap, c.video_ap, f"{c.ground_truth_boxes:>9}{c.ground_truth_tubes:>7}")
              for name, c in result.per_class.items() if c.ground_truth_boxes]
    return "\n".join(lines)
