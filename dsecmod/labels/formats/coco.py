"""COCO detection JSON, with a few extra keys so that a dsecmod round trip keeps every field.

write(sets, out) writes the one JSON file `out`:
- images: one per frame of the sequence where its frame count is known (LabelSet's or labels.yaml's n_frames), so
  frames without boxes are there as negatives, plus any labelled frame beyond it; where the count is unknown, one
  per labelled frame. `id` 1.. over the whole file; `file_name` `<seq>/rgb/%06d.png` (the converted layout,
  docs/convert.md), or `rgb/%06d.png` when the file holds one sequence; width/height from labels.yaml; extra keys
  `sequence` and `t_us` (`t_us` only on frames with boxes: the labels hold no timestamp for the others).
- categories: the taxonomy, id = class index + 1, supercategory "moving-object".
- annotations: id 1..; bbox [x, y, w, h] with two decimals (the canonical precision), w = x2 - x1 of the rounded
  corners; area = w * h; iscrowd 0; segmentation []; `attributes: {track_id, moving}` (where CVAT's COCO export
  keeps track ids too).
- info.dsecmod.sequences.<seq>: labels.yaml's source and frame_space, and n_frames (null when unknown).

read(src) takes that file or a plain COCO file:
- frame index: the last digits of the file_name's stem (`rgb/000012.png`, `frame_000012.jpg` -> 12).
- sequence: the image's `sequence` key, else `sequence`, else the JSON file's stem (a name without slashes).
- classes by category name, which must be in the taxonomy given.
- without the extra keys: track_id = annotation id, moving = 1, t_us = 0, the default frame space, n_frames unknown,
  each with a warning; iscrowd = 1 and segmentations are imported as their boxes, with a warning.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import output_folder, read_input_bytes, write_bytes_atomic
from dsecmod.geometry.targets import RECTIFIED_EVENT_FRAME
from dsecmod.labels.canonical import LabelsMeta, empty_labels, safe_sequence_name, sort_labels
from dsecmod.labels.collection import ImportResult, LabelSet
from dsecmod.labels.formats.common import Written, class_ids, finite_boxes, refuse_existing
from dsecmod.labels.taxonomy import Taxonomy, load_taxonomy

FIX = "give a COCO detection JSON file (images, annotations, categories)"
SUPERCATEGORY = "moving-object"
INT32_MAX = 2**31 - 1
_KINDS: dict[type, str] = {int: "an integer", str: "a string", list: "a list", dict: "an object"}


def read(src: str | Path, sequence: str | None = None, taxonomy: str = "dsec-mod") -> ImportResult:
    """Every sequence of a COCO file (see the module docstring)."""
    src = Path(src)
    tax = load_taxonomy(taxonomy)
    doc = _load(src)
    info = _dsecmod_info(doc, src)
    images = _images(doc, sequence or src.stem, src)
    table, rows, warnings = _annotations(doc, images.index, _categories(doc, src), tax, src)
    table["frame"], table["t_us"] = images.frame[rows], images.t_us[rows]
    unstamped = np.count_nonzero(~images.stamped[rows])
    if unstamped:
        warnings.append(f"{src}: {unstamped} boxes are on images without 't_us': t_us = 0")
    result = ImportResult(sets={}, warnings=warnings)
    plain = [name for name in images.names if name not in info]
    if plain:
        result.warnings.append(
            f"{src}: no info.dsecmod for {', '.join(plain)}: frame space {RECTIFIED_EVENT_FRAME} "
            "assumed, frame count unknown"
        )
    box_seq = images.seq[rows]
    for k, name in enumerate(images.names):
        entry = info.get(name, {"source": f"coco import of {src}", "frame_space": RECTIFIED_EVENT_FRAME})
        width, height = images.sizes[name]
        meta = LabelsMeta(
            sequence=name,
            source=entry["source"],
            taxonomy=tax.name,
            frame_space=entry["frame_space"],
            image_width=width,
            image_height=height,
            n_frames=entry.get("n_frames"),
        )
        result.sets[name] = LabelSet(name, sort_labels(table[box_seq == k]), meta)
    return result


def write(sets: dict[str, LabelSet], out: str | Path, taxonomy: str = "dsec-mod", overwrite: bool = False) -> Written:
    """The COCO file `out` holding every sequence; returns its boxes and what COCO could not hold."""
    out = Path(out)
    if out.is_dir():
        raise DsecmodError("is a folder", out, "give the JSON file to write, e.g. coco.json")
    output_folder(out.parent)
    refuse_existing([out], overwrite)
    tax = load_taxonomy(taxonomy)
    images: list[dict[str, Any]] = []
    annotations: list[dict[str, Any]] = []
    warnings: list[str] = []
    for name in sorted(sets):
        label_set = sets[name]
        t = sort_labels(label_set.table)
        labelled, first = np.unique(t["frame"], return_index=True)
        if len(t) and (np.minimum.reduceat(t["t_us"], first) != np.maximum.reduceat(t["t_us"], first)).any():
            warnings.append(
                f"sequence {name}: boxes of one frame disagree on t_us; COCO holds one per image, the "
                "first box's is kept"
            )
        stamp = dict(zip(labelled.tolist(), t["t_us"][first].tolist()))
        frames = np.union1d(labelled, np.arange(label_set.meta.n_frames or 0))
        base, prefix = len(images) + 1, "" if len(sets) == 1 else f"{name}/"
        size = {"width": label_set.meta.image_width, "height": label_set.meta.image_height}
        images += [
            {"id": base + j, "file_name": f"{prefix}rgb/{f:06d}.png", **size, "sequence": name}
            | ({"t_us": stamp[f]} if f in stamp else {})
            for j, f in enumerate(frames.tolist())
        ]
        x1, y1, x2, y2 = (np.round(t[k].astype(np.float64), 2) for k in ("x1", "y1", "x2", "y2"))
        w, h = np.round(x2 - x1, 2), np.round(y2 - y1, 2)
        columns = (
            base + np.searchsorted(frames, t["frame"]),
            class_ids(t, label_set, tax, out) + 1,
            x1,
            y1,
            w,
            h,
            t["track_id"],
            t["moving"],
        )
        annotations += [
            {
                "id": len(annotations) + 1 + i,
                "image_id": image,
                "category_id": cat,
                "bbox": [x, y, bw, bh],
                "area": round(bw * bh, 2),
                "iscrowd": 0,
                "segmentation": [],
                "attributes": {"track_id": track, "moving": moving},
            }
            for i, (image, cat, x, y, bw, bh, track, moving) in enumerate(zip(*(c.tolist() for c in columns)))
        ]
    doc = {
        "info": {
            "description": "DSEC-MOD labels written by dsecmod",
            "version": "1",
            "dsecmod": {
                "taxonomy": tax.name,
                "sequences": {
                    name: {"source": s.meta.source, "frame_space": s.meta.frame_space, "n_frames": s.meta.n_frames}
                    for name, s in sorted(sets.items())
                },
            },
        },
        "images": images,
        "annotations": annotations,
        "categories": [{"id": i + 1, "name": c, "supercategory": SUPERCATEGORY} for i, c in enumerate(tax.classes)],
    }
    write_bytes_atomic(out, (json.dumps(doc, separators=(",", ":")) + "\n").encode())
    return Written(len(annotations), warnings)


def _load(src: Path) -> dict[str, Any]:
    try:
        doc = json.loads(read_input_bytes(src, FIX))
    except json.JSONDecodeError as exc:
        raise DsecmodError(f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})", src, FIX) from None
    except (ValueError, RecursionError) as exc:
        raise DsecmodError(f"not valid JSON ({str(exc)[:80]})", src, FIX) from None
    return _object(doc, "the file", src)


def _dsecmod_info(doc: dict[str, Any], src: Path) -> dict[str, dict[str, Any]]:
    """info.dsecmod.sequences, checked: sequence -> {source, frame_space, n_frames}."""
    info = doc.get("info")
    if not isinstance(info, dict) or "dsecmod" not in info:
        return {}
    sequences: dict[str, dict[str, Any]] = _field(
        _object(info["dsecmod"], "info.dsecmod", src), "sequences", dict, "info.dsecmod", src
    )
    for name, entry in sequences.items():
        where = f"info.dsecmod.sequences.{name}"
        entry = _object(entry, where, src)
        _field(entry, "source", str, where, src)
        _field(entry, "frame_space", str, where, src)
        n_frames = entry.get("n_frames")
        if n_frames is not None and (_field(entry, "n_frames", int, where, src) < 0 or n_frames > INT32_MAX):
            raise DsecmodError(f"{where}: n_frames must be a count >= 0 or null", src, "fix that entry")
    return sequences


def _categories(doc: dict[str, Any], src: Path) -> dict[int, str]:
    """Category id -> category name."""
    categories: dict[int, str] = {}
    for i, cat in enumerate(_field(doc, "categories", list, "the file", src)):
        where = f"categories[{i}]"
        cat = _object(cat, where, src)
        cat_id = _field(cat, "id", int, where, src)
        if cat_id in categories:
            raise DsecmodError(f"{where}: category id {cat_id} is there twice", src, "give each category its own id")
        categories[cat_id] = _field(cat, "name", str, where, src)
    return categories


@dataclass
class _Images:
    """The images of a COCO file, one row each."""

    index: dict[int, int]  # image id -> row
    names: list[str]  # the sequences, sorted
    seq: np.ndarray  # row -> index into names
    frame: np.ndarray  # row -> frame index
    t_us: np.ndarray  # row -> t_us (0 where the image has none)
    stamped: np.ndarray  # row -> whether the image has a t_us
    sizes: dict[str, tuple[int, int]]  # sequence -> (width, height)


def _images(doc: dict[str, Any], default_sequence: str, src: Path) -> _Images:
    """The images, checked: ids and (sequence, frame) unique, one size per sequence."""
    index: dict[int, int] = {}
    sequences: list[str] = []
    frames: list[int] = []
    stamps: list[int | None] = []
    sizes: dict[str, tuple[int, int]] = {}
    for i, img in enumerate(_field(doc, "images", list, "the file", src)):
        where = f"images[{i}]"
        img = _object(img, where, src)
        image_id = _field(img, "id", int, where, src)
        if image_id in index:
            raise DsecmodError(f"{where}: image id {image_id} is there twice", src, "give each image its own id")
        index[image_id] = i
        name = img.get("sequence", default_sequence)
        safe_sequence_name(name, f"{where}: sequence", src)
        size = (_field(img, "width", int, where, src), _field(img, "height", int, where, src))
        if min(size) <= 0:
            raise DsecmodError(f"{where}: image size {size[0]}x{size[1]} must be > 0", src, "fix that image")
        if sizes.setdefault(name, size) != size:
            raise DsecmodError(
                f"{where}: image size {size[0]}x{size[1]}, but {name} has {sizes[name][0]}x"
                f"{sizes[name][1]} (one size per sequence)",
                src,
                "fix that image",
            )
        t_us = img.get("t_us")
        if t_us is not None and (isinstance(t_us, bool) or not isinstance(t_us, int) or abs(t_us) >= 2**63):
            raise DsecmodError(f"{where}: 't_us' must be an integer (microseconds)", src, "fix that image")
        sequences.append(name)
        frames.append(_frame(_field(img, "file_name", str, where, src), where, src))
        stamps.append(t_us)
    names = sorted(sizes)
    seq = np.array([names.index(n) for n in sequences], np.int64)
    frame = np.array(frames, np.int64)
    keys = seq * (INT32_MAX + 1) + frame
    unique, counts = np.unique(keys, return_counts=True)
    if (counts > 1).any():
        again = int(np.flatnonzero(keys == unique[np.argmax(counts > 1)])[1])
        raise DsecmodError(
            f"images[{again}]: frame {frame[again]} of sequence {sequences[again]} has an image already",
            src,
            "keep one image per frame",
        )
    return _Images(
        index,
        names,
        seq,
        frame,
        np.array([t or 0 for t in stamps], np.int64),
        np.array([t is not None for t in stamps], bool),
        sizes,
    )


def _annotations(
    doc: dict[str, Any], index: dict[int, int], categories: dict[int, str], tax: Taxonomy, src: Path
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The boxes (frame and t_us still 0), the image row of each, and the warnings."""
    anns = _field(doc, "annotations", list, "the file", src)
    n = len(anns)
    rows, classes, tracks = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
    boxes, moving = np.empty((n, 4)), np.ones(n, np.uint8)
    no_track = no_moving = crowd = shaped = 0
    ids: dict[int, int] = {}  # annotation id -> its index: an id is one annotation (COCOeval keys by it)
    for i, ann in enumerate(anns):
        where = f"annotations[{i}]"
        ann = _object(ann, where, src)
        ann_id = _field(ann, "id", int, where, src)
        if ann_id in ids:
            raise DsecmodError(
                f"{where}: annotation id {ann_id} is there twice (annotations[{ids[ann_id]}] too)",
                src,
                "give each annotation its own id",
            )
        ids[ann_id] = i
        image_id = _field(ann, "image_id", int, where, src)
        category = _field(ann, "category_id", int, where, src)
        if image_id not in index or category not in categories:
            raise DsecmodError(
                f"{where}: image_id {image_id} or category_id {category} is not among the images and categories",
                src,
                "refer to an image and a category of the file",
            )
        if categories[category] not in tax.classes:
            raise DsecmodError(
                f"{where}: category '{categories[category]:.40}' is not in taxonomy {tax.name}",
                src,
                f"give its taxonomy (labels import --taxonomy) or rename it to one of {', '.join(tax.classes)}",
            )
        rows[i], classes[i], boxes[i] = index[image_id], tax.class_id(categories[category]), _bbox(ann, where, src)
        attributes = _object(ann.get("attributes", {}), f"{where}.attributes", src)
        if "track_id" in attributes:
            track = _field(attributes, "track_id", int, f"{where}.attributes", src)
        else:
            no_track += 1
            track = ann_id
        if abs(track) > INT32_MAX:
            raise DsecmodError(f"{where}: track id {str(track):.40} is beyond int32", src, "number tracks from 1")
        tracks[i] = track
        if "moving" not in attributes:
            no_moving += 1
        elif attributes["moving"] in (0, 1):  # also true/false, as CVAT writes checkbox attributes
            moving[i] = attributes["moving"]
        else:
            raise DsecmodError(f"{where}: attributes.moving must be 0/1 or true/false", src, "fix that annotation")
        crowd += ann.get("iscrowd") == 1
        shaped += bool(ann.get("segmentation"))
    table = empty_labels(n)
    table["track_id"], table["class"], table["moving"] = tracks, np.array(tax.classes)[classes], moving
    with np.errstate(over="ignore"):  # beyond float32: caught just below as an empty box
        table["x1"], table["y1"] = boxes[:, 0], boxes[:, 1]
        table["x2"], table["y2"] = boxes[:, 0] + boxes[:, 2], boxes[:, 1] + boxes[:, 3]
    empty = ~((table["x2"] > table["x1"]) & (table["y2"] > table["y1"]) & finite_boxes(table))
    if empty.any():
        raise DsecmodError(f"annotations[{np.argmax(empty)}]: bbox is beyond float32", src, "fix that annotation")
    warnings = [
        f"{src}: {count} annotations {what}"
        for count, what in (
            (no_track, "have no attributes.track_id: track_id = the annotation id"),
            (no_moving, "have no attributes.moving: moving = 1"),
            (crowd, "are iscrowd = 1 (crowd regions): imported as plain boxes"),
            (shaped, "have a segmentation: only the bbox is kept"),
        )
        if count
    ]
    return table, rows, warnings


