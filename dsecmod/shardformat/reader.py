"""Reading shards: the frame samples of one shard (`iter_frames`), one decoded frame (`decode_frame`), and its clips
assembled from the frames (`iter_clips`), each frame decoded once. A damaged shard is a DsecmodError naming it."""

from __future__ import annotations

import hashlib
import mmap
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import cv2
import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.shardformat.chunks import decode_blosc2
from dsecmod.shardformat.images import RGB_SHAPE, image_codec
from dsecmod.shardformat.records import ClipLabels, ClipMeta, FrameLabels, FrameMeta
from dsecmod.shardformat.sample import LABELS_MEMBER, META_MEMBER, events_member, rgb_member
from dsecmod.shardformat.tar import tar_members

SHARD_FIX = "export again (dsecmod export shards), or fetch the shard again and check it with dsecmod export verify"
DECODE_BLOCK = 16  # clips decoded together: their frames go into one array, and each clip is a view of it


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
    name (sorted), and its labels and meta (as `sample.clip_labels` / `sample.sample_meta` build them)."""

    key: str
    rgb: np.ndarray
    events: dict[str, np.ndarray]
    labels: ClipLabels
    meta: ClipMeta


@dataclass(frozen=True)
class FrameArrays:
    """One frame sample decoded: (480, 640, 3) uint8 RGB, each window's tensor, its labels and meta."""

    rgb: np.ndarray
    events: dict[str, np.ndarray]
    labels: FrameLabels
    meta: FrameMeta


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
        metas = [FrameMeta.from_json(members[META_MEMBER]) for _, members in frames]
        starts = [i for i, meta in enumerate(metas) if meta.clip]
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
        except (KeyError, ValueError, TypeError, RuntimeError, cv2.error) as exc:
            raise DsecmodError(
                f"a frame in {frames[lo][0]}..{frames[hi - 1][0]} cannot be decoded ({type(exc).__name__}: {exc})",
                path,
                SHARD_FIX,
            ) from None
        for s in block:
            k = s - lo
            per_frame = metas[s : s + clip]
            wanted = [per_frame[0].frame + j for j in range(clip)]
            if [m.frame for m in per_frame] != wanted or len({m.sequence for m in per_frame}) != 1:
                raise DsecmodError(
                    f"the clip at {frames[s][0]} is not {clip} consecutive frames of one sequence", path, SHARD_FIX
                )
            yield ClipArrays(
                frames[s][0],
                rgb[k : k + clip],
                {w: t[k : k + clip] for w, t in events.items()},
                ClipLabels.of(wanted, labels[k : k + clip]),
                ClipMeta.of(per_frame),
            )


def _decode(
    frames: list[tuple[str, dict[str, memoryview]]],
    image_format: str,
    windows: dict[str, tuple[tuple[int, ...], np.dtype]],
) -> tuple[np.ndarray, dict[str, np.ndarray], list[FrameLabels]]:
    """The RGB, window tensors and labels of consecutive frame samples, each as one array (frames first)."""
    n = len(frames)
    rgb = np.empty((n, *RGB_SHAPE), np.uint8)
    events = {w: np.empty((n, *shape), dtype) for w, (shape, dtype) in windows.items()}
    labels = []
    codec = image_codec(image_format)
    member = rgb_member(image_format)
    for i, (_, members) in enumerate(frames):
        codec.decode(members[member], rgb[i])
        for w, tensor in events.items():
            decode_blosc2(members[events_member(w)], tensor[i])
        labels.append(FrameLabels.from_json(members[LABELS_MEMBER]))
    for array in (rgb, *events.values()):
        array.flags.writeable = False
    return rgb, events, labels


def decode_frame(members: dict[str, memoryview], layout: dict[str, Any]) -> FrameArrays:
    """One frame sample (`iter_frames`) decoded by index.json's `layout`."""
    rgb, events, labels = _decode([("", members)], layout["rgb"]["format"], _window_specs(layout))
    return FrameArrays(
        rgb[0], {w: t[0] for w, t in events.items()}, labels[0], FrameMeta.from_json(members[META_MEMBER])
    )


def _window_specs(layout: dict[str, Any]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Each window's per-frame (shape, dtype) from index.json's `layout`, by window name (sorted)."""
    return {w: (tuple(spec["shape"]), np.dtype(spec["dtype"])) for w, spec in sorted(layout["events"].items())}
