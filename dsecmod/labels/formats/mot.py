"""MOT Challenge ground truth: `frame,id,bb_left,bb_top,bb_width,bb_height,conf,class,visibility`, one file a sequence.

What MOT holds and how dsecmod maps it (every loss is a warning, never silent):
- frame: MOT counts from 1, dsecmod from 0: written frame + 1, read back frame - 1.
- class: an integer, declared by `labels.txt` beside the file (one class name a line: id k is line k), as datumaro
  and MOT tools lay it out (SEQ/gt/gt.txt + SEQ/gt/labels.txt). write() writes labels.txt (the taxonomy's classes
  in order: id = index + 1). read() maps each id through the labels.txt beside its file, every name must be a class
  of the taxonomy (--taxonomy, default dsec-mod); with no labels.txt the ids are read as the taxonomy's index + 1
  only when the taxonomy is given (`taxonomy=`, `--taxonomy`): the file declares nothing, so nothing is guessed.
- moving: kept in the conf column, MOT's ground-truth "consider" flag: 1 = moving, 0 = static, so a MOT evaluator
  scores the moving objects and ignores the static ones without penalty. read(): conf 0/1 is the flag; any other
  conf (a detector score, -1) gives moving = 1 with a warning.
- visibility: written 1 (dsecmod has none); read values other than 1 and -1 (not given) are dropped with a warning.
- boxes: corners rounded to two decimals (the canonical precision), bb_width = x2 - x1 of the rounded corners.
- not in MOT: t_us, the frame count, labels.yaml's frame space, image size and source. write() warns; read() fills
  t_us from `timestamps[sequence]` (the image timestamps, e.g. frames.csv t_us of the converted sequence; it also
  gives n_frames), else t_us = 0 with a warning, and assumes the default frame space and 640x480.
- 10 columns (MOT15 and detection/result files: `...,conf,x,y,z`) have no class: every box gets the taxonomy's first
  class, with a warning; world coordinates other than -1 are dropped with a warning.
- layout: write(out) with `out` ending in .txt writes that one file (one sequence), else `out` is a folder of
  `<seq>.txt`. read(src) takes one file (the sequence is `sequence`, else the file stem, or for MOT Challenge's
  `SEQ/gt/gt.txt` the folder SEQ) or a folder of `<seq>.txt` and `SEQ/gt/gt.txt`.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import read_input_bytes, write_bytes_atomic
from dsecmod.geometry.targets import RECTIFIED_EVENT_FRAME
from dsecmod.labels.canonical import LabelsMeta, empty_labels, safe_sequence_name, sort_labels
from dsecmod.labels.collection import ImportResult, LabelSet
from dsecmod.labels.formats.common import (
    Written,
    class_ids,
    finite_boxes,
    refuse_existing,
    stamp_times,
    unstamped_warnings,
    write_each,
)
from dsecmod.labels.taxonomy import Taxonomy, load_taxonomy

LABELS_TXT = "labels.txt"  # beside a MOT file: its class names, one a line, id k on line k (datumaro's layout)
DEFAULT_TAXONOMY = "dsec-mod"
FIX = "give a MOT Challenge text file: frame,id,bb_left,bb_top,bb_width,bb_height,conf,class,visibility (frames from 1)"
INT32_MAX = 2**31 - 1


def read(
    src: str | Path,
    sequence: str | None = None,
    taxonomy: str | None = None,
    timestamps: Mapping[str, np.ndarray] | None = None,
) -> ImportResult:
    """Every sequence of a MOT file or folder (see the module docstring); `timestamps[seq]` fills t_us. `taxonomy`
    is the one labels.txt's names belong to (default dsec-mod), and read as index + 1 where no labels.txt is."""
    tax = load_taxonomy(taxonomy or DEFAULT_TAXONOMY)
    result = ImportResult(sets={})
    unstamped: list[str] = []
    for name, path in _sources(Path(src), sequence).items():
        safe_sequence_name(name, "the sequence (--sequence or the file's name)", path)
        table, warnings = _parse(path, tax, declared_order=taxonomy is not None)
        result.warnings += warnings
        stamps = None if timestamps is None else timestamps.get(name)
        if stamps is None:
            unstamped.append(name)
        else:
            stamp_times(table, np.asarray(stamps, np.int64), path, 1)
        meta = LabelsMeta(
            sequence=name,
            source=f"mot import of {path}",
            taxonomy=tax.name,
            n_frames=None if stamps is None else len(stamps),
        )
        result.sets[name] = LabelSet(name, sort_labels(table), meta)
    result.warnings += unstamped_warnings("MOT", unstamped)
    return result


