"""Label sets of many sequences: what every `labels` command reads and writes.

LABELS (here and in every command) is a labels.csv, a folder holding one, or a folder of sequence folders
`DIR/<seq>/labels.csv` as `dsecmod labels import --out DIR` writes them. While an import writes DIR it holds
`DIR/.dsecmod-import` (what is being imported); a folder that still holds it was left by a killed import and is
refused until the same import is run again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import crash_point, output_folder, output_lock, write_bytes_atomic
from dsecmod.labels.canonical import LabelsMeta, RowProblem, read_labels_lenient, safe_sequence_name, write_labels
from dsecmod.protocol import LABEL_FILES, LABELS_CSV

IMPORT_MARKER = ".dsecmod-import"
SPLIT_FILE = "split.yaml"  # beside DIR/<seq>/ when the source named its train/test lists (renet-pkl)


@dataclass(frozen=True)
class LabelSet:
    """One sequence's boxes (LABEL_DTYPE table) with its metadata; the sequence's frame count, where known, is
    `meta.n_frames` (labels.yaml's), its one home."""

    sequence: str
    table: np.ndarray
    meta: LabelsMeta
    problems: tuple[RowProblem, ...] = ()  # rows a lenient read left out (`labels check` reports them)


def require_labels_of(label_set: LabelSet, sequence: str, where: str | Path) -> None:
    """Labels meet only the sequence they are of: `sequence` must be the set's name (its folder's) or the one its
    labels.yaml declares, else one DsecmodError (another sequence's labels of the same length would give results
    from the wrong events or timestamps without a word)."""
    if sequence not in (label_set.sequence, label_set.meta.sequence):
        raise DsecmodError(
            f"these labels are of sequence {label_set.meta.sequence}, not of {sequence}",
            where,
            f"give the sequence the labels belong to (or labels whose labels.yaml names {sequence})",
        )


@dataclass
class ImportResult:
    """What an importer produced, and what the source held that the canonical format cannot (never silent)."""

    sets: dict[str, LabelSet]
    warnings: list[str] = field(default_factory=list)
    splits: dict[str, list[str]] = field(default_factory=dict)  # e.g. {"train": [...], "test": [...]}


def load_label_sets(path: str | Path, lenient: bool = False) -> dict[str, LabelSet]:
    """Every sequence's labels under `path` (see the module docstring), keyed by sequence name (a folder's name
    must be a safe one). `lenient` (for `labels check`) keeps bad rows as the sets' `problems` instead of refusing
    them (`read_labels_lenient`)."""
    path = Path(path)
    if (path / IMPORT_MARKER).is_file():
        raise DsecmodError(
            "an interrupted `dsecmod labels import` left this folder incomplete",
            path / IMPORT_MARKER,
            "run the same import again (it finishes the folder), or import into a new folder",
        )
    if path.is_file() or (path / LABELS_CSV).is_file():
        csv_path = path if path.is_file() else path / LABELS_CSV
        table, meta, problems = read_labels_lenient(csv_path, strict=not lenient)
        name = meta.sequence if meta else safe_sequence_name(csv_path.parent.name, "the folder name", csv_path)
        return {name: LabelSet(name, table, meta or LabelsMeta(sequence=name, source=str(path)), tuple(problems))}
    if path.is_dir():
        sets = {}
        for csv_path in sorted(path.glob(f"*/{LABELS_CSV}")):
            name = safe_sequence_name(csv_path.parent.name, "the folder name", csv_path)
            table, meta, problems = read_labels_lenient(csv_path, strict=not lenient)
            sets[name] = LabelSet(name, table, meta or LabelsMeta(sequence=name, source=str(csv_path)), tuple(problems))
        if sets:
            return sets
    raise DsecmodError("no labels found", path, "give a labels.csv, a folder holding one, or DIR/<seq>/labels.csv")


def write_import(out: str | Path, result: ImportResult, stamp: str, overwrite: bool = False) -> list[Path]:
    """An import's sets as `out/<seq>/labels.csv` + labels.yaml (and `out/split.yaml` where it has splits); returns
    the csv paths. A file it would replace is refused unless `overwrite`, or unless `out/.dsecmod-import` holds
    `stamp` (what is imported: the same import was killed, and its files are its own). The marker is written first
    and removed last, so a killed import is recognised and rerun into the same bytes. The folder is locked
    (`files.output_lock`) while it writes."""
    import yaml

    out = output_folder(out, "--out folder")
    marker = out / IMPORT_MARKER
    targets = [
        out / safe_sequence_name(name, "sequence", out) / f for name in sorted(result.sets) for f in LABEL_FILES
    ] + ([out / SPLIT_FILE] if result.splits else [])

    def refuse_foreign() -> None:
        existing = [p for p in targets if p.exists()]
        if existing and not overwrite and not (marker.is_file() and marker.read_text(errors="replace") == stamp):
            more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
            raise DsecmodError(
                f"the import would replace {existing[0].name}{more}, which it did not write",
                existing[0],
                "pass --overwrite to replace them, or import into another --out",
            )

    refuse_foreign()  # before the lock: a refused import leaves nothing in --out, not even the lock file
    with output_lock(out):  # a second import into the same --out fails at once, naming this one's pid
        refuse_foreign()  # again under the lock: another import may have written meanwhile
        write_bytes_atomic(marker, stamp.encode())
        paths = write_label_sets(out, result.sets)
        if result.splits:
            write_bytes_atomic(out / SPLIT_FILE, yaml.safe_dump(result.splits, sort_keys=False).encode())
        marker.unlink()
    return paths


def write_label_sets(out: str | Path, sets: dict[str, LabelSet]) -> list[Path]:
    """Write `out/<seq>/labels.csv` + labels.yaml per sequence (atomic per file; crash point `labels.import` after
    each sequence); returns the csv paths."""
    out = Path(out)
    paths = []
    for name, s in sorted(sets.items()):
        paths.append(write_labels(out / safe_sequence_name(name, "sequence", out), s.table, s.meta))
        crash_point("labels.import")
    return paths
