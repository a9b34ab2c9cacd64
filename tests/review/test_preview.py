"""`dsecmod preview`: contact sheets and an MP4, with the boxes drawn where the labels are."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from dsecmod.commands import main
from dsecmod.converted import ConvertedSequence
from dsecmod.dsec.images import read_rgb
from dsecmod.labels.canonical import read_labels_or_empty
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.review.preview import ROWS_PER_SHEET, TILE_SCALE


def test_sheets_and_video(converted_root: Path, tmp_path: Path) -> None:
    night = converted_root / "synth_night"
    seq = ConvertedSequence.open(night)
    assert main(["preview", str(night), "--out", str(tmp_path), "--every", "2", "--quiet"]) == 0
    shown = len(range(0, seq.n_frames, 2))
    sheets = sorted(tmp_path.glob("sheet_*.png"))
    assert len(sheets) == -(-shown // ROWS_PER_SHEET)
    tile_w, tile_h = int(640 * TILE_SCALE), int(480 * TILE_SCALE)
    first = read_rgb(sheets[0])
    assert first.shape == (ROWS_PER_SHEET * tile_h, (1 + len(seq.window_names)) * tile_w, 3)
    # a moving box of the first frame is drawn in its class colour on the RGB tile and on every window tile
    table, _ = read_labels_or_empty(seq.folder)
    box = table[(table["frame"] == 0) & (table["moving"] == 1)][0]
    color = np.array(load_taxonomy().colors[load_taxonomy().class_id(str(box["class"]))])
    y = int(round((box["y1"] + box["y2"]) / 2 * TILE_SCALE))
    x = int(round(box["x1"] * TILE_SCALE))
    for tile in range(1 + len(seq.window_names)):
        edge = first[y, tile * tile_w + x - 1 : tile * tile_w + x + 2].astype(int)
        assert np.abs(edge - color).sum(axis=1).min() < 60, tile
    video = cv2.VideoCapture(str(tmp_path / "synth_night.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == seq.n_frames
    assert (int(video.get(cv2.CAP_PROP_FRAME_WIDTH)), int(video.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (1280, 480)
    assert not list(tmp_path.glob("*.partial.mp4"))


def test_every_must_be_positive(converted_root: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["preview", str(converted_root / "synth_night"), "--out", str(tmp_path), "--every", "0"]) == 1
    assert "--every 0" in capsys.readouterr().err
