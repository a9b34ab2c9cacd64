"""`dsecmod labels import | export | stats | check | motion | compare`: labels between formats, their figures and their checks.

The formats come from the registry `dsecmod.labels.formats` (no branch per format here: what a format can do is
its declared capabilities); the rules from `dsecmod.labels.check.RULES`. This module parses the arguments, prints
the summaries and maps the check's verdict to the exit status (1 when an error is found); the work is the
libraries'. Heavy modules (numpy, h5py, cv2) are imported inside `main`, so `dsecmod --help` stays fast.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from dsecmod.commands.arguments import deprecated_alias
from dsecmod.errors import DsecmodError
from dsecmod.labels.formats import LABEL_FORMATS, label_format, readable, writable
from dsecmod.labels.taxonomy import taxonomy_names
from dsecmod.protocol import LABELS_CSV

MOTION_REPORT = "dsecmod labels motion"
COMPARE_REPORT = "dsecmod labels compare"
CHECK_REPORT = "dsecmod labels check"  # kinds of the --json reports, which a rerun may replace
STATS_REPORT = "dsecmod labels stats"
SUMMARY = "import, export, check and count labels"
DESCRIPTION = """\
Moving-object labels in the canonical format (docs/label-format.md): import them from the DSEC-MOD
release, DSEC-Detection, COCO, CVAT or MOT, export them back, check them by rules (events included)
and count them per split, sequence and class.