def _bbox(ann: dict[str, Any], where: str, src: Path) -> list[float]:
    """[x, y, w, h], finite, w and h > 0."""
    bbox = ann.get("bbox")
    problem = f"{where}: bbox must be [x, y, width, height], finite, width and height > 0, got {bbox!r:.60}"
    if not (
        isinstance(bbox, list)
        and len(bbox) == 4
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in bbox)
    ):
        raise DsecmodError(problem, src, "fix that annotation")
    try:
        x, y, w, h = (float(v) for v in bbox)
    except OverflowError:
        raise DsecmodError(problem, src, "fix that annotation") from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise DsecmodError(problem, src, "fix that annotation")
    return [x, y, w, h]


def _frame(file_name: str, where: str, src: Path) -> int:
    """The frame index: the last digits of the file name's stem."""
    match = re.search(r"(\d+)\D*$", PurePosixPath(file_name).stem, re.ASCII)
    if match is None or len(match.group(1)) > 10 or int(match.group(1)) > INT32_MAX:
        raise DsecmodError(
            f"{where}: file_name '{file_name:.80}' has no frame number",
            src,
            "name images by their frame index, e.g. rgb/000012.png",
        )
    return int(match.group(1))


def _object(value: object, where: str, src: Path) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise DsecmodError(f"{where} must be a JSON object, got {type(value).__name__}", src, FIX)
    return value


def _field(obj: dict[str, Any], key: str, kind: type, where: str, src: Path) -> Any:
    """obj[key] if it is of `kind` (JSON true/false never count as numbers), else a DsecmodError naming `where`."""
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, kind):
        raise DsecmodError(f"{where} needs '{key}' as {_KINDS[kind]}, got {value!r:.40}", src, FIX)
    return value
