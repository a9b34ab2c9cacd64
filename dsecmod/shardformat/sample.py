"""The shard sample: which rows make a clip, its key, the tar members of a frame and their content, and how a
clip's labels and meta are built from its frames'.

Each frame is stored once, as one WebDataset sample keyed `<sequence>/<frame:06d>` (`sample_key`). Its members
(docs/export.md), each named `<key>.<member>`: `rgb.<format>` (the aligned RGB, `images.IMAGE_CODECS`),
`events_<window>.blosc2` (each window's converted tensor, (C, 480, 640)), `labels.json` (`frame_labels`: the
frame's boxes) and `meta.json` (`frame_meta`: sequence, frame, timestamps, window bounds, and `clip`: whether a clip
starts here). A clip is the K frames starting at a frame whose `clip` is true: converted rows r, ..., r+K-1 of one
sequence (frames consecutive, `key_rows`), all in the same shard (a shard repeats the K-1 frames after its last
clip start), keyed by its first frame. `clip_labels` and `sample_meta` build a clip's labels and meta from a
converted sequence as the shards' reader (`reader.iter_clips`) builds them from its frames', so the shards and
`ConvertedClips` give the same clip.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dsecmod.converted import ConvertedSequence
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.shardformat.images import RGB_SHAPE, image_codec
from dsecmod.shardformat.records import ClipLabels, ClipMeta, FrameLabels, FrameMeta, WindowMeta

DEFAULT_CLIP = 3  # RENet's K
RGB_PREFIX, EVENTS_PREFIX = "rgb.", "events_"
BLOSC2 = "blosc2"
LABELS_MEMBER = "labels.json"
META_MEMBER = "meta.json"


def rgb_member(image_format: str) -> str:
    """The rgb member's name for `--image-format image_format`: `rgb.<extension>`."""
    return f"{RGB_PREFIX}{image_codec(image_format).extension}"


def events_member(window: str) -> str:
    """The member name of one event window's tensor: `events_<window>.blosc2`."""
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
    """The WebDataset key of a frame sample (and of the clip it starts): `<sequence>/<frame:06d>`."""
    return f"{sequence}/{frame:06d}"


def frame_labels(table: np.ndarray, frame: int, classes: tuple[str, ...]) -> FrameLabels:
    """labels.json of one frame: its boxes [x1, y1, x2, y2] (2 decimals), classes, class ids, track ids, moving
    flags (`table` sorted by frame; `classes` the taxonomy's)."""
    rows = table[np.searchsorted(table["frame"], frame) : np.searchsorted(table["frame"], frame, side="right")]
    return FrameLabels.from_table(rows, classes)


def clip_labels(table: np.ndarray, frames: np.ndarray, taxonomy: str) -> ClipLabels:
    """A clip's labels: `frames` and, per clip frame, its `frame_labels`."""
    classes = load_taxonomy(taxonomy).classes
    return ClipLabels.of([int(f) for f in frames], [frame_labels(table, int(f), classes) for f in frames])


def frame_meta(seq: ConvertedSequence, split: str, row: int, windows: tuple[str, ...], clip: bool) -> FrameMeta:
    """meta.json of one frame: the sequence, split, illumination, frame and its times, each window's bounds and
    event count, and `clip`: whether a clip starts at this frame in this shard."""
    fr = seq.frames
    return FrameMeta(
        sequence=seq.name,
        split=split,
        illumination=seq.illumination,
        frame=int(fr.frame[row]),
        t_us=int(fr.t_us[row]),
        exposure_start_us=int(fr.exposure_start_us[row]),
        exposure_end_us=int(fr.exposure_end_us[row]),
        windows={
            w: WindowMeta(int(fr.window_t0_us[w][row]), int(fr.window_t1_us[w][row]), int(fr.window_events[w][row]))
            for w in windows
        },
        target=seq.target,
        representation=seq.meta.representation,
        clip=clip,
    )


def sample_meta(seq: ConvertedSequence, split: str, rows: np.ndarray, windows: tuple[str, ...]) -> ClipMeta:
    """A clip's meta straight from a converted sequence (`ConvertedClips`), as the shards' reader builds it."""
    return ClipMeta.of([frame_meta(seq, split, int(r), windows, k == 0) for k, r in enumerate(rows)])
