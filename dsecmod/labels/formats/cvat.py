"""CVAT for video 1.1 XML: tracks of boxes with keyframes, one task (one file) a sequence.

write(sets, out): `out` ending in .xml is that one file (one sequence), else a folder of `<seq>.xml`.
- meta/task: name = the sequence, size = n_frames (the last labelled frame + 1 where unknown, with a warning),
  mode interpolation, original_size from labels.yaml, labels = the taxonomy with its colours, each with a checkbox
  attribute `moving` and a text attribute `track_id`; meta/source = labels.yaml's source.
- one <track> per (track_id, class) (a track that changes class becomes several CVAT tracks, joined again on read by
  their `track_id` attribute); CVAT track ids 0.. in that order. Every labelled frame is a keyframe; as CVAT does,
  a box with outside="1" (the previous box's coordinates) ends the track on the frame after its last box and at the
  first frame of every gap, and the box where it reappears is a keyframe again. Corners with two decimals.
- not in CVAT: t_us and labels.yaml's frame space (warnings).

read(src, sequence, taxonomy, timestamps): a file or a folder of *.xml, CVAT's interpolation semantics:
- every <box> of a track is taken as given (CVAT dumps interpolated frames too, as keyframe="0"); the frames
  between two boxes are interpolated linearly from the earlier towards the later box, unless the earlier one is
  outside="1", which hides the track until its next box; a last box that is not outside lasts to the task's end
  (size - 1; only its own frame when the file has no size). Interpolated frames take the earlier box's attributes.
- track_id = the box's `track_id` attribute where present (dsecmod's own files), else the CVAT track id + 1
  (warning); moving = the `moving` attribute ("true"/"false" or 1/0), else 1 (warning); occluded="1" and other
  attributes are dropped with a warning, as are non-box shapes.
- the sequence: `sequence` (one file only), else the task's name, else the file stem; n_frames = the task's size;
  t_us = `timestamps[seq][frame]` (e.g. frames.csv t_us of the converted sequence), else 0 with a warning; source =
  meta/source, else the file; image size = original_size, else 640x480; the frame space is assumed the default.
- XML that is not well-formed is an error naming the line; a bad value names its track and frame. CVAT for images
  and project exports are errors (export each task as CVAT for video); frame numbers and sizes stop at 1,000,000.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import read_input_bytes
from dsecmod.geometry.targets import RECTIFIED_EVENT_FRAME
from dsecmod.labels.canonical import LabelsMeta, empty_labels, safe_sequence_name, sort_labels
from dsecmod.labels.collection import ImportResult, LabelSet
from dsecmod.labels.formats.common import (
    Written,
    class_ids,
    finite_boxes,
    stamp_times,
    unstamped_warnings,
    write_each,
)
from dsecmod.labels.taxonomy import Taxonomy, load_taxonomy

FIX = "give a CVAT for video 1.1 XML file (annotations.xml of a 'CVAT for video 1.1' export)"
INT32_MAX = 2**31 - 1
MAX_FRAMES = 1_000_000  # 14 h at 20 Hz: a larger frame number or task size is a broken file, not a long drive
KNOWN_ATTRIBUTES = ("moving", "track_id")


def read(
    src: str | Path,
    sequence: str | None = None,
    taxonomy: str = "dsec-mod",
    timestamps: Mapping[str, np.ndarray] | None = None,
) -> ImportResult:
    """Every task of a CVAT file or folder (see the module docstring); `timestamps[seq]` fills t_us."""
    src = Path(src)
    tax = load_taxonomy(taxonomy)
    if src.is_dir():
        if sequence is not None:
            raise DsecmodError(
                "a sequence name is for one file, not a folder",
                src,
                "drop --sequence (each file is named by its task) or give one file",
            )
        paths = sorted(src.glob("*.xml"))
        if not paths:
            raise DsecmodError("no CVAT files found", src, "give a CVAT XML file or a folder of <seq>.xml")
    else:
        paths = [src]
    result = ImportResult(sets={})
    unstamped: list[str] = []
    for path in paths:
        task = _parse(path, tax)
        name = safe_sequence_name(
            sequence or task.name or path.stem, "the sequence (--sequence, the task name or the file name)", path
        )
        if name in result.sets:
            raise DsecmodError(f"sequence '{name}' is in two files", path, "give each task its own name")
        result.warnings += task.warnings
        stamps = None if timestamps is None else timestamps.get(name)
        if stamps is None:
            unstamped.append(name)
        else:
            stamp_times(task.table, np.asarray(stamps, np.int64), path)
        meta = LabelsMeta(
            sequence=name,
            source=task.source or f"cvat import of {path}",
            taxonomy=tax.name,
            image_width=task.width,
            image_height=task.height,
            n_frames=task.size,
        )
        result.sets[name] = LabelSet(name, sort_labels(task.table), meta)
    result.warnings += unstamped_warnings("CVAT", unstamped)
    return result


def write(sets: dict[str, LabelSet], out: str | Path, taxonomy: str = "dsec-mod", overwrite: bool = False) -> Written:
    """`out/<seq>.xml` per sequence, or the one file `out` (*.xml); returns its boxes and what CVAT could not hold."""
    tax = load_taxonomy(taxonomy)
    boxes = write_each(
        sets,
        Path(out),
        ".xml",
        "CVAT file holds one task (one sequence)",
        lambda label_set, target: _encode(label_set, tax, target),
        overwrite,
    )
    warnings = ["CVAT has no timestamps: t_us is not written (read it back with timestamps, e.g. frames.csv t_us)"]
    uncounted = sorted(n for n, s in sets.items() if s.meta.n_frames is None)
    if uncounted:
        warnings.append(f"frame count unknown for {', '.join(uncounted)}: CVAT's task size = last labelled frame + 1")
    other = sorted(n for n, s in sets.items() if s.meta.frame_space != RECTIFIED_EVENT_FRAME)
    if other:
        warnings.append(
            f"CVAT has no frame space: {', '.join(other)} are not in {RECTIFIED_EVENT_FRAME}, which a read assumes"
        )
    return Written(boxes, warnings)


@dataclass
class _Task:
    """One CVAT file: its boxes (t_us = 0) and what its meta says."""

    table: np.ndarray
    warnings: list[str]
    name: str | None
    size: int | None
    width: int
    height: int
    source: str | None


def _parse(path: Path, tax: Taxonomy) -> _Task:
    try:
        root = ET.fromstring(read_input_bytes(path, FIX))
    except ET.ParseError as exc:
        line, column = exc.position
        raise DsecmodError(f"not well-formed XML at line {line}, column {column}", path, FIX) from None
    except (ValueError, LookupError) as exc:  # an encoding expat cannot read
        raise DsecmodError(f"not readable XML ({str(exc)[:80]})", path, FIX) from None
    if root.tag != "annotations":
        raise DsecmodError(f"the root element is <{root.tag:.40}>, not <annotations>", path, FIX)
    if root.find("image") is not None:
        raise DsecmodError(
            "this is CVAT for images (it has <image> elements)", path, "export the task as 'CVAT for video 1.1'"
        )
    if root.find("meta/project") is not None:
        raise DsecmodError(
            "this is a CVAT project export (several tasks in one file)",
            path,
            "export each task on its own as 'CVAT for video 1.1'",
        )
    task = root.find("meta/task")
    if task is None:
        task = root.find("meta/job")
    size = _count(task, "size", path, high=MAX_FRAMES)
    width, height = (_count(task, f"original_size/{k}", path, low=1) for k in ("width", "height"))
    tables: list[np.ndarray] = []
    skipped: Counter[str] = Counter()
    counts: Counter[str] = Counter()
    for element in root:
        if element.tag == "track":
            tables.append(_track(element, tax, size, path, skipped, counts))
        elif element.tag not in ("version", "meta"):
            skipped[f"<{element.tag}> elements"] += 1
    warnings = [f"{path}: {n} {what} ignored (not boxes of a track)" for what, n in sorted(skipped.items())]
    warnings += [f"{path}: {n} boxes {what}" for what, n in sorted(counts.items()) if n]
    return _Task(
        np.concatenate(tables) if tables else empty_labels(),
        warnings,
        (task.findtext("name") or None) if task is not None else None,
        size,
        640 if width is None else width,
        480 if height is None else height,
        root.findtext("meta/source") or None,
    )


def _track(
    track: ET.Element, tax: Taxonomy, size: int | None, path: Path, skipped: Counter[str], counts: Counter[str]
) -> np.ndarray:
    """The boxes of one <track>, interpolated over its frames; counts what it held beyond them."""
    track_id = _int(track.get("id"), "track id", path, high=INT32_MAX - 1)
    where = f"track {track_id}"
    label = track.get("label")
    if label not in tax.classes:
        raise DsecmodError(
            f"{where}: label '{label!s:.40}' is not in taxonomy {tax.name}",
            path,
            f"give its taxonomy (labels import --taxonomy) or rename the label to one of {', '.join(tax.classes)}",
        )
    for shape in track:
        if shape.tag != "box":
            skipped[f"<{shape.tag:.40}> shapes"] += 1
    boxes = track.findall("box")
    if not boxes:
        return empty_labels()
    n = len(boxes)
    frames, outside, ids = np.empty(n, np.int64), np.empty(n, bool), np.empty(n, np.int64)
    corners, moving = np.empty((n, 4)), np.ones(n, np.uint8)
    for i, box in enumerate(boxes):
        frames[i] = f = _int(box.get("frame"), f"{where}: box frame", path, high=MAX_FRAMES - 1)
        at = f"{where}, frame {f}"
        if size is not None and f >= size:
            raise DsecmodError(f"{at}: beyond the task's size {size}", path, "fix the frame or the task's <size>")
        outside[i] = _flag(box.get("outside", "0"), f"{at}: outside", path)
        counts["occluded: occlusion is not in the canonical format, dropped"] += _flag(
            box.get("occluded", "0"), f"{at}: occluded", path
        )
        corners[i] = [_float(box.get(k), f"{at}: {k}", path) for k in ("xtl", "ytl", "xbr", "ybr")]
        attributes = {a.get("name"): (a.text or "").strip() for a in box.findall("attribute")}
        if "track_id" in attributes:
            ids[i] = _int(attributes["track_id"], f"{at}: track_id", path, low=-INT32_MAX - 1)
        else:
            ids[i] = track_id + 1
            counts["without a track_id attribute: track_id = the CVAT track id + 1"] += 1
        if "moving" in attributes:
            moving[i] = _flag(attributes["moving"], f"{at}: moving", path)
        else:
            counts["without a moving attribute: moving = 1"] += 1
        for other in sorted(map(str, attributes.keys() - set(KNOWN_ATTRIBUTES))):
            counts[f"with attribute '{other:.40}': not in the canonical format, dropped"] += 1
    order = np.argsort(frames, kind="stable")
    frames, outside, ids, corners, moving = frames[order], outside[order], ids[order], corners[order], moving[order]
    again = np.flatnonzero(frames[1:] == frames[:-1])
    if len(again):
        raise DsecmodError(f"{where}: two boxes at frame {frames[again[0]]}", path, "keep one box a frame")
    frame, drawn, source = _interpolate(frames, corners, outside, size - 1 if size is not None else int(frames[-1]))
    table = empty_labels(len(frame))
    table["frame"], table["track_id"], table["class"], table["moving"] = frame, ids[source], label, moving[source]
    with np.errstate(over="ignore"):  # beyond float32: caught just below as an empty box
        table["x1"], table["y1"], table["x2"], table["y2"] = drawn.T
    empty = ~((table["x2"] > table["x1"]) & (table["y2"] > table["y1"]) & finite_boxes(table))
    if empty.any():
        raise DsecmodError(
            f"{where}, frame {table['frame'][np.argmax(empty)]}: the box needs xbr > xtl and "
            "ybr > ytl (within float32)",
            path,
            "fix that box",
        )
    return table


def _interpolate(
    frames: np.ndarray, boxes: np.ndarray, outside: np.ndarray, stop: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CVAT's track semantics: the visible frames of a track and their boxes, from its boxes sorted by frame.

    The frames from box i up to box i + 1 get the linear interpolation from box i towards box i + 1, unless box i is
    outside; the last box, if not outside, lasts until `stop`. Returns (frame, box, index of the box it came from).
    """
    ends = np.append(frames[1:], stop + 1)
    lengths = np.where(outside, 0, ends - frames)
    source = np.repeat(np.arange(len(frames)), lengths)
    offset = np.arange(len(source)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    towards = np.concatenate([boxes[1:], boxes[-1:]])  # the last box stays as it is
    fraction = offset / (ends - frames)[source]
    return frames[source] + offset, boxes[source] + (towards - boxes)[source] * fraction[:, None], source


def _int(text: str | None, what: str, path: Path, low: int = 0, high: int = INT32_MAX) -> int:
    try:
        value = int(text or "")
    except ValueError:
        raise DsecmodError(f"{what} must be an integer, got {text!r:.40}", path, "fix that value") from None
    if not low <= value <= high:
        raise DsecmodError(f"{what} must be an integer {low}..{high}, got {value}", path, "fix that value")
    return value


def _float(text: str | None, what: str, path: Path) -> float:
    try:
        value = float(text or "")
    except ValueError:
        raise DsecmodError(f"{what} must be a number, got {text!r:.40}", path, "fix that box") from None
    if not math.isfinite(value):
        raise DsecmodError(f"{what} must be a finite number, got {text!r:.40}", path, "fix that box")
    return value


def _flag(text: str, what: str, path: Path) -> int:
    value = {"0": 0, "1": 1, "false": 0, "true": 1}.get(text.strip().lower())
    if value is None:
        raise DsecmodError(f"{what} must be 0/1 or true/false, got {text!r:.40}", path, "fix that value")
    return value


def _count(task: ET.Element | None, tag: str, path: Path, low: int = 0, high: int = INT32_MAX) -> int | None:
    """An integer element of meta/task, None where absent."""
    text = None if task is None else task.findtext(tag)
    return None if text is None or not text.strip() else _int(text.strip(), f"meta <{tag}>", path, low, high)


def _encode(label_set: LabelSet, tax: Taxonomy, path: Path) -> bytes:
    """The CVAT XML of one sequence (see the module docstring)."""
    table = label_set.table
    classes = class_ids(table, label_set, tax, path)
    order = np.lexsort((table["frame"], classes, table["track_id"]))
    t, classes = table[order], classes[order]
    size = max(label_set.meta.n_frames or 0, int(t["frame"].max()) + 1 if len(t) else 0)
    root = ET.Element("annotations")
    ET.SubElement(root, "version").text = "1.1"
    meta = ET.SubElement(root, "meta")
    task = ET.SubElement(meta, "task")
    for tag, text in (
        ("name", label_set.sequence),
        ("size", str(size)),
        ("mode", "interpolation"),
        ("overlap", "0"),
        ("start_frame", "0"),
        ("stop_frame", str(max(size - 1, 0))),
    ):
        ET.SubElement(task, tag).text = text
    labels = ET.SubElement(task, "labels")
    for name, color in zip(tax.classes, tax.colors):
        label = ET.SubElement(labels, "label")
        ET.SubElement(label, "name").text = name
        ET.SubElement(label, "color").text = "#{:02x}{:02x}{:02x}".format(*color)
        ET.SubElement(label, "type").text = "rectangle"
        attributes = ET.SubElement(label, "attributes")
        for attr, mutable, kind, default, values in (
            ("moving", "True", "checkbox", "true", "true"),
            ("track_id", "False", "text", "", ""),
        ):
            element = ET.SubElement(attributes, "attribute")
            for tag, text in (
                ("name", attr),
                ("mutable", mutable),
                ("input_type", kind),
                ("default_value", default),
                ("values", values),
            ):
                ET.SubElement(element, tag).text = text
    original = ET.SubElement(task, "original_size")
    ET.SubElement(original, "width").text = str(label_set.meta.image_width)
    ET.SubElement(original, "height").text = str(label_set.meta.image_height)
    ET.SubElement(meta, "source").text = label_set.meta.source
    frame, track = t["frame"].astype(np.int64), t["track_id"]
    starts = np.ones(len(t), bool)  # the first box of each CVAT track
    starts[1:] = (track[1:] != track[:-1]) | (classes[1:] != classes[:-1])
    again = np.flatnonzero(~starts[1:] & (frame[1:] == frame[:-1]))
    if len(again):
        raise DsecmodError(
            f"sequence {label_set.sequence}: track {track[again[0]]} has two boxes at frame {frame[again[0]]}",
            path,
            "keep one box per track and frame in the labels",
        )
    # outside="1" on the frame after a box unless the next box of its track is on that frame (or the task has ended)
    ended = np.ones(len(t), bool)
    ended[:-1] = starts[1:] | (frame[1:] != frame[:-1] + 1)
    ended &= frame + 1 < size
    corners = np.char.mod("%.2f", np.column_stack([t[k] for k in ("x1", "y1", "x2", "y2")]))
    flags = np.where(t["moving"] == 1, "true", "false")
    bounds = np.append(np.flatnonzero(starts), len(t))
    for number, (first, end) in enumerate(zip(bounds[:-1], bounds[1:])):
        element = ET.SubElement(root, "track", id=str(number), label=tax.classes[classes[first]], source="manual")
        for i in range(first, end):
            box: dict[str, str] = dict(zip(("xtl", "ytl", "xbr", "ybr"), map(str, corners[i].tolist())), z_order="0")
            for f, hidden in [(frame[i], "0")] + ([(frame[i] + 1, "1")] if ended[i] else []):
                shape = ET.SubElement(
                    element, "box", {"frame": str(f), "outside": hidden, "occluded": "0", "keyframe": "1", **box}
                )
                ET.SubElement(shape, "attribute", name="moving").text = str(flags[i])
                ET.SubElement(shape, "attribute", name="track_id").text = str(track[i])
    ET.indent(root)
    data: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return data + b"\n"
