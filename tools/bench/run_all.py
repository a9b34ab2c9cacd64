"""Every benchmark of tools/bench in one run, and one table: what each compares (ours vs its baseline), both
times (or sizes), the ratio ours / baseline and the target docs/benchmarks.md states, met or not.

Each bench's `main(argv)` prints what it always printed (into the log, or here with --verbose) and returns its
`timing.Row`s. With --repeats N every bench runs N times in turn and the table holds the medians (and the range
of the ratio). --quick gives each bench small sizes (minutes instead of an hour; ratios of small runs, not the
documented figures).

    python tools/bench/run_all.py [--quick] [--only windows,convert] [--repeats 1] [--verbose] [--log FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benches import `timing` as a sibling

from timing import Row, table  # noqa: E402

# name -> (full-size argv, quick argv); the full sizes are each bench's own defaults
BENCHES: dict[str, tuple[list[str], list[str]]] = {
    "windows": ([], ["--events", "6e6", "--windows", "40"]),
    "convert": ([], ["--seconds", "1"]),
    "histogram": ([], ["--events", "2e6", "--repeats", "2"]),
    "rectify": ([], ["--events", "2e6", "--repeats", "2"]),
    "png": ([], []),
    "synth": ([], ["--seconds", "0.5"]),
    "startup": ([], ["--repeats", "1"]),
    "codecs": ([], ["--seconds", "1", "--frames", "10"]),
    "shards": ([], ["--seconds", "1"]),
    "loader": ([], ["--seconds", "2", "--epochs", "1"]),
    "review": ([], ["--frames", "100"]),
    "eval": ([], ["--frames", "4000", "--boxes", "12000", "--detections", "40000", "--subset", "2000"]),
    "model": ([], ["--repeats", "1"]),
}


def median_rows(runs: list[list[Row]]) -> list[tuple[Row, str]]:
    """Row by row over the runs: medians of baseline and ours, and the ratio's range over the runs."""
    merged = []
    for same in zip(*runs):
        first = same[0]
        row = Row(
            first.bench,
            first.what,
            statistics.median(r.baseline for r in same),
            statistics.median(r.ours for r in same),
            first.max_ratio,
            first.max_ours,
            first.unit,
        )
        ratios = [r.ratio for r in same]
        merged.append((row, f"{min(ratios):.3g}-{max(ratios):.3g}x" if len(same) > 1 else ""))
    return merged


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="small sizes: a few minutes in all")
    parser.add_argument("--only", default="", help=f"comma-separated names out of {','.join(BENCHES)}")
    parser.add_argument("--repeats", type=int, default=1, help="runs of each bench, in turn; medians reported")
    parser.add_argument("--verbose", action="store_true", help="show each bench's own output")
    parser.add_argument("--log", type=Path, help="write each bench's own output here")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.only.split(",") if n.strip()] or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        parser.error(f"unknown benchmark {unknown}; known: {', '.join(BENCHES)}")
    runs: dict[str, list[list[Row]]] = {n: [] for n in names}
    log = io.StringIO()
    failed: list[str] = []
    for repeat in range(args.repeats):
        for name in names:  # in turn, so a busy spell of the machine hits every bench alike
            module = importlib.import_module(f"bench_{name}")
            bench_argv = BENCHES[name][1 if args.quick else 0]
            started = time.perf_counter()
            out = sys.stdout if args.verbose else io.StringIO()
            print(f"== {name} {' '.join(bench_argv)} (run {repeat + 1}/{args.repeats})", file=sys.stderr, flush=True)
            try:
                with contextlib.redirect_stdout(out):
                    rows = module.main(bench_argv)
            except Exception as exc:  # one broken bench does not lose the others' rows
                failed.append(f"{name}: {type(exc).__name__}: {exc}")
                print(f"   failed: {failed[-1]}", file=sys.stderr, flush=True)
                continue
            if not args.verbose:
                log.write(f"== bench_{name}.py {' '.join(bench_argv)}\n{out.getvalue()}\n")
            runs[name].append(rows)
            print(f"   {time.perf_counter() - started:.0f} s", file=sys.stderr, flush=True)
    if args.log:
        args.log.write_text(log.getvalue())
    merged = [m for name in names if runs[name] for m in median_rows(runs[name])]
    text = table([row for row, _ in merged])
    if args.repeats > 1:  # one more column: the ratio's range over the runs
        lines = text.splitlines()
        lines[0] += f" ratio over {args.repeats} runs |"
        lines[1] += "---|"
        lines[2:] = [line + f" {spread} |" for line, (_, spread) in zip(lines[2:], merged)]
        text = "\n".join(lines)
    print(text)
    for line in failed:
        print(f"FAILED TO RUN: {line}")
    return 1 if failed or any(row.verdict == "FAIL" for row, _ in merged) else 0


if __name__ == "__main__":
    sys.exit(main())
