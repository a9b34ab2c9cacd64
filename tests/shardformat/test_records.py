"""The typed labels.json / meta.json records write the bytes the shards have always held (compact JSON, keys
sorted, boxes at 2 decimals, moving as 0/1), read them back to equal records, and a clip's meta is its frames'."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dsecmod.labels.canonical import LABEL_DTYPE
from dsecmod.shardformat.records import ClipLabels, ClipMeta, FrameLabels, FrameMeta, WindowMeta, json_bytes
from dsecmod.shardformat.sample import frame_labels

CLASSES = ("car", "pedestrian", "cyclist")


def table() -> np.ndarray:
    rows = np.zeros(3, LABEL_DTYPE)
    rows["frame"] = [4, 5, 5]
    rows["track_id"] = [1, 2, -1]
    rows["class"] = ["car", "pedestrian", "car"]
    rows["x1"], rows["y1"], rows["x2"], rows["y2"] = [1.005, 10.1, 3.3], [2.0, 20.25, 4.4], [30.3, 40.4, 5.5], 60.6
    rows["moving"] = [1, 0, 1]
    return rows


def legacy_labels(rows: np.ndarray) -> bytes:
    """labels.json as format 2 wrote it before the typed records: the reference bytes."""
    content = {
        "boxes": [[round(float(r[c]), 2) for c in ("x1", "y1", "x2", "y2")] for r in rows],
        "classes": [str(c) for c in rows["class"]],
        "class_ids": [CLASSES.index(str(c)) for c in rows["class"]],
        "track_ids": rows["track_id"].tolist(),
        "moving": rows["moving"].astype(int).tolist(),
    }
    return json.dumps(content, sort_keys=True, separators=(",", ":")).encode()


def frame_meta(frame: int, clip: bool) -> FrameMeta:
    windows = {
        "interval": WindowMeta(frame * 50_000, frame * 50_000 + 50_000, 7 * frame),
        "exposure": WindowMeta(1, 2, 3),
    }
    return FrameMeta(
        "s",
        "train",
        None,
        frame,
        10 * frame,
        10 * frame - 3,
        10 * frame - 1,
        windows,
        "rectified",
        "polarity_histogram",
        clip,
    )


@pytest.mark.parametrize("frame", [4, 5, 6])
def test_frame_labels_write_the_format_2_bytes_and_read_them_back(frame: int) -> None:
    labels = frame_labels(table(), frame, CLASSES)
    rows = table()[table()["frame"] == frame]
    assert labels.to_json() == legacy_labels(rows)
    again = FrameLabels.from_json(memoryview(labels.to_json()))
    assert again == labels and again.to_json() == labels.to_json() and len(again) == len(rows)
    assert again.boxes.shape == (len(rows), 4) and again.moving.dtype == bool


def test_frame_meta_round_trips_with_its_keys() -> None:
    meta = frame_meta(5, True)
    data = meta.to_json()
    content = json.loads(data)
    assert data == json_bytes(content) and b" " not in data
    assert list(content) == sorted(content) and content["windows"]["interval"] == {
        "t0_us": 250000,
        "t1_us": 300000,
        "events": 35,
    }
    assert FrameMeta.from_json(data) == meta
    with pytest.raises(KeyError):
        FrameMeta.from_json(json_bytes({k: v for k, v in content.items() if k != "target"}))
    with pytest.raises(TypeError):
        FrameMeta.from_json(b"[]")


def test_clip_meta_is_its_frames_meta() -> None:
    meta = ClipMeta.of([frame_meta(f, f == 4) for f in (4, 5, 6)])
    assert meta.key_frame == 4 and meta.frames == (4, 5, 6) and meta.t_us == (40, 50, 60)
    assert meta.windows["interval"].events == (28, 35, 42)
    assert meta.to_dict()["windows"]["exposure"] == {"t0_us": [1, 1, 1], "t1_us": [2, 2, 2], "events": [3, 3, 3]}
    assert meta == ClipMeta.of(
        [frame_meta(f, False) for f in (4, 5, 6)]
    )  # the clip flags are the shard's, not the clip's
    labels = ClipLabels.of(np.array([4, 5]), [frame_labels(table(), f, CLASSES) for f in (4, 5)])
    assert labels.frames == (4, 5) and labels == ClipLabels.of(
        [4, 5], [frame_labels(table(), f, CLASSES) for f in (4, 5)]
    )
    assert labels != ClipLabels.of([4, 5], [frame_labels(table(), f, CLASSES) for f in (5, 5)])
