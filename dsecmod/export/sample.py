"""The shard sample, the one schema of what `dsecmod export shards` writes and every reader (the torch datasets,
`iter_samples`, tools) reads: which rows make a sample, its key, its tar members and their JSON content.

A sample is the K-frame clip starting at its key frame: converted rows r, r+1, ..., r+K-1 of one sequence (frames
consecutive, `key_rows`), keyed `<sequence>/<key frame:06d>` (`sample_key`). Its tar members (docs/export.md), each
named `<key>.<member>`: `rgb_<k>.png|jpg|npy` (aligned RGB of clip frame k; npy: raw (480, 640, 3) uint8 RGB),
`events_<window>.npy` ((K, C, 480, 640) as converted), `labels.json` (`clip_labels`: every box of every clip
frame) and `meta.json` (`sample_meta`: sequence, frames, timestamps, illumination, windows). JSON members are
compact with sorted keys, .npy members version 1.0 (`json_bytes`, `npy_bytes`).
"""

from __future__ import annotations

import io
import json
import math
import mmap
from collections.abc import Iterator
from functools import lru_cache
from pathlib import Path
from typing import Any, BinaryIO

import cv2
import numpy as np
from numpy.typing import DTypeLike

from dsecmod.converted import ConvertedSequence
from dsecmod.errors import DsecmodError
from dsecmod.export.tar import tar_members
from dsecmod.labels.taxonomy import load_taxonomy

DEFAULT_CLIP = 3  # RENet's K
IMAGE_FORMATS = ("png", "jpg", "npy")  # of the rgb_<k> members
RGB_PREFIX, EVENTS_PREFIX = "rgb_", "events_"
LABELS_MEMBER = "labels.json"
META_MEMBER = "meta.json"


def rgb_member(k: int | str, image_format: str) -> str:
    """The member of clip frame k's RGB (k may be a placeholder such as "<k>", for the manifest)."""
    return f"{RGB_PREFIX}{k}.{image_format}"


def events_member(window: str) -> str:
    return f"{EVENTS_PREFIX}{window}.npy"


def clip_members(sample: dict[str, Any]) -> tuple[list[np.ndarray], dict[str, np.ndarray]]:
    """From a decoded sample (`iter_samples`' dict): its RGB frames in clip order and its event windows by name,
    sorted."""
    rgb = sorted((m for m in sample if m.startswith(RGB_PREFIX)), key=lambda m: int(m[len(RGB_PREFIX):].split(".")[0]))
    events = {m[len(EVENTS_PREFIX):-len(".npy")]: sample[m] for m in sorted(sample) if m.startswith(EVENTS_PREFIX)}
    return [sample[m] for m in rgb], events


def sample_layout(clip: int, image_format: str, windows: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """index.json's `sample`: the layout above, for readers without dsecmod; `windows` maps each window to the
    dtype and shape of its member."""
    return {
        "key": "<sequence>/<key frame:06d>",
        "clip": clip,
        "key_frame": "the first frame of the clip: clip frames are key frame + 0..K-1 (consecutive)",
        "members": [rgb_member("<k>", image_format)] + [events_member(w) for w in windows]
                   + [LABELS_MEMBER, META_MEMBER],
        "rgb": {"shape": [480, 640, 3], "channel_order": "RGB when decoded", "format": image_format},
        "events": windows,
    }


def key_rows(frames: np.ndarray, clip: int, stride: int) -> np.ndarray:
    """Rows starting a clip of `clip` consecutive frames, every `stride`-th row."""
    starts = np.arange(0, len(frames) - clip + 1, stride)
    rows: np.ndarray = starts[frames[starts + clip - 1] - frames[starts] == clip - 1]
    return rows


def sample_key(sequence: str, frame: int) -> str:
    return f"{sequence}/{frame:06d}"


def npy_size(shape: tuple[int, ...] | list[int], dtype: DTypeLike) -> int:
    """Bytes of `npy_bytes` for an array of this shape and dtype: the data and the 128-byte version 1.0 header
    (numpy pads it to 64-byte alignment; 128 for the shapes written here)."""
    return int(np.prod(shape)) * np.dtype(dtype).itemsize + 128


def npy_bytes(array: np.ndarray) -> bytes:
    """A .npy member: version 1.0, C order, no pickles."""
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.ascontiguousarray(array), version=(1, 0), allow_pickle=False)
    return buffer.getvalue()


def json_bytes(content: dict[str, Any]) -> bytes:
    """A .json member: compact, keys sorted."""
    return json.dumps(content, sort_keys=True, separators=(",", ":")).encode()


