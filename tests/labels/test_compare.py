"""labels/compare.py and `dsecmod labels compare`: tracks matched by spatio-temporal IoU, the rest counted."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from dsecmod.labels.canonical import LABEL_DTYPE, LabelsMeta, write_labels
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.compare import compare, compare_sequence


def track(tid: int, frames: range, x: float, cls: str = "car", moving: int = 1) -> np.ndarray:
    rows = np.zeros(len(frames), LABEL_DTYPE)
    rows["frame"], rows["track_id"], rows["class"], rows["moving"] = list(frames), tid, cls, moving
    rows["x1"], rows["y1"], rows["x2"], rows["y2"] = x, 100, x + 40, 140
    return rows


def test_tracks_match_by_spatio_temporal_iou() -> None:
    a = np.concatenate([track(1, range(20), 10), track(2, range(20), 200), track(3, range(20), 400)])
    b = np.concatenate(
        [
            track(7, range(20), 12, moving=0),  # same object, flag differs
            track(8, range(10, 30), 200, cls="truck"),  # half the frames: ST-IoU 1/3
            track(9, range(20), 600),
        ]
    )  # nothing in A there
    result = compare_sequence("s", a, b)
    pairs = {(p.track_a, p.track_b): p for p in result.matched}
    assert set(pairs) == {(1, 7), (2, 8)}
    assert 0.85 < pairs[(1, 7)].st_iou < 0.95 and abs(pairs[(2, 8)].st_iou - 1 / 3) < 1e-3
    assert result.only_a == [3] and result.only_b == [9]
    assert result.boxes_matched == 20 + 10 and result.boxes_moving_agree == 10  # track 1's flags all differ
    assert result.tracks_moving_agree == 1 and result.tracks_class_agree == 1
    assert compare_sequence("s", a, b, min_st_iou=0.5).matched[0].track_b == 7  # 2 ~ 8 falls below


def test_compare_command(tmp_path: Path) -> None:
    for name, table in (("a", track(1, range(30), 10)), ("b", track(5, range(30), 11, moving=0))):
        write_labels(tmp_path / name / "seq", table, LabelsMeta(sequence="seq", source="test"))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "dsecmod",
            "labels",
            "compare",
            str(tmp_path / "a"),
            str(tmp_path / "b"),
            "--json",
            str(tmp_path / "c.json"),
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert "1 matched tracks" in done.stdout and "moving flag agrees on 0.0% of the matched boxes" in done.stdout
    report = json.loads((tmp_path / "c.json").read_text())
    assert report["report"] == "dsecmod labels compare" and report["sequences"][0]["matched"][0]["track_b"] == 5
    sets = {"seq": LabelSet("seq", track(1, range(3), 0), LabelsMeta(sequence="seq", source="t"))}
    assert compare(sets, {}).only_in_a == ["seq"]
