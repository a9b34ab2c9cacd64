"""Run `dsecmod demo OUT [--quick]` and print the sha256 of every file it made, one `HASH  PATH` line each.

Run it before and after a change that must not alter behaviour, then `diff` the two listings: equal lines are equal
bytes. Usage: python tools/demo_hashes.py OUT [--quick] > hashes.txt
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from dsecmod.protocol import file_sha256


def file_hashes(root: Path) -> list[tuple[str, str]]:
    """(sha256, path relative to root) of every file under root, sorted by path."""
    return [(file_sha256(p), p.relative_to(root).as_posix()) for p in sorted(root.rglob("*")) if p.is_file()]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path, help="a new folder for the demo's outputs")
    parser.add_argument("--quick", action="store_true", help="the demo's --quick (1 s sequences, 5 training steps)")
    args = parser.parse_args()
    command = [sys.executable, "-m", "dsecmod", "demo", str(args.out)] + (["--quick"] if args.quick else [])
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    for digest, path in file_hashes(args.out):
        print(f"{digest}  {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
