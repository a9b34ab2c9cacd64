"""The shard sample, the one schema of what `dsecmod export shards` writes and every reader (the torch datasets,
`iter_frames` / `iter_clips`, tools) reads: which rows make a clip, its key, the tar members of a frame and their
content, and how clips are assembled from frames.

Each frame is stored once, as one WebDataset sample keyed `<sequence>/<frame:06d>` (`sample_key`). Its members
(docs/export.md), each named `<key>.<member>`: `rgb.<format>` (the aligned RGB), `events_<window>.blosc2` (each
window's converted tensor, (C, 480, 640)), `labels.json` (`frame_labels`: the frame's boxes) and `meta.json`
(`frame_meta`: sequence, frame, timestamps, window bounds, and `clip`: whether a clip starts here). A clip is
the K frames starting at a frame whose `clip` is true: converted rows r, ..., r+K-1 of one sequence (frames
consecutive, `key_rows`), all in the same shard (a shard repeats the K-1 frames after its last clip start), keyed
by its first frame. `clip_labels` and `clip_meta` build a clip's labels and meta from its frames' for the shards
and for `ConvertedClips` alike, so both give the same clip. Compressed members are Blosc2 chunks (LZ4HC level 9,
no filter; the windows level 7): the codec that decoded fastest at a tenth of the raw bytes
(tools/bench/bench_codecs.py).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import mmap
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, BinaryIO

import blosc2
import cv2
import numpy as np
from numpy.typing import DTypeLike

from dsecmod.converted import ConvertedSequence
from dsecmod.errors import DsecmodError
from dsecmod.export.tar import tar_members
from dsecmod.labels.taxonomy import load_taxonomy

DEFAULT_CLIP = 3  # RENet's K
IMAGE_FORMATS = ("blosc2", "png", "jpg", "npy")  # of the rgb member; blosc2 (lossless) is the default
RGB_SHAPE = (480, 640, 3)
RGB_PREFIX, EVENTS_PREFIX = "rgb.", "events_"
BLOSC2 = "blosc2"
LABELS_MEMBER = "labels.json"
META_MEMBER = "meta.json"
SHARD_FIX = "export again (dsecmod export shards), or fetch the shard again and check it with dsecmod export verify"
# Blosc2 parameters (bench_codecs.py): LZ4HC-7 decodes the three windows of a frame in 0.3-0.45 ms. Bit shuffle
# (session 8's choice) saved 0-16 % of their bytes but doubled their decode time, the loader's cost; level 9 saves
# another 4-8 % but encodes 3x slower (110 ms a frame)
_EVENTS_CODEC = {"codec": blosc2.Codec.LZ4HC, "clevel": 7, "filters": [blosc2.Filter.NOFILTER], "typesize": 1}
_RGB_CODEC = {"codec": blosc2.Codec.LZ4HC, "clevel": 9, "filters": [blosc2.Filter.NOFILTER], "typesize": 1}


def rgb_member(image_format: str) -> str:
    return f"{RGB_PREFIX}{image_format}"


def events_member(window: str) -> str:
    return f"{EVENTS_PREFIX}{window}.{BLOSC2}"


def sample_layout(clip: int, image_format: str, windows: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """index.json's `sample`: the layout above, for readers without dsecmod; `windows` maps each window to the
    dtype and shape of one frame's tensor."""
    return {
        "key": "<sequence>/<frame:06d>: one sample a frame, each frame once",
        "clip": clip,
        "clips": "a clip is the K consecutive frames starting at a frame whose meta.json has clip = true; they are "
        "the next K samples of the same shard, and the clip's key is its first frame's",
        "members": [rgb_member(image_format)] + [events_member(w) for w in windows] + [LABELS_MEMBER, META_MEMBER],
        "rgb": {
            "shape": list(RGB_SHAPE),
            "dtype": "uint8",
            "channel_order": "RGB when decoded",
            "format": image_format,
        },
        "events": windows,
        "blosc2": "a Blosc2 chunk (blosc2.compress2); decode with np.frombuffer(blosc2.decompress2(data), dtype)"
        ".reshape(shape)",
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


def events_bytes(tensor: np.ndarray) -> bytes:
    """An `events_<window>.blosc2` member: one frame's window tensor as a Blosc2 chunk."""
    data: bytes = blosc2.compress2(np.ascontiguousarray(tensor), **_EVENTS_CODEC, nthreads=1)
    return data


def rgb_blosc2_bytes(rgb: np.ndarray) -> bytes:
    """An `rgb.blosc2` member: the (480, 640, 3) uint8 RGB pixels as a Blosc2 chunk."""
    data: bytes = blosc2.compress2(np.ascontiguousarray(rgb), **_RGB_CODEC, nthreads=1)
    return data


def json_bytes(content: dict[str, Any]) -> bytes:
    """A .json member: compact, keys sorted."""
    return json.dumps(content, sort_keys=True, separators=(",", ":")).encode()


def frame_labels(table: np.ndarray, frame: int, classes: tuple[str, ...]) -> dict[str, list[Any]]:
    """labels.json of one frame: its boxes [x1, y1, x2, y2] (2 decimals), classes, class ids, track ids, moving
    flags (`table` sorted by frame; `classes` the taxonomy's)."""
    rows = table[np.searchsorted(table["frame"], frame) : np.searchsorted(table["frame"], frame, side="right")]
    return {
        "boxes": [[round(float(r[c]), 2) for c in ("x1", "y1", "x2", "y2")] for r in rows],
        "classes": [str(c) for c in rows["class"]],
        "class_ids": [classes.index(str(c)) for c in rows["class"]],
        "track_ids": rows["track_id"].tolist(),
        "moving": rows["moving"].astype(int).tolist(),
    }


def clip_labels(table: np.ndarray, frames: np.ndarray, taxonomy: str) -> dict[str, list[Any]]:
    """A clip's labels: `frames` and, per clip frame, the lists of `frame_labels`."""
    classes = load_taxonomy(taxonomy).classes
    return merge_labels([int(f) for f in frames], [frame_labels(table, int(f), classes) for f in frames])


def merge_labels(frames: list[int], per_frame: list[dict[str, list[Any]]]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {"frames": frames}
    for name in ("boxes", "classes", "class_ids", "track_ids", "moving"):
        out[name] = [labels[name] for labels in per_frame]
    return out


FRAME_SCALARS = ("t_us", "exposure_start_us", "exposure_end_us")
WINDOW_SCALARS = ("t0_us", "t1_us", "events")


def frame_meta(seq: ConvertedSequence, split: str, row: int, windows: tuple[str, ...], clip: bool) -> dict[str, Any]:
    """meta.json of one frame: the sequence, split, illumination, frame and its times, each window's bounds and
    event count, and `clip`: whether a clip starts at this frame in this shard."""
    fr = seq.frames
    return {
        "sequence": seq.name,
        "split": split,
        "illumination": seq.illumination,
        "frame": int(fr.frame[row]),
        "t_us": int(fr.t_us[row]),
        "exposure_start_us": int(fr.exposure_start_us[row]),
        "exposure_end_us": int(fr.exposure_end_us[row]),
        "windows": {
            w: {
                "t0_us": int(fr.window_t0_us[w][row]),
                "t1_us": int(fr.window_t1_us[w][row]),
                "events": int(fr.window_events[w][row]),
            }
            for w in windows
        },
        "target": seq.target,
        "representation": seq.meta.representation,
        "clip": clip,
    }


def clip_meta(per_frame: list[dict[str, Any]]) -> dict[str, Any]:
    """A clip's meta from its frames' meta.json: sequence, split, illumination, key_frame, frames, times and window
    bounds as lists (one value a clip frame), target, representation."""
    first = per_frame[0]
    return {
        "sequence": first["sequence"],
        "split": first["split"],
        "illumination": first["illumination"],
        "key_frame": first["frame"],
        "frames": [m["frame"] for m in per_frame],
        **{name: [m[name] for m in per_frame] for name in FRAME_SCALARS},
        "windows": {
            w: {name: [m["windows"][w][name] for m in per_frame] for name in WINDOW_SCALARS} for w in first["windows"]
        },
        "target": first["target"],
        "representation": first["representation"],
    }


def sample_meta(seq: ConvertedSequence, split: str, rows: np.ndarray, windows: tuple[str, ...]) -> dict[str, Any]:
    """A clip's meta straight from a converted sequence (`ConvertedClips`), as the shards' reader builds it."""
    return clip_meta([frame_meta(seq, split, int(r), windows, k == 0) for k, r in enumerate(rows)])


# --- reading ------------------------------------------------------------------------------------------------------


def mapped(file: BinaryIO) -> memoryview:
    """The file's bytes, memory-mapped read-only: members are then slices of the page cache, with no read into a
    fresh buffer."""
    return memoryview(mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ))


def iter_frames(path: str | Path, sha256: str | None = None) -> Iterator[tuple[str, dict[str, memoryview]]]:
    """(key, {member: its bytes}) of each frame sample of one shard, the bytes slices of the memory-mapped file.
    With `sha256` (index.json's), the shard is checked against it first: Blosc2 chunks carry no checksum, so a
    flipped byte would otherwise decode to wrong values unnoticed. A damaged shard is a DsecmodError naming it."""
    path = Path(path)
    sample: dict[str, memoryview] = {}
    key = ""
    try:
        with open(path, "rb") as file:
            data = mapped(file)
        if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
            raise DsecmodError("shard differs from index.json (sha256): it changed after the export", path, SHARD_FIX)
        for name, start, size in tar_members(data):
            here, _, member = name.partition(".")
            if sample and here != key:
                yield key, sample
                sample = {}
            key = here
            sample[member] = data[start : start + size]
    except (EOFError, ValueError, OSError) as exc:
        raise DsecmodError(f"shard is damaged or truncated ({type(exc).__name__}: {exc})", path, SHARD_FIX) from None
    if sample:
        yield key, sample


@dataclass(frozen=True)
class ClipArrays:
    """One clip as the shards hold it: its key, RGB (K, 480, 640, 3), window tensors (K, C, 480, 640) by window
    name (sorted), and the labels and meta built by `clip_labels` / `clip_meta`."""

    key: str
    rgb: np.ndarray
    events: dict[str, np.ndarray]
    labels: dict[str, list[Any]]
    meta: dict[str, Any]


DECODE_BLOCK = 16  # clips decoded together: their frames go into one array, and each clip is a view of it


def iter_clips(path: str | Path, layout: dict[str, Any], sha256: str | None = None) -> Iterator[ClipArrays]:
    """The clips of one shard (index.json's `layout`), in shard order, the shard checked against `sha256` where
    given. Each frame is decoded once, into an array that holds a block of clips' frames; a clip's arrays are views
    of it (read-only)."""
    path = Path(path)
    clip = int(layout["clip"])
    image_format = layout["rgb"]["format"]
    windows = _window_specs(layout)
    frames = list(iter_frames(path, sha256))
    try:
        metas = [json.loads(bytes(members[META_MEMBER])) for _, members in frames]
        starts = [i for i, meta in enumerate(metas) if meta["clip"]]
    except (KeyError, ValueError, TypeError) as exc:
        raise DsecmodError(
            f"a frame's meta.json is missing or unreadable ({type(exc).__name__}: {exc})", path, SHARD_FIX
        ) from None
    for b in range(0, len(starts), DECODE_BLOCK):
        block = starts[b : b + DECODE_BLOCK]
        lo, hi = block[0], block[-1] + clip
        if hi > len(frames):
            raise DsecmodError(
                f"the clip at {frames[block[-1]][0]} has fewer than {clip} frames in the shard", path, SHARD_FIX
            )
        try:
            rgb, events, labels = _decode(frames[lo:hi], image_format, windows)
        except (KeyError, ValueError, RuntimeError, cv2.error) as exc:
            raise DsecmodError(
                f"a frame in {frames[lo][0]}..{frames[hi - 1][0]} cannot be decoded ({type(exc).__name__}: {exc})",
                path,
                SHARD_FIX,
            ) from None
        for s in block:
            k = s - lo
            per_frame = metas[s : s + clip]
            wanted = [per_frame[0]["frame"] + j for j in range(clip)]
            if [m["frame"] for m in per_frame] != wanted or len({m["sequence"] for m in per_frame}) != 1:
                raise DsecmodError(
                    f"the clip at {frames[s][0]} is not {clip} consecutive frames of one sequence", path, SHARD_FIX
                )
            yield ClipArrays(
                frames[s][0],
                rgb[k : k + clip],
                {w: t[k : k + clip] for w, t in events.items()},
                merge_labels(wanted, labels[k : k + clip]),
                clip_meta(per_frame),
            )


def _decode(
    frames: list[tuple[str, dict[str, memoryview]]],
    image_format: str,
    windows: dict[str, tuple[tuple[int, ...], np.dtype]],
) -> tuple[np.ndarray, dict[str, np.ndarray], list[dict[str, list[Any]]]]:
    """The RGB, window tensors and labels of consecutive frame samples, each as one array (frames first)."""
    n = len(frames)
    rgb = np.empty((n, *RGB_SHAPE), np.uint8)
    events = {w: np.empty((n, *shape), dtype) for w, (shape, dtype) in windows.items()}
    labels = []
    for i, (_, members) in enumerate(frames):
        _decode_rgb(members[rgb_member(image_format)], image_format, rgb[i])
        for w, tensor in events.items():
            _decode_blosc2(members[events_member(w)], tensor[i])
        labels.append(json.loads(bytes(members[LABELS_MEMBER])))
    for array in (rgb, *events.values()):
        array.flags.writeable = False
    return rgb, events, labels


def decode_frame(members: dict[str, memoryview], layout: dict[str, Any]) -> dict[str, Any]:
    """One frame sample (`iter_frames`) decoded by index.json's `layout`: {"rgb": (480, 640, 3) uint8 RGB, "events":
    {window: tensor}, "labels": dict, "meta": dict}."""
    rgb, events, labels = _decode([("", members)], layout["rgb"]["format"], _window_specs(layout))
    return {
        "rgb": rgb[0],
        "events": {w: t[0] for w, t in events.items()},
        "labels": labels[0],
        "meta": json.loads(bytes(members[META_MEMBER])),
    }


def _window_specs(layout: dict[str, Any]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Each window's per-frame (shape, dtype) from index.json's `layout`, by window name (sorted)."""
    return {w: (tuple(spec["shape"]), np.dtype(spec["dtype"])) for w, spec in sorted(layout["events"].items())}


def _decode_blosc2(data: memoryview, out: np.ndarray) -> None:
    size = blosc2.get_cbuffer_sizes(data)[0]
    if size != out.nbytes:
        raise ValueError(f"a Blosc2 member of {size} bytes, not {out.nbytes}")
    blosc2.decompress2(data, dst=out, nthreads=1)  # one thread: a loader's workers are the parallelism (Blosc2's
    # default, a thread per core in every worker, oversubscribes the cores: ~15 % of bench_loader's 2-worker rate)


def _decode_rgb(data: memoryview, image_format: str, out: np.ndarray) -> None:
    if image_format == BLOSC2:
        _decode_blosc2(data, out)
    elif image_format == "npy":
        out[...] = read_npy(data)
    else:
        out[...] = decode_image_member(data)


def decode_image_member(data: bytes | memoryview) -> np.ndarray:
    rgb = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)  # the decoder writes RGB itself
    if rgb is None:
        raise ValueError("an image member is not a decodable image")
    return rgb


@lru_cache(maxsize=64)
def npy_header(header: bytes) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran order, dtype) of a .npy header (magic to the end of its dict). Cached: the members of a
    split share a few headers, and numpy parses each with `ast.literal_eval`."""
    stream = io.BytesIO(header)
    version = np.lib.format.read_magic(stream)
    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran, dtype = read(stream)
    if dtype.hasobject:
        raise ValueError("a .npy member holds Python objects")
    return shape, fortran, dtype


def read_npy(data: bytes | memoryview) -> np.ndarray:
    """A .npy file's array over its bytes, without a copy (read-only)."""
    length_bytes = 2 if data[6] == 1 else 4  # the format's major version: 1 has a 2-byte header length, 2 and 3 four
    start = 8 + length_bytes + int.from_bytes(data[8 : 8 + length_bytes], "little")
    shape, fortran, dtype = npy_header(bytes(data[:start]))
    array = np.frombuffer(data, dtype, math.prod(shape), start)
    return array.reshape(shape[::-1]).T if fortran else array.reshape(shape)
