"""What the label-format modules share: class ids, frame counts, finite boxes, one file per sequence written (never
over a file unless asked), the missing-timestamps warning. Sequence names are checked by
`dsecmod.labels.canonical.safe_sequence_name`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import output_folder, write_bytes_atomic
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.taxonomy import Taxonomy


def class_ids(table: np.ndarray, label_set: LabelSet, tax: Taxonomy, path: Path) -> np.ndarray:
    """Each row's class index in the taxonomy; a class outside it is an error naming the set's own taxonomy."""
    names, inverse = np.unique(table["class"], return_inverse=True)
    unknown = [str(n) for n in names if n not in tax.classes]
    if unknown:
        raise DsecmodError(
            f"sequence {label_set.sequence} has classes {', '.join(unknown)}, not in taxonomy {tax.name}",
            path,
            f"use only classes of taxonomy {tax.name} in its labels.csv, or name the taxonomy its classes belong to in "
            "its labels.yaml",
        )
    return np.array([tax.class_id(str(n)) for n in names], np.int64)[inverse]


def finite_boxes(table: np.ndarray) -> np.ndarray:
    """Whether each box's corners are finite in float32."""
    x1, y1, x2, y2 = (np.isfinite(table[k]) for k in ("x1", "y1", "x2", "y2"))
    finite: np.ndarray = x1 & y1 & x2 & y2
    return finite


def stamp_times(table: np.ndarray, stamps: np.ndarray, path: Path, first_frame: int = 0) -> None:
    """t_us = the timestamp of each box's frame; `first_frame` is the format's own numbering of frame 0."""
    if len(table) and table["frame"].max() >= len(stamps):
        raise DsecmodError(
            f"frame {table['frame'].max() + first_frame} is beyond the {len(stamps)} timestamps given",
            path,
            "give that sequence's timestamps (frames.csv t_us)",
        )
    table["t_us"] = stamps[table["frame"]]


def output_targets(sets: dict[str, LabelSet], out: Path, suffix: str, holds: str) -> dict[str, Path]:
    """Sequence name -> the file to write: `out` itself when it ends in `suffix` (one sequence), else
    `out/<seq><suffix>`; `holds` names what one file holds, for the error."""
    if out.suffix == suffix:
        if len(sets) != 1:
            raise DsecmodError(
                f"a {holds}, here are {len(sets)}", out, f"give a folder: each sequence becomes <folder>/<seq>{suffix}"
            )
        folder, targets = out.parent, {name: out for name in sets}
    else:
        folder, targets = out, {name: out / f"{name}{suffix}" for name in sets}
    output_folder(folder)
    return targets


@dataclass(frozen=True)
class Written:
    """What a format's `write` wrote: the boxes the output holds (boxes the format cannot hold are left out and
    said in a warning) and the warnings."""

    boxes: int
    warnings: list[str]


def refuse_existing(paths: list[Path], overwrite: bool) -> None:
    """Unless `overwrite`, an output file already there is one DsecmodError: an export never replaces a file
    it was not asked to (checked before any file is written)."""
    existing = [p for p in paths if p.exists()]
    if existing and not overwrite:
        more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
        raise DsecmodError(
            f"the output is already there{more}", existing[0], "pass --overwrite to replace it, or choose another --out"
        )


def write_each(
    sets: dict[str, LabelSet],
    out: Path,
    suffix: str,
    holds: str,
    encode: Callable[[LabelSet, Path], bytes],
    overwrite: bool = False,
    before: Callable[[], None] | None = None,
) -> int:
    """Every set encoded into its `output_targets` file, atomically; files there already need `overwrite`
    (checked before anything is written; then `before()` runs, e.g. a file the sets' files need beside them).
    Returns the boxes written (every box of every set: these formats hold them all)."""
    targets = output_targets(sets, out, suffix, holds)
    refuse_existing(list(targets.values()), overwrite)
    if before is not None:
        before()
    for name, label_set in sets.items():
        write_bytes_atomic(targets[name], encode(label_set, targets[name]))
    return sum(len(s.table) for s in sets.values())


def unstamped_warnings(format_name: str, names: list[str]) -> list[str]:
    """The warning of an import whose sequences `names` got no timestamps (none when every one did)."""
    if not names:
        return []
    return [
        f"{format_name} holds no timestamps: t_us = 0 for {', '.join(names)} "
        "(pass timestamps, e.g. frames.csv t_us of the converted sequence)"
    ]