def write(sets: dict[str, LabelSet], out: str | Path, taxonomy: str = "dsec-mod", overwrite: bool = False) -> Written:
    """`out/<seq>.txt` per sequence, or the one file `out` (*.txt); returns its boxes and what MOT could not hold."""
    tax = load_taxonomy(taxonomy)
    out = Path(out)
    folder = out.parent if out.suffix == ".txt" else out
    if out.suffix != ".txt" and Path(LABELS_TXT).stem in sets:
        raise DsecmodError(
            f"a sequence named '{Path(LABELS_TXT).stem}' would be written over {LABELS_TXT}, the class names",
            out,
            "rename the sequence, or write it alone to a file SEQ.txt",
        )
    # the class names first (a kill after it leaves names without boxes, never boxes without their names)
    labels, names = folder / LABELS_TXT, "".join(f"{c}\n" for c in tax.classes).encode()
    if not (labels.is_file() and labels.read_bytes() == names):
        refuse_existing([labels], overwrite)
    boxes_written = write_each(
        sets,
        out,
        ".txt",
        "MOT file holds one sequence",
        lambda label_set, target: _encode(label_set, tax, target),
        overwrite,
        before=lambda: write_bytes_atomic(labels, names),
    )
    mapping = ", ".join(f"{i + 1}={c}" for i, c in enumerate(tax.classes))
    warnings = [
        f"MOT holds class ids: {labels} names them, one a line ({mapping}); keep it beside the files",
        "MOT has no timestamps: t_us is not written (read it back with timestamps, e.g. frames.csv t_us)",
        "MOT has no labels.yaml: source not written (a read records the MOT file as the source)",
    ]
    counted = sorted(n for n, s in sets.items() if s.meta.n_frames is not None)
    if counted:
        warnings.append(f"MOT has no frame count: n_frames not written for {', '.join(counted)}")
    other = sorted(
        n
        for n, s in sets.items()
        if (s.meta.frame_space, s.meta.image_width, s.meta.image_height) != (RECTIFIED_EVENT_FRAME, 640, 480)
    )
    if other:
        warnings.append(
            f"MOT has no frame space or image size: {', '.join(other)} are not in "
            f"{RECTIFIED_EVENT_FRAME} (640x480), which a read assumes"
        )
    return Written(boxes_written, warnings)


def _sources(src: Path, sequence: str | None) -> dict[str, Path]:
    """Sequence name -> MOT file."""
    if not src.is_dir():
        mot_layout = src.name == "gt.txt" and src.parent.name == "gt"
        return {sequence or (src.parent.parent.name if mot_layout else src.stem): src}
    if sequence is not None:
        raise DsecmodError(
            "a sequence name is for one file, not a folder",
            src,
            "drop --sequence (a folder's files are named <seq>.txt or <seq>/gt/gt.txt) or give one file",
        )
    found = {p.stem: p for p in sorted(src.glob("*.txt")) if p.name != LABELS_TXT}
    for path in sorted(src.glob("*/gt/gt.txt")):
        name = path.parent.parent.name
        if name in found:
            raise DsecmodError(
                f"sequence '{name}' is there twice ({found[name].name} and {name}/gt/gt.txt)", src, "keep one of them"
            )
        found[name] = path
    if not found:
        raise DsecmodError("no MOT files found", src, "give a <seq>.txt, or a folder of <seq>.txt or <seq>/gt/gt.txt")
    return found


def _class_names(path: Path, tax: Taxonomy, declared_order: bool) -> tuple[list[str], str]:
    """The class of each MOT id (id k is element k - 1) and what declares them: labels.txt beside `path`, or the
    taxonomy's classes in order when the user named the taxonomy; neither is one DsecmodError (an id is never mapped
    by a guess)."""
    labels = path.parent / LABELS_TXT
    if not labels.is_file():
        if declared_order:
            return list(tax.classes), f"taxonomy {tax.name}"
        raise DsecmodError(
            f"MOT class ids, and no {LABELS_TXT} beside the file to say which class each id is",
            path,
            f"put the {LABELS_TXT} that came with it beside it (one class name a line: id k is line k; datumaro and "
            f"dsecmod write one), or pass --taxonomy NAME to read id k as that taxonomy's k-th class",
        )
    try:
        names = [line.strip() for line in read_input_bytes(labels, FIX).decode("utf-8").splitlines() if line.strip()]
    except UnicodeDecodeError:
        raise DsecmodError("not a labels.txt (not UTF-8 text)", labels, "one class name a line") from None
    unknown = sorted(set(names) - set(tax.classes))
    if unknown:
        raise DsecmodError(
            f"classes {', '.join(unknown[:5])} are not in taxonomy {tax.name} ({', '.join(tax.classes)})",
            labels,
            "pass --taxonomy NAME for the taxonomy these classes belong to",
        )
    if len(set(names)) != len(names):
        raise DsecmodError("a class is named twice: an id would have two classes", labels, "name each class once")
    return names, LABELS_TXT


