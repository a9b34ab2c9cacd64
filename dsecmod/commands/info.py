"""`dsecmod info`: what is in a DSEC sequence and what is wrong with it, read without decoding its events."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, replace

SUMMARY = "summarise a DSEC sequence without reading its events"
DESCRIPTION = """\
Print duration, event count and rate, frames, exposure min/median/max and every problem found
(missing files, count mismatches, a damaged ms_to_idx), in well under 2 s on any size of file.
Exit status 1 when problems were found.

example: dsecmod info data/interlaken_00_c"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod info`: the sequence folder, `--json` and `--full` (a scan of every event)."""
    parser.add_argument("sequence", help="a DSEC sequence folder (unzipped layout or per-sequence downloads)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--full",
        action="store_true",
        help="also scan every event (monotonic t, ms_to_idx, coordinates): slow on big files",
    )


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod info`: print what is in the sequence (as text or JSON) with every problem found; exit status 1 when
    there is a problem, else 0."""
    from dsecmod.dsec.info import format_summary, full_scan
    from dsecmod.dsec.sequence import Sequence

    sequence = Sequence(args.sequence)
    summary = sequence.summary()
    if args.full:
        with sequence.events() as stream:
            summary = replace(summary, problems=summary.problems + tuple(full_scan(stream)))
    if args.json:
        data = asdict(summary)
        data.update(path=str(summary.path), duration_s=summary.duration_s, event_rate_mev_s=summary.event_rate_mev_s)
        print(json.dumps(data, indent=2))
    else:
        print(format_summary(summary))
    return 1 if summary.problems else 0
