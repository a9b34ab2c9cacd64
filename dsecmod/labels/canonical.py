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
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml

from dsecmod.errors import DsecmodError
from dsecmod.files import read_yaml_mapping, write_bytes_atomic
from dsecmod.labels.taxonomy import load_taxonomy

FORMAT_VERSION = 1
COLUMNS = ("frame", "t_us", "track_id", "class", "x1", "y1", "x2", "y2", "moving")
LABEL_DTYPE = np.dtype(
    [("frame", np.int32), ("t_us", np.int64), ("track_id", np.int32), ("class", "U16"),
     ("x1", np.float32), ("y1", np.float32), ("x2", np.float32), ("y2", np.float32), ("moving", np.uint8)]
)
RECTIFIED_EVENT_FRAME = "rectified-event-640x480"
LABELS_META_FIX = "rewrite it with the keys of docs/label-format.md"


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
    return np.zeros(n, LABEL_DTYPE)


def sort_labels(table: np.ndarray) -> np.ndarray:
    return table[np.lexsort((table["track_id"], table["frame"]))]


def write_labels(folder: str | Path, table: np.ndarray, meta: LabelsMeta) -> Path:
    """Write `folder/labels.csv` and `folder/labels.yaml` atomically; returns the csv path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    table = sort_labels(table)
    out = io.StringIO()
    out.write(",".join(COLUMNS) + "\n")
    for r in table:
        out.write(
            f"{r['frame']},{r['t_us']},{r['track_id']},{r['class']},"
            f"{r['x1']:.2f},{r['y1']:.2f},{r['x2']:.2f},{r['y2']:.2f},{r['moving']}\n"
        )
    write_bytes_atomic(folder / "labels.csv", out.getvalue().encode())
    write_bytes_atomic(folder / "labels.yaml", yaml.safe_dump(asdict(meta), sort_keys=False).encode())
    return folder / "labels.csv"


def read_labels(path: str | Path) -> tuple[np.ndarray, LabelsMeta | None]:
    """Read labels.csv (or a folder holding it) and labels.yaml beside it if present."""
    path = Path(path)
    if path.is_dir():
        path = path / "labels.csv"
    if not path.is_file():
        raise DsecmodError("labels file not found", path, "give a labels.csv or a folder holding one")
    meta = _read_meta(path.with_name("labels.yaml"))
    taxonomy = load_taxonomy(meta.taxonomy if meta else "dsec-mod")
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != COLUMNS:
            raise DsecmodError(f"header is {header}, expected {','.join(COLUMNS)}", path,
                               "write the canonical header (see docs/label-format.md)")
        rows = list(reader)
    table = empty_labels(len(rows))
    for i, row in enumerate(rows):
        line = i + 2
        if len(row) != len(COLUMNS):
            raise DsecmodError(f"line {line} has {len(row)} fields, expected {len(COLUMNS)}", path, "fix that line")
        try:
            frame, t_us, track = int(row[0]), int(row[1]), int(row[2])
            x1, y1, x2, y2 = (float(v) for v in row[4:8])
            moving = int(row[8])
        except ValueError:
            raise DsecmodError(f"line {line} has a non-numeric value: {','.join(row)}", path, "fix that line") from None
        if row[3] not in taxonomy.classes:
            raise DsecmodError(f"line {line}: class '{row[3]}' is not in taxonomy {taxonomy.name}", path,
                               f"use one of {', '.join(taxonomy.classes)}")
        if not (x2 > x1 and y2 > y1) or moving not in (0, 1) or frame < 0:
            raise DsecmodError(f"line {line}: need frame >= 0, x2 > x1, y2 > y1 and moving 0/1", path, "fix that line")
        table[i] = (frame, t_us, track, row[3], x1, y1, x2, y2, moving)
    return table, meta


def read_labels_or_empty(folder: str | Path) -> tuple[np.ndarray, LabelsMeta | None]:
    """The labels in `folder` (e.g. those a converted sequence carried over), or an empty table and no metadata
    where it holds no labels.csv."""
    if not (Path(folder) / "labels.csv").is_file():
        return empty_labels(), None
    return read_labels(folder)


def _read_meta(path: Path) -> LabelsMeta | None:
    if not path.is_file():
        return None
    data = read_yaml_mapping(path, "labels metadata", LABELS_META_FIX)
    try:
        return LabelsMeta(**data)
    except TypeError as exc:
        raise DsecmodError(f"labels metadata is malformed ({str(exc).splitlines()[0]})", path,
                           LABELS_META_FIX) from None
