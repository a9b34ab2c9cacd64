"""`dsecmod eval`: score predictions against labels with the paper's metrics and print the paper's table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from dsecmod.commands.arguments import deprecated_alias
from dsecmod.evaluation.options import NMS_MODES, STATIC_POLICIES
from dsecmod.files import replaceable_report

if TYPE_CHECKING:
    from dsecmod.evaluation.scoring import EvalResult

EVAL_REPORT = "dsecmod eval"  # the kind of its --json report, which a rerun may replace
SUMMARY = "score predictions: frame mAP and video mAP as the DSEC-MOD paper (ACT protocol)"
DESCRIPTION = """\
Score per-frame detections (CSV), K-frame tubelets (CSV) or a MOC/RENet inference folder against labels:
F-mAP@0.5, V-mAP@0.2, V-mAP@0.5 and V-mAP@0.5:0.95 exactly as ACT computes them (tubes linked by MOC's
rules), per class and optionally per illumination; --json writes every figure (docs/evaluation.md).

example: dsecmod eval --pred detections.csv --gt converted --part test --by illumination --json eval.json"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod eval`: the predictions, the ground truth, the split part, per-illumination scores,
    the JSON report and the matching options (IoU, class-agnostic, static boxes, NMS)."""
    parser.add_argument(
        "--pred",
        required=True,
        metavar="FILE",
        help="predictions: a detections CSV, a tubelets CSV or a MOC/RENet inference folder "
        "DIR/<video>/<frame>.pkl (docs/evaluation.md)",
    )
    parser.add_argument(
        "--gt",
        required=True,
        metavar="LABELS",
        help="ground truth: a labels.csv, a folder holding one, DIR/<seq>/labels.csv or a converted root",
    )
    part = parser.add_argument(
        "--part",
        default="all",
        help="evaluate only this part of --split-file (train, test) or all sequences given (default)",
    )
    deprecated_alias(parser, "--split", part)
    parser.add_argument(
        "--split-file", default="dsec-mod", help="a split of annotations/splits/ or a split YAML (default: %(default)s)"
    )
    parser.add_argument("--by", choices=("illumination",), help="also score each illumination (day, twilight, night)")
    parser.add_argument("--json", metavar="OUT", help="also write every score as JSON (fractions in [0, 1])")
    parser.add_argument("--iou", type=float, default=0.5, help="IoU threshold of frame AP (default: %(default)s)")
    parser.add_argument(
        "--class-agnostic", action="store_true", help="score all classes as one (the release's single class 'Moving')"
    )
    parser.add_argument(
        "--static",
        choices=STATIC_POLICIES,
        default="false-positive",
        help="a detection on a static object (moving=0): a false positive as in the paper (default), or left out",
    )
    parser.add_argument(
        "--nms",
        choices=NMS_MODES,
        default="soft",
        help="NMS 0.6 per frame (frame AP) and per start frame (tube building): soft, the paper's own "
        "code (overlaps rescored by 1 - IoU, nothing dropped; default); hard (overlaps dropped, as "
        "ACT describes it); none (scored as given, for detectors that did their own NMS)",
    )
    parser.add_argument(
        "--allow-unmatched",
        action="store_true",
        help="score predictions of no ground-truth sequence, or past a sequence's last frame, as "
        "false positives with a warning instead of stopping (the usual cause is a 1-based frame "
        "number or a misnamed sequence)",
    )
    parser.add_argument(
        "--pickle-taxonomy",
        metavar="NAME",
        help="the taxonomy whose classes a MOC/RENet pickle's 1-based label keys index; without it a "
        "pickle folder is scored class-agnostic",
    )


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod eval`: score the predictions against the labels of the chosen part (F-mAP, V-mAP), print the paper's
    table and write the JSON when asked; exit status 0."""
    from dsecmod.evaluation.ground_truth import illumination_by_sequence, split_part
    from dsecmod.evaluation.predictions import is_tubelets, read_predictions
    from dsecmod.evaluation.scoring import evaluate
    from dsecmod.labels.collection import load_label_sets
    from dsecmod.labels.taxonomy import load_taxonomy

    if args.json:
        replaceable_report(args.json, EVAL_REPORT)
    sets = split_part(load_label_sets(args.gt), args.part, args.split_file, args.gt)
    pickle_folder = Path(args.pred).is_dir()
    classes = load_taxonomy(args.pickle_taxonomy).classes if args.pickle_taxonomy else None
    predictions = read_predictions(args.pred, classes)
    illumination = illumination_by_sequence(list(sets), args.gt) if args.by else None
    agnostic = args.class_agnostic or (pickle_folder and classes is None)
    result = evaluate(
        predictions,
        sets,
        frame_iou=args.iou,
        illumination=illumination,
        static=args.static,
        class_agnostic=agnostic,
        nms=args.nms,
        allow_unmatched=args.allow_unmatched,
    )
    report(
        result,
        len(sets),
        "tubelets" if is_tubelets(predictions) else "per-frame detections",
        len(predictions),
        args.pred,
        args.json,
    )
    return 0


def report(result: EvalResult, sequences: int, kind: str, count: int, source: str | Path, json_out: str | None) -> None:
    """Print what was scored and how (from the result's settings), the paper's table and the warnings; write the
    JSON when asked. `dsecmod eval` and `baseline eval` both report through here."""
    from dsecmod.files import write_json_report

    settings = result.settings
    scored = "class-agnostic" if settings["class_agnostic"] else "per class"
    print(
        f"{sequences} sequences; {count:,} {kind} from {source}; scored {scored}, static objects: "
        f"{settings['static']}; {settings['nms']} NMS"
    )
    print(format_table(result))
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if json_out:
        write_json_report(json_out, EVAL_REPORT, result.to_json())
        print(f"wrote {json_out}")


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f}"


def _row(name: str, frame_ap: float | None, video: dict[str, float | None], extra: str = "") -> str:
    return f"{name:<14}{_percent(frame_ap):>10}" + "".join(f"{_percent(v):>15}" for v in video.values()) + extra


def format_table(result: EvalResult) -> str:
    """The paper's table (percent): all sequences, then each illumination, then each class with ground truth."""
    iou = f"{result.frame_iou:g}"
    header = f"{'':<14}{'F-mAP@' + iou:>10}" + "".join(f"{'V-mAP@' + k:>15}" for k in result.video_map)
    groups = {"all": result.overall, **result.per_illumination}
    lines = [header] + [
        _row(name, s.frame_map, s.video_map, f"   ({len(s.sequences)} sequence{'' if len(s.sequences) == 1 else 's'})")
        for name, s in groups.items()
    ]
    lines += [
        "",
        f"{'class':<14}{'F-AP@' + iou:>10}"
        + "".join(f"{'V-AP@' + k:>15}" for k in result.video_map)
        + f"{'boxes':>9}{'tubes':>7}",
    ]
    lines += [
        _row(name, c.frame_ap, c.video_ap, f"{c.ground_truth_boxes:>9}{c.ground_truth_tubes:>7}")
        for name, c in result.per_class.items()
        if c.ground_truth_boxes
    ]
    return "\n".join(lines)
