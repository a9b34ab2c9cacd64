"""What a detector hands to the evaluation: per-frame detections or K-frame tubelets, as numpy structured arrays,
with their readers and writers (see docs/evaluation.md for the formats).

- detections: `DETECTION_DTYPE` (sequence, frame, x1, y1, x2, y2, score, class), CSV header
  `sequence,frame,x1,y1,x2,y2,score,class`; frame 0-based as in labels.csv, class a taxonomy name.
- tubelets: `tubelet_dtype(k)` (sequence, start_frame, boxes (k, 4), score, class): one box per frame
  start_frame .. start_frame + k - 1, CSV header `sequence,start_frame,score,class,x1_0,y1_0,x2_0,y2_0,x1_1,...`.
- MOC / RENet inference folders: `DIR/<video>/<start frame, 1-based>.pkl`, each a dict {label (1-based): (N, 4K+1)
  array of K boxes then the score}; read through the release reader's restricted unpickler.

Boxes are pixels of the frame the labels live in (x2 >= x1, y2 >= y1, inclusive pixels as ACT counts them).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import write_bytes_atomic
from dsecmod.geometry.corners import CORNERS, table_corners
from dsecmod.labels.formats.renet_pkl import restricted_load

NAME_CHARS = 32  # longest sequence name a table holds
DETECTION_COLUMNS = ("sequence", "frame", "x1", "y1", "x2", "y2", "score", "class")
DETECTION_DTYPE = np.dtype(
    [
        ("sequence", f"U{NAME_CHARS}"),
        ("frame", np.int32),
        ("x1", np.float32),
        ("y1", np.float32),
        ("x2", np.float32),
        ("y2", np.float32),
        ("score", np.float64),
        ("class", "U16"),
    ]
)
TUBELET_HEAD = ("sequence", "start_frame", "score", "class")
AGNOSTIC_CLASS = "Moving"  # the one class of class-agnostic evaluation (the release's label)
PREDICTIONS_FIX = "write predictions as docs/evaluation.md describes (write_detections_csv / write_tubelets_csv)"
PICKLE_FIX = "give a MOC/RENet inference folder: DIR/<video>/<start frame>.pkl, each {label: (N, 4K+1) array}"


def tubelet_dtype(k: int) -> np.dtype:
    """The tubelet table of K-frame tubelets: boxes[i, j] is the box on frame start_frame[i] + j."""
    return np.dtype(
        [
            ("sequence", f"U{NAME_CHARS}"),
            ("start_frame", np.int32),
            ("boxes", np.float32, (k, 4)),
            ("score", np.float64),
            ("class", "U16"),
        ]
    )


def empty_detections(n: int = 0) -> np.ndarray:
    """A per-frame detections table of `n` zeroed rows (DETECTION_DTYPE)."""
    return np.zeros(n, DETECTION_DTYPE)


def empty_tubelets(k: int, n: int = 0) -> np.ndarray:
    """A tubelets table of `n` zeroed rows of `k` boxes each (`tubelet_dtype(k)`)."""
    return np.zeros(n, tubelet_dtype(k))


def is_tubelets(table: np.ndarray) -> bool:
    """Whether `table` holds tubelets (it has a `boxes` field) rather than per-frame detections."""
    return table.dtype.names is not None and "boxes" in table.dtype.names


def tubelet_length(table: np.ndarray) -> int:
    """K of a tubelet table."""
    return int(table.dtype["boxes"].shape[0])


def prediction_boxes(table: np.ndarray) -> np.ndarray:
    """(n, K, 4) float64 boxes of a tubelet table, (n, 1, 4) of a detection table."""
    if is_tubelets(table):
        return np.asarray(table["boxes"], np.float64)
    return table_corners(table)[:, None, :]


def check_predictions(table: np.ndarray, path: str | Path | None = None) -> None:
    """A DsecmodError unless `table` is a detection or tubelet table with finite, ordered boxes and scores."""
    if table.dtype != DETECTION_DTYPE and not (
        is_tubelets(table) and table.dtype == tubelet_dtype(tubelet_length(table))
    ):
        raise DsecmodError(
            f"predictions have dtype {table.dtype}, expected DETECTION_DTYPE or tubelet_dtype(k)", path, PREDICTIONS_FIX
        )
    boxes = prediction_boxes(table)
    frame = table["start_frame"] if is_tubelets(table) else table["frame"]
    bad = ~(
        np.isfinite(boxes).all(axis=(1, 2))
        & (boxes[..., 2] >= boxes[..., 0]).all(axis=1)
        & (boxes[..., 3] >= boxes[..., 1]).all(axis=1)
        & np.isfinite(table["score"])
        & (frame >= 0)
    )
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DsecmodError(
            f"prediction {i} ({table[i]}) needs finite corners with x2 >= x1, y2 >= y1, a finite score and frame >= 0",
            path,
            PREDICTIONS_FIX,
        )


def write_detections_csv(path: str | Path, table: np.ndarray) -> Path:
    """Per-frame detections as CSV (atomic); boxes with two decimals as labels.csv, scores exactly."""
    check_predictions(table, path)
    out = io.StringIO()
    out.write(",".join(DETECTION_COLUMNS) + "\n")
    columns = [table[c].tolist() for c in DETECTION_COLUMNS]
    out.writelines(f"{s},{f},{a:.2f},{b:.2f},{c:.2f},{d:.2f},{p!r},{k}\n" for s, f, a, b, c, d, p, k in zip(*columns))
    write_bytes_atomic(path, out.getvalue().encode())
    return Path(path)


def tubelet_columns(k: int) -> tuple[str, ...]:
    """The header of a tubelets CSV of `k` frames: sequence, start_frame, score, class, then x1_j, y1_j, x2_j, y2_j for
    each frame j."""
    return TUBELET_HEAD + tuple(f"{c}_{j}" for j in range(k) for c in CORNERS)


def write_tubelets_csv(path: str | Path, table: np.ndarray) -> Path:
    """K-frame tubelets as CSV (atomic): sequence, start_frame, score, class, then the K boxes."""
    check_predictions(table, path)
    k = tubelet_length(table)
    out = io.StringIO()
    out.write(",".join(tubelet_columns(k)) + "\n")
    flat = table["boxes"].reshape(len(table), 4 * k).tolist()
    for s, f, p, c, boxes in zip(
        table["sequence"].tolist(),
        table["start_frame"].tolist(),
        table["score"].tolist(),
        table["class"].tolist(),
        flat,
    ):
        out.write(f"{s},{f},{p!r},{c}," + ",".join(f"{v:.2f}" for v in boxes) + "\n")
    write_bytes_atomic(path, out.getvalue().encode())
    return Path(path)


def read_predictions(path: str | Path, pickle_classes: Sequence[str] | None = None) -> np.ndarray:
    """Detections or tubelets from a detections CSV, a tubelets CSV or a MOC/RENet inference folder (whose label
    keys index `pickle_classes`, 1-based; None: every label is `AGNOSTIC_CLASS`)."""
    path = Path(path)
    if path.is_dir():
        return read_moc_pickles(path, pickle_classes)
    rows = _csv_rows(path)
    header = tuple(h.strip() for h in rows[0]) if rows else ()
    if header == DETECTION_COLUMNS:
        return _detections(rows[1:], path)
    if header[:4] == TUBELET_HEAD and len(header) > 4 and header == tubelet_columns((len(header) - 4) // 4):
        return _tubelets(rows[1:], (len(header) - 4) // 4, path)
    raise DsecmodError(
        f"header is {','.join(header) or 'missing'}; expected {','.join(DETECTION_COLUMNS)} or "
        f"{','.join(tubelet_columns(1))},...",
        path,
        PREDICTIONS_FIX,
    )


def read_detections_csv(path: str | Path) -> np.ndarray:
    """The per-frame detections in `path`; a DsecmodError when it holds tubelets."""
    table = read_predictions(path)
    if is_tubelets(table):
        raise DsecmodError("this file holds tubelets, not per-frame detections", path, "read it with read_predictions")
    return table


def read_tubelets_csv(path: str | Path) -> np.ndarray:
    """The tubelets in `path`; a DsecmodError when it holds per-frame detections."""
    table = read_predictions(path)
    if not is_tubelets(table):
        raise DsecmodError("this file holds per-frame detections, not tubelets", path, "read it with read_predictions")
    return table


def _csv_rows(path: Path) -> list[list[str]]:
    try:
        with path.open(newline="") as f:
            return list(csv.reader(f))
    except FileNotFoundError:
        raise DsecmodError("predictions file not found", path, PREDICTIONS_FIX) from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DsecmodError(f"cannot read predictions ({exc})", path, PREDICTIONS_FIX) from None


def _column(rows: list[list[str]], index: int, dtype: type, path: Path) -> np.ndarray:
    """Column `index` of the data rows as `dtype`; a bad value names its line."""
    values = [r[index] for r in rows]
    try:
        return np.array(values, dtype=dtype) if values else np.zeros(0, dtype)
    except ValueError:
        for line, v in enumerate(values, start=2):
            try:
                dtype(v)
            except ValueError:
                raise DsecmodError(f"line {line}: '{v}' is not a number", path, "fix that line") from None
        raise


def _names(rows: list[list[str]], index: int, limit: int, path: Path) -> np.ndarray:
    values = [r[index].strip() for r in rows]
    for line, v in enumerate(values, start=2):
        if not v or len(v) > limit:
            raise DsecmodError(f"line {line}: name '{v[:40]}' must have 1..{limit} characters", path, "fix that line")
    return np.array(values, dtype=f"U{limit}")


def _check_widths(rows: list[list[str]], width: int, path: Path) -> None:
    for line, r in enumerate(rows, start=2):
        if len(r) != width:
            raise DsecmodError(f"line {line} has {len(r)} fields, expected {width}", path, "fix that line")


def _detections(rows: list[list[str]], path: Path) -> np.ndarray:
    _check_widths(rows, len(DETECTION_COLUMNS), path)
    table = empty_detections(len(rows))
    table["sequence"] = _names(rows, 0, NAME_CHARS, path)
    table["frame"] = _column(rows, 1, int, path)
    for i, c in enumerate(CORNERS):
        table[c] = _column(rows, 2 + i, float, path)
    table["score"] = _column(rows, 6, float, path)
    table["class"] = _names(rows, 7, 16, path)
    check_predictions(table, path)
    return table


def _tubelets(rows: list[list[str]], k: int, path: Path) -> np.ndarray:
    _check_widths(rows, 4 + 4 * k, path)
    table = empty_tubelets(k, len(rows))
    table["sequence"] = _names(rows, 0, NAME_CHARS, path)
    table["start_frame"] = _column(rows, 1, int, path)
    table["score"] = _column(rows, 2, float, path)
    table["class"] = _names(rows, 3, 16, path)
    boxes = (
        np.stack([_column(rows, 4 + i, float, path) for i in range(4 * k)], axis=1) if rows else np.zeros((0, 4 * k))
    )
    table["boxes"] = boxes.reshape(len(rows), k, 4)
    check_predictions(table, path)
    return table


def read_moc_pickles(folder: str | Path, classes: Sequence[str] | None = None) -> np.ndarray:
    """Every tubelet of a MOC/RENet inference folder: `folder/<video>/<start frame>.pkl` (frames 1-based, e.g.
    00001.pkl), each {label: (N, 4K+1)} with labels 1-based into `classes` (None: all `AGNOSTIC_CLASS`)."""
    folder = Path(folder)
    files = sorted(folder.glob("*/*.pkl"))
    if not files:
        raise DsecmodError("no <video>/<frame>.pkl files found", folder, PICKLE_FIX)
    parts = [t for t in (_pickle_tubelets(p, classes) for p in files) if t is not None]
    if not parts:
        return empty_tubelets(1)
    lengths = {tubelet_length(t) for t in parts}
    if len(lengths) != 1:
        raise DsecmodError(
            f"the pickles hold tubelets of different lengths K {sorted(lengths)}",
            folder,
            "give one detector's output (one K)",
        )
    return np.concatenate(parts)


def _pickle_tubelets(path: Path, classes: Sequence[str] | None) -> np.ndarray | None:
    """The tubelets of one start frame's pickle; None when it holds no label at all."""
    if not path.stem.isdigit() or int(path.stem) < 1:
        raise DsecmodError("a detection pickle must be named by its 1-based start frame (00001.pkl)", path, PICKLE_FIX)
    content = restricted_load(path, PICKLE_FIX)
    if not isinstance(content, dict):
        raise DsecmodError(f"pickle holds a {type(content).__name__}, expected {{label: array}}", path, PICKLE_FIX)
    parts = []
    for label, array in sorted(content.items(), key=lambda kv: str(kv[0])):
        array = np.asarray(array) if isinstance(array, np.ndarray) else None
        if array is None or array.ndim != 2 or array.shape[1] < 5 or (array.shape[1] - 1) % 4:
            raise DsecmodError(f"label {label!r} holds no (N, 4K+1) array", path, PICKLE_FIX)
        part = empty_tubelets((array.shape[1] - 1) // 4, len(array))
        part["sequence"] = path.parent.name[:NAME_CHARS]
        part["start_frame"] = int(path.stem) - 1
        part["boxes"] = array[:, :-1].reshape(part["boxes"].shape)
        part["score"] = array[:, -1]
        part["class"] = _pickle_class(label, classes, path)
        parts.append(part)
    if not parts:
        return None
    if len({tubelet_length(p) for p in parts}) != 1:
        raise DsecmodError("labels hold tubelets of different lengths K", path, PICKLE_FIX)
    table = np.concatenate(parts)
    check_predictions(table, path)
    return table


def _pickle_class(label: object, classes: Sequence[str] | None, path: Path) -> str:
    """The class name of a 1-based MOC label key."""
    if not isinstance(label, (int, np.integer)) or label < 1 or (classes is not None and label > len(classes)):
        known = f"1..{len(classes)}" if classes is not None else "1, 2, ..."
        raise DsecmodError(
            f"label key {label!r} is not a 1-based class index ({known})",
            path,
            "MOC/RENet pickles key labels from 1; name the taxonomy they index, or evaluate class-agnostic",
        )
    return AGNOSTIC_CLASS if classes is None else classes[int(label) - 1]