example: dsecmod labels import --from renet-pkl DSEC-GT.pkl --out labels && dsecmod labels stats labels"""
RAW = argparse.RawDescriptionHelpFormatter


def _formats(names: tuple[str, ...]) -> str:
    return "\n".join(f"  {name:<10} {LABEL_FORMATS[name].description}" for name in names)


def configure(parser: argparse.ArgumentParser) -> None:
    """The four actions and their arguments."""
    sub = parser.add_subparsers(dest="labels_command", metavar="ACTION", required=True)
    imp = sub.add_parser(
        "import",
        help="bring labels into the canonical format: DIR/<seq>/labels.csv",
        description="Import labels into DIR/<seq>/labels.csv + labels.yaml. What a format holds\n"
        f"that the canonical one cannot is named in a warning.\n\nformats:\n{_formats(readable())}"
        "\n\nexample: dsecmod labels import --from renet-pkl DSEC-GT.pkl --out labels/",
        formatter_class=RAW,
    )
    imp.add_argument("--from", dest="fmt", required=True, choices=readable())
    imp.add_argument("src", metavar="SRC", help="the file to import")
    imp.add_argument("--out", required=True, help="folder for <seq>/labels.csv")
    imp.add_argument(
        "--overwrite",
        action="store_true",
        help="replace labels.csv / labels.yaml / split.yaml already in --out (refused otherwise)",
    )
    needs = ", ".join(n for n in readable() if LABEL_FORMATS[n].needs_sequence)
    stamps = " and ".join(n for n in readable() if LABEL_FORMATS[n].takes_timestamps)
    imp.add_argument(
        "--sequence",
        help=f"the raw sequence: {needs} needs its timestamps and calibration; {stamps} "
        "take its image timestamps for t_us; every format takes its name",
    )
    pickers = ", ".join(n for n in readable() if LABEL_FORMATS[n].picks_taxonomy)
    imp.add_argument(
        "--taxonomy",
        choices=taxonomy_names(),
        help=f"{pickers}: the taxonomy (annotations/taxonomies/) the file's class names belong to (default: dsec-mod)",
    )
    exp = sub.add_parser(
        "export",
        help="write canonical labels in another format",
        description="Export LABELS (a labels.csv, a folder holding one, or DIR/<seq>/labels.csv).\n\n"
        f"formats:\n{_formats(writable())}\n\n"
        "example: dsecmod labels export --to coco converted/synth_day --out synth_day.json",
        formatter_class=RAW,
    )
    exp.add_argument("--to", dest="fmt", required=True, choices=writable())
    exp.add_argument("labels", metavar="LABELS")
    exp.add_argument("--out", required=True, help="the file (a folder for MOT with several sequences)")
    exp.add_argument("--overwrite", action="store_true", help="replace output files already there (refused otherwise)")
    exp.add_argument(
        "--sequence",
        metavar="SEQ_DIR",
        help=f"the raw sequence: {needs} writes in the distorted frame and needs its calibration and timestamps",
    )
    splits = ", ".join(n for n in writable() if LABEL_FORMATS[n].holds_splits)
    export_split = exp.add_argument(
        "--split-file",
        metavar="NAME|FILE",
        help=f"{splits}: the split whose train/test parts fill train_videos/test_videos (a name of "
        "annotations/splits/ or a YAML; default: LABELS/split.yaml where an import left one, else "
        "dsec-mod); a sequence in neither part is an error",
    )
    deprecated_alias(exp, "--split", export_split)
    st = sub.add_parser(
        "stats",
        help="frames, tracks, boxes, lengths, sizes per split, sequence and class",
        description="Figures of LABELS per split (annotations/splits), sequence and class.\n\n"
        "example: dsecmod labels stats labels/",
        formatter_class=RAW,
    )
    st.add_argument("labels", metavar="LABELS")
    stats_split = st.add_argument(
        "--split-file",
        default="dsec-mod",
        metavar="NAME|FILE",
        help="a split of annotations/splits/ or a split YAML (default: %(default)s)",
    )
    deprecated_alias(st, "--split", stats_split)
    st.add_argument("--json", help="also write the figures as JSON")
    check = sub.add_parser(
        "check",
        help="rule-based checks of labels, with events where given",
        description="Check LABELS with rules of stable codes (see docs/labels.md); exit 1 when an "
        "error is found.\n\nexample: dsecmod labels check labels/ --converted converted/",
        formatter_class=RAW,
    )
    configure_check(check)
    motion = sub.add_parser(
        "motion",
        help="decide from the events which boxes move: the moving column per box",
        description="Decide from the events of SEQ_DIR whether each track of LABELS moves in "
        "the world (ego-motion\nfrom the background events, then each box's event flow and "
        "growth against what a static\nobject at its ground-contact depth would show; see "
        "docs/labels.md) and write DIR/<seq>/labels.csv\nwith the moving column set per box "
        "(a track may start or stop moving), and a per-track report.\n\nexample: dsecmod "
        "labels import --from dsec-det tracks.npy --sequence raw/zurich_city_09_a --out det\n"
        "         dsecmod labels motion det --sequence raw/zurich_city_09_a --out mod --json "
        "motion.json",
        formatter_class=RAW,
    )
    motion.add_argument("labels", metavar="LABELS", help="a labels.csv, a folder holding one, or DIR/<seq>/labels.csv")
    motion.add_argument("--sequence", metavar="SEQ_DIR", required=True, help="the raw DSEC sequence of the labels")
    motion.add_argument("--out", required=True, metavar="DIR", help="folder for <seq>/labels.csv + labels.yaml")
    motion.add_argument("--json", metavar="REPORT", help="also write the per-track decisions as JSON")
    motion.add_argument(
        "--drop-static", action="store_true", help="keep only boxes decided moving: DSEC-MOD-style moving-only labels"
    )
    motion.add_argument("--overwrite", action="store_true", help="replace labels already in --out (refused otherwise)")
    motion.add_argument("--quiet", action="store_true", help="no progress bar")
    cmp = sub.add_parser(
        "compare",
        help="match the tracks of two label sets: matched, missing, moving and class agreement",
        description="Match the tracks of A and B (label sets of the same sequences) by "
        "spatio-temporal IoU and report\nmatched / only-in-A / only-in-B tracks and boxes and the "
        "agreement of the moving flag and the\nclass: how proposals compare with the release's "
        "labels.\n\nexample: dsecmod labels compare mod/ release/ --json compare.json",
        formatter_class=RAW,
    )
    cmp.add_argument("a", metavar="A", help="labels: a labels.csv, a folder holding one, or DIR/<seq>/labels.csv")
    cmp.add_argument("b", metavar="B", help="labels of the same sequences")
    cmp.add_argument(
        "--min-st-iou",
        type=float,
        default=0.3,
        help="spatio-temporal IoU from which two tracks match (default: %(default)s)",
    )
    cmp.add_argument(
        "--min-box-iou",
        type=float,
        default=0.5,
        help="IoU from which two boxes of matched tracks match (default: %(default)s)",
    )
    cmp.add_argument("--json", metavar="REPORT", help="also write every matched pair and unmatched track as JSON")


def configure_check(parser: argparse.ArgumentParser) -> None:
    """`labels check LABELS [--sequence SEQ_DIR | --converted DIR] [--thresholds FILE] [--json REPORT]`."""
    parser.add_argument("labels", metavar="LABELS", help="a labels.csv, a folder holding one, or DIR/<seq>/labels.csv")
    events = parser.add_mutually_exclusive_group()
    events.add_argument(
        "--sequence", metavar="SEQ_DIR", help="the raw DSEC sequence: its frame count and events (for the event rules)"
    )
    events.add_argument(
        "--converted",
        metavar="DIR",
        help="a converted sequence folder (frames.csv, events.h5) or a root of them: frames and events",
    )
    thresholds = parser.add_argument(
        "--thresholds", metavar="FILE", help="YAML overlaying the thresholds of annotations/checks.yaml"
    )
    deprecated_alias(parser, "--config", thresholds)
    parser.add_argument("--json", metavar="REPORT", help="also write findings, summary and config as JSON")


def main(args: argparse.Namespace) -> int:
    """Run the chosen action; its exit status."""
    action = {
        "import": _import,
        "export": _export,
        "stats": _stats,
        "check": check_main,
        "motion": _motion,
        "compare": _compare,
    }[args.labels_command]
    return action(args)


def _print_warnings(warnings: list[str]) -> None:
    for w in warnings:
        print(f"warning: {w}")


def _import(args: argparse.Namespace) -> int:
    from dsecmod.labels.collection import write_import

    src = Path(args.src)
    result = label_format(args.fmt).read(src, args.sequence, args.taxonomy)
    stamp = (
        json.dumps({"from": args.fmt, "src": str(src.resolve()), "sequence": args.sequence, "taxonomy": args.taxonomy})
        + "\n"
    )
    paths = write_import(args.out, result, stamp, args.overwrite)
    _print_warnings(result.warnings)
    boxes = sum(len(s.table) for s in result.sets.values())
    tracks = sum(len(set(s.table["track_id"].tolist())) for s in result.sets.values())
    print(f"imported {boxes:,} boxes of {tracks:,} tracks in {len(paths)} sequences from {src} into {args.out}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from dsecmod.labels.collection import SPLIT_FILE, load_label_sets
    from dsecmod.labels.split import load_split

    sets = load_label_sets(args.labels)
    fmt = label_format(args.fmt)
    if args.split_file and not fmt.holds_splits:
        holders = " or ".join(n for n in writable() if LABEL_FORMATS[n].holds_splits)
        raise DsecmodError(
            f"--split-file is for --to {holders}; {fmt.name} holds no splits", args.labels, "leave --split-file out"
        )
    out = Path(args.out)
    split_file = Path(args.labels) / SPLIT_FILE
    default = (str(split_file) if split_file.is_file() else "dsec-mod") if fmt.holds_splits else None
    split = args.split_file or default
    if args.sequence and not fmt.needs_sequence:
        raise DsecmodError(f"{fmt.name} needs no --sequence", args.sequence, "leave --sequence out")
    written = fmt.write(sets, out, None if split is None else load_split(split), args.overwrite, args.sequence)
    _print_warnings(written.warnings)
    given = sum(len(s.table) for s in sets.values())
    left_out = (
        f" ({given - written.boxes:,} of the {given:,} left out: the warnings say which)"
        if written.boxes != given
        else ""
    )
    print(f"exported {written.boxes:,} boxes of {len(sets)} sequences to {out}{left_out}")
    return 0


def _stats(args: argparse.Namespace) -> int:
    from dsecmod.files import replaceable_report, write_json_report
    from dsecmod.labels.collection import load_label_sets
    from dsecmod.labels.split import load_split
    from dsecmod.labels.stats import format_stats, label_stats

    if args.json:
        replaceable_report(args.json, STATS_REPORT)
    report = label_stats(load_label_sets(args.labels), load_split(args.split_file))
    print(format_stats(report))
    if args.json:
        write_json_report(args.json, STATS_REPORT, report)
    return 0


def _motion(args: argparse.Namespace) -> int:
    """`labels motion`: the moving flag per box from the events, the labels written, a table per track."""
    import time
    from dataclasses import asdict, replace

    from dsecmod.dsec.sequence import Sequence
    from dsecmod.files import replaceable_report, write_json_report
    from dsecmod.labels.check import pair
    from dsecmod.labels.collection import ImportResult, LabelSet, load_label_sets, write_import
    from dsecmod.labels.motion import MotionConfig, estimate_motion

    if args.json:
        replaceable_report(args.json, MOTION_REPORT)
    sets = load_label_sets(args.labels)
    seq = Sequence(args.sequence)
    name = next(iter(pair(sets, {seq.name: seq}, args.sequence)))
    label_set = sets[name]
    given = Path(args.labels).resolve()
    if (Path(args.out) / name / LABELS_CSV).resolve() in (given, given / LABELS_CSV, given / name / LABELS_CSV):
        raise DsecmodError(
            "--out holds the LABELS given: labels motion never replaces its input",
            args.out,
            "give another --out folder",
        )
    config = MotionConfig()
    start = time.perf_counter()
    result = estimate_motion(seq, label_set.table, config, progress=not args.quiet)
    elapsed = time.perf_counter() - start
    table = result.table[result.table["moving"] == 1] if args.drop_static else result.table
    meta = replace(label_set.meta, source=f"{label_set.meta.source}; moving decided by dsecmod labels motion")
    stamp = (
        json.dumps(
            {
                "motion": str(Path(args.labels).resolve()),
                "sequence": str(seq.path.resolve()),
                "drop_static": args.drop_static,
            }
        )
        + "\n"
    )
    write_import(args.out, ImportResult({name: LabelSet(name, table, meta)}), stamp, args.overwrite)
    counts = Counter(t.decision for t in result.tracks)
    print(
        f"{name}: {len(result.tracks)} tracks in {elapsed:.1f} s: "
        + ", ".join(f"{counts[d]} {d}" for d in ("moving", "static", "uncertain"))
    )
    print(f"  {'track':>5}  {'class':<13} {'decision':<9} {'score':>6} {'conf':>5} {'frames':>6}  why")
    for t in result.tracks:
        print(
            f"  {t.track_id:>5}  {t.cls:<13} {t.decision:<9} {t.score:>6.2f} {t.confidence:>5.2f} "
            f"{t.frames:>6}  {t.why}"
        )
    moving = int(result.table["moving"].sum())
    print(
        f"wrote {Path(args.out) / name / 'labels.csv'}: {len(table):,} boxes ({moving:,} of {len(result.table):,} "
        f"moving{', static ones dropped' if args.drop_static else ''})"
    )
    if args.json:
        write_json_report(
            args.json,
            MOTION_REPORT,
            {
                "sequence": name,
                "seconds": round(elapsed, 2),
                "config": asdict(config),
                "tracks": [asdict(t) for t in result.tracks],
            },
        )
    return 0


def _compare(args: argparse.Namespace) -> int:
    """`labels compare`: a line per sequence, the totals, the tracks whose moving flag or class disagree."""
    from dataclasses import asdict

    from dsecmod.files import replaceable_report, write_json_report
    from dsecmod.labels.collection import load_label_sets
    from dsecmod.labels.compare import compare

    if args.json:
        replaceable_report(args.json, COMPARE_REPORT)
    if not (0 < args.min_st_iou <= 1 and 0 < args.min_box_iou <= 1):
        raise DsecmodError("--min-st-iou and --min-box-iou must be in (0, 1]", args.a, "pass values such as 0.3")
    result = compare(load_label_sets(args.a), load_label_sets(args.b), args.min_st_iou, args.min_box_iou)
    if not result.sequences:
        raise DsecmodError("A and B share no sequence", args.b, "compare label sets of the same sequences")
    print(
        f"{'sequence':<24} {'tracks A':>8} {'tracks B':>8} {'matched':>7} {'only A':>6} {'only B':>6} "
        f"{'boxes matched':>13} {'moving agree':>12} {'class agree':>11}"
    )
    for s in result.sequences:
        print(
            f"{s.sequence:<24} {s.tracks_a:>8} {s.tracks_b:>8} {len(s.matched):>7} {len(s.only_a):>6} "
            f"{len(s.only_b):>6} {s.boxes_matched:>13,} {_share(s.boxes_moving_agree, s.boxes_matched):>12} "
            f"{_share(s.tracks_class_agree, len(s.matched)):>11}"
        )
    total = result.total
    print(
        f"total: {total('matched')} matched tracks of {total('tracks_a')} in A and {total('tracks_b')} in B "
        f"({total('only_a')} only in A, {total('only_b')} only in B); {total('boxes_matched'):,} matched boxes of "
        f"{total('boxes_a'):,} and {total('boxes_b'):,}; moving flag agrees on "
        f"{_share(total('boxes_moving_agree'), total('boxes_matched'))} of the matched boxes and "
        f"{_share(total('tracks_moving_agree'), total('matched'))} of the matched tracks, class on "
        f"{_share(total('tracks_class_agree'), total('matched'))}"
    )
    for s in result.sequences:
        for p in s.matched:
            if p.moving_a != p.moving_b or p.class_a != p.class_b:
                print(
                    f"  {s.sequence} track {p.track_a} (A: {p.class_a}, {'moving' if p.moving_a else 'static'}) ~ "
                    f"track {p.track_b} (B: {p.class_b}, {'moving' if p.moving_b else 'static'}), "
                    f"ST-IoU {p.st_iou:.2f}"
                )
    for which, names in (("A", result.only_in_a), ("B", result.only_in_b)):
        if names:
            print(f"note: only in {which}, not compared: {', '.join(names)}")
    if args.json:
        write_json_report(
            args.json,
            COMPARE_REPORT,
            {"min_st_iou": args.min_st_iou, "min_box_iou": args.min_box_iou, **asdict(result)},
        )
    return 0


def _share(part: int, whole: int) -> str:
    return f"{part / whole:.1%}" if whole else "-"


def check_main(args: argparse.Namespace) -> int:
    """`labels check`: the findings per sequence and a count per code; 1 when any finding is an error."""
    from dsecmod.dsec.sequence import Sequence
    from dsecmod.files import replaceable_report, write_json_report
    from dsecmod.labels.check import (
        check,
        converted_folders,
        format_findings,
        load_check_config,
        pair,
        raw_source_problem,
        report_document,
    )
    from dsecmod.labels.collection import load_label_sets

    if args.json:
        replaceable_report(args.json, CHECK_REPORT)
    config = load_check_config(Path(args.thresholds) if args.thresholds else None)
    sets = load_label_sets(args.labels, lenient=True)
    sequences = converted = None
    if args.sequence:
        seq = Sequence(args.sequence)
        sequences = pair(sets, {seq.name: seq}, args.sequence)
    elif args.converted:
        converted = pair(sets, converted_folders(Path(args.converted)), args.converted)
    findings = check(sets, config, sequences, converted)
    print(format_findings(findings, sorted(sets)))
    if not (args.sequence or args.converted):
        print(
            "note: no --sequence or --converted: box-no-events and missed-cluster skipped, frame-outside "
            "checked only where the labels know the frame count"
        )
    for name, folder in sorted((converted or {}).items()):
        problem = raw_source_problem(Path(folder))
        if problem:
            print(
                f"note: {name}: moving-looks-static and static-looks-moving skipped: {problem}; they need the raw "
                "events (pass --sequence RAW_SEQ to run them)"
            )
    if args.json:
        write_json_report(args.json, CHECK_REPORT, report_document(findings, sorted(sets), config))
    return 1 if any(f.severity == "error" for f in findings) else 0