def clip_labels(table: np.ndarray, frames: np.ndarray, taxonomy: str) -> dict[str, list[Any]]:
    """labels.json: per clip frame, lists of boxes [x1, y1, x2, y2], classes, class ids, track ids, moving flags."""
    classes = load_taxonomy(taxonomy).classes
    out: dict[str, list[Any]] = {"frames": frames.tolist(), "boxes": [], "classes": [], "class_ids": [], "track_ids": [],
                            "moving": []}
    lo, hi = np.searchsorted(table["frame"], frames), np.searchsorted(table["frame"], frames, side="right")
    for a, b in zip(lo, hi):
        rows = table[a:b]
        out["boxes"].append([[round(float(r[c]), 2) for c in ("x1", "y1", "x2", "y2")] for r in rows])
        out["classes"].append([str(c) for c in rows["class"]])
        out["class_ids"].append([classes.index(str(c)) for c in rows["class"]])
        out["track_ids"].append(rows["track_id"].tolist())
        out["moving"].append(rows["moving"].astype(int).tolist())
    return out


def sample_meta(seq: ConvertedSequence, split: str, rows: np.ndarray, windows: tuple[str, ...]) -> dict[str, Any]:
    """meta.json: the sequence, split, illumination, frames and their times, each window's bounds and counts."""
    fr = seq.frames
    return {
        "sequence": seq.name, "split": split, "illumination": seq.illumination, "key_frame": int(fr.frame[rows[0]]),
        "frames": fr.frame[rows].tolist(), "t_us": fr.t_us[rows].tolist(),
        "exposure_start_us": fr.exposure_start_us[rows].tolist(), "exposure_end_us": fr.exposure_end_us[rows].tolist(),
        "windows": {w: {"t0_us": fr.window_t0_us[w][rows].tolist(), "t1_us": fr.window_t1_us[w][rows].tolist(),
                        "events": fr.window_events[w][rows].tolist()} for w in windows},
        "target": seq.target, "representation": seq.meta.representation,
    }


def iter_samples(path: str | Path) -> Iterator[dict[str, Any]]:
    """The samples of one shard, from its memory-mapped bytes (`tar_members`) with numpy + OpenCV: {"__key__",
    member name -> decoded value} (RGB as (480, 640, 3) uint8 RGB, .npy as arrays, .json as dicts). A damaged
    shard is a DsecmodError naming it."""
    path = Path(path)
    fix = "export again (dsecmod export shards), or fetch the shard again and check it with dsecmod export verify"
    sample: dict[str, Any] = {}
    try:
        with open(path, "rb") as file:
            data = mapped(file)
        for name, start, size in tar_members(data):
            key, _, member = name.partition(".")
            if sample and sample["__key__"] != key:
                yield sample
                sample = {}
            sample["__key__"] = key
            sample[member] = decode_member(member, data[start:start + size])
    except (EOFError, ValueError, OSError) as exc:
        raise DsecmodError(f"shard is damaged or truncated ({type(exc).__name__}: {exc})", path, fix) from None
    if sample:
        yield sample


def mapped(file: BinaryIO) -> memoryview:
    """The file's bytes, memory-mapped read-only: members are then slices of the page cache, with no read into a
    fresh buffer (at ~6 MB a sample, that copy and its page faults cost ~1 ms)."""
    return memoryview(mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ))


@lru_cache(maxsize=64)
def npy_header(header: bytes) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran order, dtype) of a .npy header (magic to the end of its dict). Cached: the members of a
    split share a few headers, and numpy parses each with `ast.literal_eval` (~0.2 ms a sample)."""
    stream = io.BytesIO(header)
    version = np.lib.format.read_magic(stream)
    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran, dtype = read(stream)
    if dtype.hasobject:
        raise ValueError("a .npy member holds Python objects")
    return shape, fortran, dtype


def read_npy(data: bytes | memoryview) -> np.ndarray:
    """A .npy file's array over its bytes, without a copy (read-only): the events of a sample are megabytes."""
    length_bytes = 2 if data[6] == 1 else 4  # the format's major version: 1 has a 2-byte header length, 2 and 3 four
    start = 8 + length_bytes + int.from_bytes(data[8:8 + length_bytes], "little")
    shape, fortran, dtype = npy_header(bytes(data[:start]))
    array = np.frombuffer(data, dtype, math.prod(shape), start)
    return array.reshape(shape[::-1]).T if fortran else array.reshape(shape)


def decode_member(name: str, data: bytes | memoryview) -> object:
    """One member's value by its extension: png/jpg -> RGB array, npy -> array, json -> dict, else the bytes."""
    if name.endswith((".png", ".jpg")):
        rgb = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)  # the decoder writes RGB itself
        if rgb is None:
            raise ValueError(f"member {name} is not a decodable image")
        return rgb
    if name.endswith(".npy"):
        return read_npy(data)
    if name.endswith(".json"):
        return json.loads(bytes(data))
    return bytes(data)

