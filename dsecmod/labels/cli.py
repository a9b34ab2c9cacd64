"""`dsecmod labels import | export | stats | check`."""

from __future__ import annotations

import argparse
import importlib
import json
from pathlib import Path

import yaml

from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.files import write_bytes_atomic
from dsecmod.labels.collection import load_label_sets, write_label_sets
from dsecmod.labels.split import load_split

IMPORT_FORMATS = ("renet-pkl", "dsec-det", "coco", "cvat", "mot")
EXPORT_FORMATS = ("renet-pkl", "coco", "cvat", "mot")
SPLIT_FILE = "split.yaml"  # beside DIR/<seq>/ when the source named its train/test lists (renet-pkl)


def _module(name: str):  # type: ignore[no-untyped-def]
    return importlib.import_module(f"dsecmod.labels.formats.{name.replace('-', '_')}")


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="labels_command", metavar="ACTION", required=True)
    imp = sub.add_parser("import", help="bring labels into the canonical format: DIR/<seq>/labels.csv",
                         description="Import labels from the DSEC-MOD release pickle, DSEC-Detection tracks.npy, COCO "
                         "JSON, CVAT for video 1.1 XML or MOT txt into DIR/<seq>/labels.csv + labels.yaml. What a "
                         "format holds that the canonical one cannot is named in a warning.\n\n"
                         "example: dsecmod labels import --from renet-pkl DSEC-GT.pkl --out labels/",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    imp.add_argument("--from", dest="fmt", required=True, choices=IMPORT_FORMATS)
    imp.add_argument("src", metavar="SRC", help="the file to import")
    imp.add_argument("--out", required=True, help="folder for <seq>/labels.csv")
    imp.add_argument("--sequence", help="the raw sequence: dsec-det needs its timestamps and calibration; cvat and mot "
                     "take its image timestamps for t_us; every format takes its name")
    exp = sub.add_parser("export", help="write canonical labels in another format",
                         description="Export LABELS (a labels.csv, a folder holding one, or DIR/<seq>/labels.csv) "
                         "as the release pickle, COCO JSON, CVAT for video XML or MOT txt.\n\n"
                         "example: dsecmod labels export --to coco converted/synth_day --out synth_day.json",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    exp.add_argument("--to", dest="fmt", required=True, choices=EXPORT_FORMATS)
    exp.add_argument("labels", metavar="LABELS")
    exp.add_argument("--out", required=True, help="the file (a folder for MOT with several sequences)")
    exp.add_argument("--split", metavar="NAME|FILE",
                     help="renet-pkl: the split whose train/test parts fill train_videos/test_videos (a name of "
                     "annotations/splits/ or a YAML; default: LABELS/split.yaml where an import left one, else "
                     "dsec-mod); a sequence in neither part is an error")
    st = sub.add_parser("stats", help="frames, tracks, boxes, lengths, sizes per split, sequence and class",
                        description="Figures of LABELS per split (annotations/splits), sequence and class.\n\n"
                        "example: dsecmod labels stats labels/", formatter_class=argparse.RawDescriptionHelpFormatter)
    st.add_argument("labels", metavar="LABELS")
    st.add_argument("--split", default="dsec-mod", help="split of annotations/splits (default: %(default)s)")
    st.add_argument("--json", help="also write the figures as JSON")
    from dsecmod.labels.check_cli import configure as configure_check

    check = sub.add_parser("check", help="rule-based checks of labels, with events where given",
                           description="Check LABELS with rules of stable codes (see docs/labels.md); exit 1 when an "
                           "error is found.\n\nexample: dsecmod labels check labels/ --converted converted/",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    configure_check(check)


def main(args: argparse.Namespace) -> int:
    if args.labels_command == "import":
        return _import(args)
    if args.labels_command == "export":
        return _export(args)
    if args.labels_command == "stats":
        return _stats(args)
    from dsecmod.labels.check_cli import main as check_main

    return check_main(args)


def _print_warnings(warnings: list[str]) -> None:
    for w in warnings:
        print(f"warning: {w}")


def _import(args: argparse.Namespace) -> int:
    module = _module(args.fmt)
    src = Path(args.src)
    # dsec-det needs the raw sequence folder; the others take its name (to pick or name one sequence), and CVAT and
    # MOT, which hold no time, take its image timestamps when it is a raw sequence folder
    if args.fmt == "dsec-det":
        result = module.read(src, args.sequence)
    elif args.sequence and args.fmt in ("cvat", "mot") and Sequence(args.sequence).find("timestamps"):
        name = Path(args.sequence).name
        result = module.read(src, name, timestamps={name: Sequence(args.sequence).frame_timing.timestamps_us})
    else:
        result = module.read(src, Path(args.sequence).name if args.sequence else None)
    paths = write_label_sets(args.out, result.sets)
    if result.splits:
        write_bytes_atomic(Path(args.out) / SPLIT_FILE, yaml.safe_dump(result.splits, sort_keys=False).encode())
    _print_warnings(result.warnings)
    boxes = sum(len(s.table) for s in result.sets.values())
    tracks = sum(len(set(s.table["track_id"].tolist())) for s in result.sets.values())
    print(f"imported {boxes:,} boxes of {tracks:,} tracks in {len(paths)} sequences from {src} into {args.out}")
    return 0


def _export(args: argparse.Namespace) -> int:
    sets = load_label_sets(args.labels)
    module = _module(args.fmt)
    out = Path(args.out)
    if args.fmt == "renet-pkl":
        split_file = Path(args.labels) / SPLIT_FILE
        warnings = module.write(sets, out, load_split(args.split or (str(split_file) if split_file.is_file()
                                                                      else "dsec-mod")))
    elif args.split:
        raise DsecmodError(f"--split is for --to renet-pkl; {args.fmt} holds no splits", args.labels,
                           "leave --split out")
    else:
        taxonomies = {s.meta.taxonomy for s in sets.values()}
        if len(taxonomies) != 1:
            raise DsecmodError(f"the label sets mix taxonomies {sorted(taxonomies)}", args.labels,
                               "export sequences of one taxonomy at a time")
        warnings = module.write(sets, out, taxonomies.pop())
    _print_warnings(warnings)
    print(f"exported {sum(len(s.table) for s in sets.values()):,} boxes of {len(sets)} sequences to {out}")
    return 0


def _stats(args: argparse.Namespace) -> int:
    from dsecmod.labels.stats import format_stats, label_stats

    report = label_stats(load_label_sets(args.labels), load_split(args.split))
    print(format_stats(report))
    if args.json:
        write_bytes_atomic(args.json, json.dumps(report, indent=2).encode())
    return 0
