"""DSEC-Detection's `object_detections/left/tracks.npy` into canonical labels.

A structured array `t <u8` (absolute us, equal to image timestamps), `x, y, w, h <f4` (top-left and size in the
DISTORTED 640x480 event frame, may exceed the image), `class_id u1`, `class_confidence <f4`, `track_id <u4`.
Timestamps become frame indices through the sequence's images/timestamps.txt (a timestamp that is no image's is
an error); boxes become corners, move into the rectified frame through the calibration (outline mapped, bounding
box taken, clipped); classes map onto dsec-mod through annotations/taxonomies/dsec-det.yaml.

`write` goes back: rectified boxes into the distorted frame through the calibration (outline mapped, bounding box
taken), frames into image timestamps, dsec-mod classes onto DSEC-Detection's ids (the first id mapping onto each,
so cyclist -> rider); a class that maps onto none (others) is left out and named in a warning. It writes one
sequence's `tracks.npy` (the file `out`, or `out/<seq>/object_detections/left/tracks.npy` for a folder), with
class_confidence 1 and the dtype DSEC-Detection's loader reads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.files import output_folder, write_bytes_atomic
from dsecmod.geometry.boxes import distorted_to_rectified_boxes, rectified_to_distorted_boxes
from dsecmod.geometry.corners import table_corners
from dsecmod.geometry.targets import RECTIFIED_EVENT_FRAME
from dsecmod.labels.canonical import LABEL_DTYPE, LabelsMeta, safe_sequence_name, sort_labels
from dsecmod.labels.collection import ImportResult, LabelSet, require_labels_of
from dsecmod.labels.formats.common import Written, refuse_existing
from dsecmod.labels.taxonomy import load_taxonomy

FIELDS = ("t", "x", "y", "w", "h", "class_id", "track_id")
TRACKS_DTYPE = np.dtype(
    [
        ("t", "<u8"),
        ("x", "<f4"),
        ("y", "<f4"),
        ("w", "<f4"),
        ("h", "<f4"),
        ("class_id", "u1"),
        ("class_confidence", "<f4"),
        ("track_id", "<u4"),
    ]
)
NPY_FIX = "give DSEC-Detection's object_detections/left/tracks.npy and the matching sequence with --sequence"


def load_tracks(path: Path) -> np.ndarray:
    """DSEC-Detection's tracks.npy at `path` as its structured array; a missing or unreadable file, or one without the
    fields, is a DsecmodError."""
    try:
        tracks: np.ndarray = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise DsecmodError("file not found", path, NPY_FIX) from None
    except (ValueError, OSError, EOFError) as exc:
        raise DsecmodError(f"not a readable .npy file ({exc})", path, NPY_FIX) from None
    missing = [f for f in FIELDS if tracks.dtype.names is None or f not in tracks.dtype.names]
    if missing or tracks.ndim != 1:
        raise DsecmodError(f"tracks.npy lacks the fields {missing} (or is not 1-D)", path, NPY_FIX)
    return tracks


def read(src: Path, sequence: str | None = None, taxonomy: str = "dsec-mod") -> ImportResult:
    """Needs the raw sequence (`sequence` = its folder): timestamps and calibration."""
    if sequence is None:
        raise DsecmodError(
            "dsec-det labels need their sequence", src, "pass --sequence SEQ_DIR (timestamps, calibration)"
        )
    seq = Sequence(sequence)
    safe_sequence_name(seq.name, "the sequence folder's name", seq.path)
    tracks = load_tracks(Path(src))
    timestamps = seq.frame_timing.timestamps_us
    frame = np.searchsorted(timestamps, tracks["t"].astype(np.int64))
    found = (frame < len(timestamps)) & (timestamps[np.minimum(frame, len(timestamps) - 1)] == tracks["t"])
    if not found.all():
        bad = tracks["t"][~found]
        raise DsecmodError(
            f"{len(bad)} box timestamps are no image's (first {int(bad[0])}) in {seq.require('timestamps')}",
            src,
            "use the tracks.npy of this very sequence",
        )
    det = load_taxonomy("dsec-det")
    if int(tracks["class_id"].max(initial=0)) >= len(det.classes):
        raise DsecmodError(f"class_id {int(tracks['class_id'].max())} is not a DSEC-Detection class", src, NPY_FIX)
    with np.errstate(invalid="ignore"):
        bad = (
            ~np.isfinite(np.stack([tracks[k] for k in ("x", "y", "w", "h")], 1)).all(axis=1)
            | ~(tracks["w"] > 0)
            | ~(tracks["h"] > 0)
        )
    if bad.any():
        first = tracks[int(np.argmax(bad))]
        raise DsecmodError(
            f"{int(bad.sum())} boxes need finite x, y and w, h > 0 (first: track {int(first['track_id'])}"
            f" at t={int(first['t'])}: x={first['x']:g} y={first['y']:g} w={first['w']:g} "
            f"h={first['h']:g})",
            src,
            NPY_FIX,
        )
    corners = np.stack([tracks["x"], tracks["y"], tracks["x"] + tracks["w"], tracks["y"] + tracks["h"]], 1)
    rectified, valid = distorted_to_rectified_boxes(corners.astype(np.float64), seq.calibration)
    warnings = [
        "DSEC-Detection does not say which objects move: every box is imported with moving=1 "
        "(`dsecmod labels check` with events finds static ones)",
        "class_confidence is not kept (the canonical format has no confidence)",
    ]
    if not valid.all():
        lost = tracks[~valid]
        warnings.append(
            f"{len(lost)} boxes lie wholly outside the rectified image and are left out: "
            + ", ".join(f"track {int(r['track_id'])} at t={int(r['t'])}" for r in lost)
        )
    table = np.zeros(int(valid.sum()), LABEL_DTYPE)
    table["frame"] = frame[valid]
    table["t_us"] = tracks["t"][valid].astype(np.int64)
    table["track_id"] = tracks["track_id"][valid].astype(np.int64)
    mapping = dict(det.mapping)
    table["class"] = [mapping[det.classes[c]] for c in tracks["class_id"][valid]]
    for k, col in enumerate(("x1", "y1", "x2", "y2")):
        table[col] = rectified[valid, k]
    table["moving"] = 1
    meta = LabelsMeta(
        sequence=seq.name, source=f"dsec-det {Path(src).name}", taxonomy=taxonomy, n_frames=len(timestamps)
    )
    return ImportResult({seq.name: LabelSet(seq.name, sort_labels(table), meta)}, warnings)


def write(
    sets: dict[str, LabelSet],
    out: str | Path,
    taxonomy: str = "dsec-mod",
    overwrite: bool = False,
    sequence: str | None = None,
) -> Written:
    """One sequence's labels as DSEC-Detection's tracks.npy; needs the raw sequence (calibration, timestamps).
    Returns the boxes written (those of classes DSEC-Detection has, inside the distorted image) and the warnings."""
    out = Path(out)
    if sequence is None:
        raise DsecmodError(
            "dsec-det labels are written in the distorted frame: they need their sequence",
            out,
            "pass --sequence SEQ_DIR (calibration, timestamps)",
        )
    if len(sets) != 1:
        raise DsecmodError(
            f"tracks.npy holds one sequence, here are {len(sets)}",
            out,
            "export one sequence at a time with its --sequence",
        )
    ((name, label_set),) = sets.items()
    if label_set.meta.frame_space != RECTIFIED_EVENT_FRAME:
        raise DsecmodError(
            f"labels are in frame space {label_set.meta.frame_space}, not {RECTIFIED_EVENT_FRAME}",
            out,
            "export labels of the rectified event frame",
        )
    seq = Sequence(sequence)
    require_labels_of(label_set, seq.name, seq.path)  # else the boxes would get another sequence's timestamps
    target = (
        out
        if out.suffix.lower() == ".npy"
        else out / safe_sequence_name(name, "sequence", out) / "object_detections/left/tracks.npy"
    )
    refuse_existing([target], overwrite)
    table = label_set.table
    det = load_taxonomy("dsec-det")
    class_of: dict[str, int] = {}
    for i, c in enumerate(det.classes):
        class_of.setdefault(dict(det.mapping)[c], i)
    mapped = np.isin(table["class"], list(class_of))
    timestamps = seq.frame_timing.timestamps_us
    if len(table) and int(table["frame"].max()) >= len(timestamps):
        raise DsecmodError(
            f"frame {int(table['frame'].max())} is beyond the sequence's {len(timestamps)} images",
            seq.path,
            "give the sequence these labels belong to",
        )
    corners = table_corners(table[mapped])
    distorted, valid = rectified_to_distorted_boxes(corners, seq.calibration)
    rows = table[mapped][valid]
    tracks = np.zeros(len(rows), TRACKS_DTYPE)
    tracks["t"] = timestamps[rows["frame"]]
    tracks["x"], tracks["y"] = distorted[valid, 0], distorted[valid, 1]
    tracks["w"], tracks["h"] = distorted[valid, 2] - distorted[valid, 0], distorted[valid, 3] - distorted[valid, 1]
    tracks["class_id"] = [class_of[str(c)] for c in rows["class"]]
    tracks["class_confidence"] = 1.0
    tracks["track_id"] = rows["track_id"]
    output_folder(target.parent)
    import io

    buffer = io.BytesIO()
    np.save(buffer, tracks[np.lexsort((tracks["track_id"], tracks["t"]))])
    write_bytes_atomic(target, buffer.getvalue())
    warnings = [
        "DSEC-Detection has no moving flag: every box is written, moving or not",
        "class_confidence is written as 1 (the canonical format has no confidence)",
    ]
    unmapped = sorted(set(table["class"][~mapped].tolist()))
    if unmapped:
        warnings.append(
            f"{int((~mapped).sum())} boxes of classes without a DSEC-Detection class are left out: "
            f"{', '.join(unmapped)}"
        )
    if not valid.all():
        warnings.append(f"{int((~valid).sum())} boxes fall outside the distorted image and are left out")
    if "cyclist" in class_of and (table["class"] == "cyclist").any():
        warnings.append("cyclist is written as rider (DSEC-Detection labels the rider and the bicycle apart)")
    return Written(len(tracks), warnings)
