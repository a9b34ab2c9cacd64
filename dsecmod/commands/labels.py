"""`dsecmod labels import | export | check | stats` (placeholder until the label-format registry lands)."""

from __future__ import annotations

import argparse

SUMMARY = "import, export, check and count labels"
DESCRIPTION = """\
Moving-object labels in the canonical format (docs/label-format.md): import them from the DSEC-MOD
release, DSEC-Detection, COCO, CVAT or MOT, export them back, check them by rules (events included)
and count them per split, sequence and class.

example: dsecmod labels import --from renet-pkl DSEC-GT.pkl --out labels && dsecmod labels stats labels"""


def configure(parser: argparse.ArgumentParser) -> None:
    from dsecmod.labels.cli import configure as configure_labels

    configure_labels(parser)


def main(args: argparse.Namespace) -> int:
    from dsecmod.labels.cli import main as labels_main

    return int(labels_main(args))