def _parse(path: Path, tax: Taxonomy, declared_order: bool = False) -> tuple[np.ndarray, list[str]]:
    """The boxes of one MOT file (t_us = 0) and the warnings for what they carried beyond the canonical format."""
    try:
        lines = read_input_bytes(path, FIX).decode("utf-8").split("\n")
    except UnicodeDecodeError:
        raise DsecmodError("not a MOT text file (not UTF-8 text)", path, FIX) from None
    numbers = np.array([i + 1 for i, line in enumerate(lines) if line.strip()], np.int64)
    fields = [lines[n - 1].split(",") for n in numbers]
    counts = np.array([len(f) for f in fields], np.int64)
    n_cols = int(counts[0]) if len(fields) else 9
    wrong = ~np.isin(counts, (9, 10)) | (counts != n_cols)
    if wrong.any():
        first = np.argmax(wrong)
        raise DsecmodError(
            f"line {numbers[first]} has {counts[first]} fields, expected 9 (frame,id,bb_left,bb_top,"
            "bb_width,bb_height,conf,class,visibility) or 10 (...,conf,x,y,z), the same in every line",
            path,
            FIX,
        )
    v = _numbers(fields, numbers, n_cols, path)
    frame, track, conf = v[:, 0], v[:, 1], v[:, 6]
    _fail(
        path,
        numbers,
        (frame < 1) | (frame > INT32_MAX) | (frame % 1 != 0),
        "frame must be an integer >= 1 (MOT frames count from 1)",
    )
    _fail(path, numbers, (np.abs(track) > INT32_MAX) | (track % 1 != 0), "id must be an integer")
    table = empty_labels(len(v))
    table["frame"], table["track_id"] = frame - 1, track
    with np.errstate(over="ignore"):  # beyond float32: caught just below as an empty box
        table["x1"], table["y1"] = v[:, 2], v[:, 3]
        table["x2"], table["y2"] = v[:, 2] + v[:, 4], v[:, 3] + v[:, 5]
    _fail(
        path,
        numbers,
        ~((table["x2"] > table["x1"]) & (table["y2"] > table["y1"]) & finite_boxes(table)),
        "needs bb_width > 0 and bb_height > 0 (and coordinates within float32)",
    )
    flags = (conf == 0) | (conf == 1)
    table["moving"] = np.where(flags, conf, 1)
    warnings: list[str] = []
    if not flags.all():
        warnings.append(
            f"{path}: {np.count_nonzero(~flags)} boxes have a conf other than 0/1 (a score, not the "
            "moving flag): moving = 1"
        )
    if n_cols == 9:
        cls = v[:, 7]
        names, declared = _class_names(path, tax, declared_order) if len(v) else (list(tax.classes), "")
        _fail(
            path,
            numbers,
            (cls < 1) | (cls > len(names)) | (cls % 1 != 0),
            f"class must be 1..{len(names)} ({declared}: "
            + ", ".join(f"{i + 1}={c}" for i, c in enumerate(names))
            + ")",
        )
        table["class"] = np.array(names)[cls.astype(np.int64) - 1]
        seen = (v[:, 8] != 1) & (v[:, 8] != -1)
        if seen.any():
            warnings.append(
                f"{path}: {np.count_nonzero(seen)} boxes have a visibility other than 1: dsecmod holds "
                "no visibility, dropped"
            )
    else:
        table["class"] = tax.classes[0]
        if len(v):
            warnings.append(
                f"{path}: 10 columns (frame,id,box,conf,x,y,z) carry no class: every box is "
                f"'{tax.classes[0]}' of taxonomy {tax.name}"
            )
        if (v[:, 7:] != -1).any():
            warnings.append(f"{path}: world coordinates x,y,z are not in the canonical format: dropped")
    return table, warnings


def _numbers(fields: list[list[str]], numbers: np.ndarray, n_cols: int, path: Path) -> np.ndarray:
    """The fields as a finite float64 (rows, n_cols) array, or the first line that is not."""
    try:
        values = np.array(fields, dtype=str).reshape(len(fields), n_cols).astype(np.float64)
    except ValueError:
        bad = next(i for i, row in enumerate(fields) if not _all_float(row))
        raise DsecmodError(
            f"line {numbers[bad]} has a value that is not a number: {','.join(fields[bad]):.80}", path, FIX
        ) from None
    _fail(path, numbers, ~np.isfinite(values).all(axis=1), "has a value that is not a finite number")
    return values


def _all_float(row: list[str]) -> bool:
    try:
        np.array(row, dtype=str).astype(np.float64)
    except ValueError:
        return False
    return True


def _fail(path: Path, numbers: np.ndarray, bad: np.ndarray | np.bool_, problem: str) -> None:
    """A DsecmodError naming the first line where `bad` holds."""
    if bad.any():
        raise DsecmodError(f"line {numbers[np.argmax(bad)]} {problem}", path, FIX)


def _encode(label_set: LabelSet, tax: Taxonomy, path: Path) -> bytes:
    t = sort_labels(label_set.table)
    x1, y1, x2, y2 = (np.round(t[k].astype(np.float64), 2) for k in ("x1", "y1", "x2", "y2"))
    rows = np.column_stack(
        [
            t["frame"] + 1,
            t["track_id"],
            x1,
            y1,
            x2 - x1,
            y2 - y1,
            t["moving"],
            class_ids(t, label_set, tax, path) + 1,
            np.ones(len(t)),
        ]
    )
    text = io.StringIO()
    np.savetxt(text, rows, fmt=["%d", "%d", "%.2f", "%.2f", "%.2f", "%.2f", "%d", "%d", "%d"], delimiter=",")
    return text.getvalue().encode()
