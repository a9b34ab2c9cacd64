"""Start-up of the command line: `dsecmod --version`, `--help` and every `COMMAND --help`, against the bare
interpreter (`python -c pass`) timed the same way in the same process. Target: every one within 0.3 s.

    python tools/bench/bench_startup.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import subprocess
import sys

from timing import Row, best

from dsecmod.commands import COMMANDS, build_parser

TARGET_S = 0.3


def run(*args: str) -> None:
    subprocess.run([sys.executable, *args], check=True, capture_output=True)


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    build_parser()  # every command module imports (and fills the bytecode cache) before anything is timed
    bare, _ = best(lambda: run("-c", "pass"), args.repeats)
    print(f"{'python -c pass (baseline)':34} {bare:6.3f} s")
    worst = 0.0
    for argv in (["--version"], ["--help"], *([name, "--help"] for name in COMMANDS)):
        seconds, _ = best(lambda argv=argv: run("-m", "dsecmod", *argv), args.repeats)
        worst = max(worst, seconds)
        print(f"{'dsecmod ' + ' '.join(argv):34} {seconds:6.3f} s  {seconds / bare:4.1f}x the bare interpreter")
    print(f"slowest: {worst:.3f} s (target <= {TARGET_S} s): {'met' if worst <= TARGET_S else 'NOT met'}")
    return [Row("startup", "slowest dsecmod command's start vs python -c pass", bare, worst, max_ours=TARGET_S)]


if __name__ == "__main__":
    main()
