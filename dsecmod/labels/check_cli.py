"""`dsecmod labels check LABELS [--sequence SEQ_DIR | --converted DIR] [--config FILE] [--json REPORT]`.

Prints the findings per sequence and a count per code; exit status 1 when any finding is an error.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import TypedDict, TypeVar

from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.files import write_bytes_atomic
from dsecmod.labels.check import RULES, Finding, check, load_check_config
from dsecmod.labels.collection import LabelSet, load_label_sets

T = TypeVar("T")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("labels", metavar="LABELS", help="a labels.csv, a folder holding one, or DIR/<seq>/labels.csv")
    events = parser.add_mutually_exclusive_group()
    events.add_argument("--sequence", metavar="SEQ_DIR",
                        help="the raw DSEC sequence: its frame count and events (for the event rules)")
    events.add_argument("--converted", metavar="DIR",
                        help="a converted sequence folder (frames.csv, events.h5) or a root of them: frames and events")
    parser.add_argument("--config", metavar="FILE", help="YAML overlaying the thresholds of annotations/checks.yaml")
    parser.add_argument("--json", metavar="REPORT", help="also write findings, summary and config as JSON")


def main(args: argparse.Namespace) -> int:
    config = load_check_config(Path(args.config) if args.config else None)
    sets = load_label_sets(args.labels)
    sequences = converted = None
    if args.sequence:
        seq = Sequence(args.sequence)
        sequences = pair(sets, {seq.name: seq}, args.sequence)
    elif args.converted:
        converted = pair(sets, converted_folders(Path(args.converted)), args.converted)
    findings = check(sets, config, sequences, converted)
    print(format_findings(findings, sets))
    if not (args.sequence or args.converted):
        print("note: no --sequence or --converted: box-no-events and missed-cluster skipped, frame-outside "
              "checked only where the labels know the frame count")
    if args.json:
        report = {"findings": [asdict(f) for f in findings], "summary": summary(findings, sets),
                  "config": asdict(config)}
        write_bytes_atomic(args.json, (json.dumps(report, indent=2) + "\n").encode())
    return 1 if any(f.severity == "error" for f in findings) else 0


def converted_folders(path: Path) -> dict[str, Path]:
    """A converted sequence folder (holding frames.csv) or a root of them, keyed by sequence name."""
    if (path / "frames.csv").is_file():
        return {path.name: path}
    found = {p.parent.name: p.parent for p in sorted(path.glob("*/frames.csv"))}
    if not found:
        raise DsecmodError("no converted sequence found", path,
                           "give a folder written by `dsecmod convert` (OUT/<seq>/ with frames.csv) or its OUT")
    return found


def pair(sets: dict[str, LabelSet], sources: dict[str, T], where: str) -> dict[str, T]:
    """Sources keyed by the label set they belong to: by name, or the only source to the only set."""
    if len(sets) == 1 and len(sources) == 1:
        return {next(iter(sets)): next(iter(sources.values()))}
    matched = {name: sources[name] for name in sets if name in sources}
    if not matched:
        raise DsecmodError(f"none of the sequences {', '.join(sorted(sources))} has labels here "
                           f"({', '.join(sorted(sets))})", where, "give the sequences the labels belong to")
    return matched


class Summary(TypedDict):
    sequences: list[str]
    errors: int
    warnings: int
    by_code: dict[str, int]  # in the order of RULES, codes that fired only


def summary(findings: list[Finding], sets: dict[str, LabelSet]) -> Summary:
    by_code = Counter(f.code for f in findings)
    return Summary(sequences=sorted(sets), errors=sum(1 for f in findings if f.severity == "error"),
                   warnings=sum(1 for f in findings if f.severity == "warning"),
                   by_code={code: by_code[code] for code in RULES if by_code[code]})


def format_findings(findings: list[Finding], sets: dict[str, LabelSet]) -> str:
    """Findings grouped per sequence (code, severity, frame, track, message), then the count per code."""
    lines = []
    for name in sorted(sets):
        mine = [f for f in findings if f.sequence == name]
        lines.append(f"{name}: {_count(len(mine), 'finding')}")
        for f in mine:
            frame = "-" if f.frame is None else str(f.frame)
            track = "-" if f.track_id is None else str(f.track_id)
            lines.append(f"  {f.code:<18} {f.severity:<7} frame {frame:>5} track {track:>5}  {f.message}")
    s = summary(findings, sets)
    lines.append(f"summary: {_count(s['errors'], 'error')}, {_count(s['warnings'], 'warning')} in "
                 f"{_count(len(sets), 'sequence')}")
    lines += [f"  {code:<18} {RULES[code][0]:<7} {n}" for code, n in s["by_code"].items()]
    return "\n".join(lines)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"
