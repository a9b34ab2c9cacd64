"""The canonical label format: `labels.csv` (one box per row) with `labels.yaml` beside it (metadata).

labels.csv header `frame,t_us,track_id,class,x1,y1,x2,y2,moving`: frame is the 0-based index into
images/timestamps.txt, t_us that frame's timestamp, boxes are corners in pixels of the frame named by
labels.yaml's `frame_space` (by default the rectified left event frame, 640x480), class a taxonomy name, moving 0/1.
Rows are sorted by frame, then track_id. The table is a numpy structured array, so 50 k boxes stay fast.
See docs/label-format.md.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import yaml

from dsecmod.errors import DsecmodError
from dsecmod.files import output_folder, read_input_bytes, read_yaml_mapping, write_bytes_atomic
from dsecmod.geometry.targets import RECTIFIED_EVENT_FRAME
from dsecmod.labels.taxonomy import Taxonomy, load_taxonomy, taxonomy_names
from dsecmod.protocol import LABELS_CSV, LABELS_YAML

FORMAT_VERSION = 1
COLUMNS = ("frame", "t_us", "track_id", "class", "x1", "y1", "x2", "y2", "moving")
LABEL_DTYPE = np.dtype(
    [
        ("frame", np.int32),
        ("t_us", np.int64),
        ("track_id", np.int32),
        ("class", "U16"),
        ("x1", np.float32),
        ("y1", np.float32),
        ("x2", np.float32),
        ("y2", np.float32),
        ("moving", np.uint8),
    ]
)
LABELS_META_FIX = "rewrite it with the keys of docs/label-format.md"
INT32_MAX = 2**31 - 1
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")
NAME_FIX = "rename it to letters, digits, '.', '_' and '-' (starting with a letter or digit), or pass --sequence"


@dataclass(frozen=True)
class LabelsMeta:
    """labels.yaml: what the boxes mean and where they came from."""

    sequence: str
    source: str
    taxonomy: str = "dsec-mod"
    frame_space: str = RECTIFIED_EVENT_FRAME
    image_width: int = 640
    image_height: int = 480
    n_frames: int | None = None  # frames of the sequence where known (boxes may leave frames empty)
    format_version: int = FORMAT_VERSION


def empty_labels(n: int = 0) -> np.ndarray:
    """A labels table of `n` zeroed rows (LABEL_DTYPE)."""
    return np.zeros(n, LABEL_DTYPE)


def sort_labels(table: np.ndarray) -> np.ndarray:
    """`table` in the canonical order: by frame, then track_id."""
    return table[np.lexsort((table["track_id"], table["frame"]))]


def write_labels(folder: str | Path, table: np.ndarray, meta: LabelsMeta) -> Path:
    """Write `folder/labels.csv` and `folder/labels.yaml` atomically; returns the csv path."""
    folder = output_folder(folder, "sequence folder")
    table = sort_labels(table)
    out = io.StringIO()
    out.write(",".join(COLUMNS) + "\n")
    for r in table:
        out.write(
            f"{r['frame']},{r['t_us']},{r['track_id']},{r['class']},"
            f"{r['x1']:.2f},{r['y1']:.2f},{r['x2']:.2f},{r['y2']:.2f},{r['moving']}\n"
        )
    write_bytes_atomic(folder / LABELS_CSV, out.getvalue().encode())
    write_bytes_atomic(folder / LABELS_YAML, yaml.safe_dump(asdict(meta), sort_keys=False).encode())
    return folder / LABELS_CSV


@dataclass(frozen=True)
class RowProblem:
    """A labels.csv row that cannot be read (its line number, 1 = the header, and what is wrong)."""

    line: int
    message: str


def read_labels(path: str | Path) -> tuple[np.ndarray, LabelsMeta | None]:
    """Read labels.csv (or a folder holding it) and labels.yaml beside it if present; the first bad row is a
    DsecmodError naming its line."""
    table, meta, _ = read_labels_lenient(path, strict=True)
    return table, meta


def read_labels_lenient(
    path: str | Path, strict: bool = False
) -> tuple[np.ndarray, LabelsMeta | None, list[RowProblem]]:
    """labels.csv and labels.yaml as `read_labels` reads them, but (unless `strict`) every bad row is kept for the
    checker instead of refused: rows that cannot be parsed (field count, numbers, integer ranges, moving flag,
    negative frame) are left out and returned as `RowProblem`s; rows with a class outside the taxonomy or a box that
    is not finite or not x2 > x1, y2 > y1 stay in the table, for the rules that report them. A wrong header, a file
    that is not UTF-8 text or a bad labels.yaml stays one error."""
    path = Path(path)
    if path.is_dir():
        path = path / LABELS_CSV
    if not path.is_file():
        raise DsecmodError("labels file not found", path, "give a labels.csv or a folder holding one")
    meta = _read_meta(path.with_name(LABELS_YAML))
    taxonomy = load_taxonomy(meta.taxonomy if meta else "dsec-mod")
    data = read_input_bytes(path, "give a labels.csv or a folder holding one")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise DsecmodError(
            f"line {line} is not UTF-8 text (byte {exc.start})",
            path,
            "write labels.csv as UTF-8 text (see docs/label-format.md)",
        ) from None
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None or tuple(h.strip() for h in header) != COLUMNS:
        raise DsecmodError(
            f"header is {header}, expected {','.join(COLUMNS)}",
            path,
            "write the canonical header (see docs/label-format.md)",
        )
    records: list[tuple[object, ...]] = []
    problems: list[RowProblem] = []
    for i, row in enumerate(reader):
        record, problem, kept = _parse_row(row, taxonomy)
        if problem is not None and (strict or not kept):
            if strict:
                raise DsecmodError(
                    f"line {i + 2}: {problem}",
                    path,
                    f"fix that line (classes of taxonomy {taxonomy.name}: {', '.join(taxonomy.classes)})",
                )
            problems.append(RowProblem(i + 2, problem))
        if record is not None:
            records.append(record)
    table = empty_labels(len(records))
    for i, record in enumerate(records):
        table[i] = record
    return table, meta, problems


_INT_RANGES = (("frame", 0, INT32_MAX), ("t_us", -(2**63), 2**63 - 1), ("track_id", -(2**31), INT32_MAX))


def _parse_row(row: list[str], taxonomy: Taxonomy) -> tuple[tuple[object, ...] | None, str | None, bool]:
    """(the row's record or None, what is wrong with it or None, whether the record is kept despite that)."""
    if len(row) != len(COLUMNS):
        return None, f"has {len(row)} fields, expected {len(COLUMNS)}", False
    try:
        ints = [int(v) for v in row[:3]]
        x1, y1, x2, y2 = (float(v) for v in row[4:8])
        moving = int(row[8])
    except ValueError:
        return None, f"has a non-numeric value: {','.join(row):.120}", False
    for (name, low, high), value in zip(_INT_RANGES, ints):
        if not low <= value <= high:
            return None, f"{name} {value} is outside {low}..{high}", False
    if moving not in (0, 1):
        return None, f"moving is {moving}, not 0/1", False
    record = (*ints, row[3], x1, y1, x2, y2, moving)
    if row[3] not in taxonomy.classes:
        return record, f"class '{row[3]:.40}' is not in taxonomy {taxonomy.name}", True
    corners = np.array([x1, y1, x2, y2], np.float32)
    if not (np.isfinite(corners).all() and corners[2] > corners[0] and corners[3] > corners[1]):
        return record, "need finite corners (within float32) with x2 > x1 and y2 > y1", True
    return record, None, True


def read_labels_or_empty(folder: str | Path) -> tuple[np.ndarray, LabelsMeta | None]:
    """The labels in `folder` (e.g. those a converted sequence carried over), or an empty table and no metadata
    where it holds no labels.csv."""
    if not (Path(folder) / LABELS_CSV).is_file():
        return empty_labels(), None
    return read_labels(folder)


def _read_meta(path: Path) -> LabelsMeta | None:
    """labels.yaml, each key checked for its type and range: a wrong one is one DsecmodError naming it."""
    if not path.is_file():
        return None
    data = read_yaml_mapping(path, "labels metadata", LABELS_META_FIX)
    known = {f.name: f for f in fields(LabelsMeta)}
    unknown = sorted(str(k) for k in data if k not in known)
    missing = [k for k in ("sequence", "source") if k not in data]
    if unknown or missing:
        what = f"unknown keys {', '.join(unknown)}" if unknown else f"missing keys {', '.join(missing)}"
        raise DsecmodError(f"labels metadata has {what}", path, LABELS_META_FIX)
    for key, value in data.items():
        _meta_value(key, value, path)
    meta = LabelsMeta(**data)
    safe_sequence_name(meta.sequence, "labels.yaml's sequence", path, LABELS_META_FIX)
    if meta.taxonomy not in taxonomy_names():
        raise DsecmodError(
            f"labels metadata names the unknown taxonomy '{meta.taxonomy:.40}'",
            path,
            f"use one of {', '.join(taxonomy_names())}",
        )
    return meta


def _meta_value(key: str, value: object, path: Path) -> None:
    """One labels.yaml value: text for the names, a count in int32 for the sizes (n_frames may be null)."""
    if key in ("sequence", "source", "taxonomy", "frame_space"):
        if not isinstance(value, str):
            raise DsecmodError(f"labels metadata '{key}' is {value!r:.40}, expected text", path, LABELS_META_FIX)
        return
    if value is None and key == "n_frames":
        return
    low = 1 if key in ("image_width", "image_height", "format_version") else 0
    high = FORMAT_VERSION if key == "format_version" else INT32_MAX
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise DsecmodError(
            f"labels metadata '{key}' is {value!r:.40}, expected an integer {low}..{high}", path, LABELS_META_FIX
        )


def safe_sequence_name(name: object, what: str, src: str | Path, fix: str = NAME_FIX) -> str:
    """`name` if it is a safe sequence name (`SAFE_NAME`, no '..'), else a DsecmodError naming `src` and the name.
    Every sequence name read from an input (a pickle key, a JSON/XML field, a file or folder name, labels.yaml)
    passes here before it names a folder DIR/<seq>/ or a file <seq>.txt, so no input can write outside the output."""
    if not isinstance(name, str) or not SAFE_NAME.fullmatch(name) or ".." in name:
        raise DsecmodError(
            f"{what} {str(name)!r:.60} cannot name a sequence folder (letters, digits, '.', '_', '-', "
            "at most 128, no '..')",
            src,
            fix,
        )
    return name
