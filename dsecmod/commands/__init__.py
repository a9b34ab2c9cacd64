"""The `dsecmod` command: one module per subcommand in this package, and the dispatcher.

A command module holds `SUMMARY` (its line in `dsecmod --help`), `DESCRIPTION` (its `--help`, with an example),
`configure(parser)` (its arguments) and `main(args) -> int`; it is the only place that reads argv, prints summaries
and maps errors to exit codes. It imports only the standard library and cheap modules at its top, so building the
whole parser (`dsecmod --help`, `--version`, `COMMAND --help`) imports no numpy, numba, torch, h5py, OpenCV or rerun;
`main` imports the library it drives. No library module imports this package.

User errors (`DsecmodError`) are printed as one line naming the file and the fix, with exit status 1; anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from types import ModuleType

from dsecmod import __version__
from dsecmod.errors import DsecmodError

# command name -> module in this package, in the order `dsecmod --help` lists them
COMMANDS = {
    "download": "download",
    "mirror": "mirror",
    "synth": "synth",
    "info": "info",
    "align": "align",
    "convert": "convert",
    "labels": "labels",
    "eval": "evaluate",
    "export": "export",
    "review": "review",
    "preview": "preview",
    "baseline": "baseline",
    "demo": "demo",
}

DESCRIPTION = """\
dsecmod builds DSEC-MOD moving-object detection data from raw DSEC sequences.

typical session:
  dsecmod download zurich_city_13_a --out dsec                          # a DSEC sequence, resumable
  dsecmod synth data --name synth_day --seconds 10 --illumination day   # a synthetic DSEC sequence
  dsecmod info data/synth_day                                           # what is in a sequence
  dsecmod convert data/synth_day --out converted                        # aligned RGB + event windows
  dsecmod demo demo                                                     # the whole path on synthetic data
"""


def command_module(name: str) -> ModuleType:
    """The module of command `name`."""
    return importlib.import_module(f"{__name__}.{COMMANDS[name]}")


def build_parser() -> argparse.ArgumentParser:
    """The whole `dsecmod` parser: `--version` and one subcommand per entry of COMMANDS, each configured by its module
    (so building it imports no heavy library)."""
    parser = argparse.ArgumentParser(
        prog="dsecmod", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"dsecmod {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = command_module(name)
        module.configure(
            sub.add_parser(
                name,
                help=module.SUMMARY,
                description=module.DESCRIPTION,
                formatter_class=argparse.RawDescriptionHelpFormatter,
            )
        )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run `dsecmod` on `argv` (sys.argv[1:] by default) and return its exit status: the command's own, 2 (with the
    help) when no command is given, 1 for a user error (DsecmodError, printed as one line), 0 when the output pipe
    closes early, 130 on Ctrl-C."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        result: int = command_module(args.command).main(args)
        return result
    except DsecmodError as exc:
        print(f"dsecmod {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"dsecmod {args.command}: interrupted; no finished output was left half-written", file=sys.stderr)
        return 130
