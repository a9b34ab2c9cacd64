"""The converted-sequence reader: rows, frames, windows, RGB and labels as convert wrote them."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from dsecmod.converted import ConvertedSequence, find_converted
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.labels.canonical import read_labels_or_empty


def test_reads_what_convert_wrote(converted_root: Path, synth_day: Path) -> None:
    seq = ConvertedSequence.open(converted_root / "synth_day")
    timing = Sequence(synth_day).frame_timing
    assert seq.name == "synth_day" and seq.illumination == "day" and seq.target == "rectified"
    assert seq.window_names == ("exposure", "exposure2x", "interval")
    assert seq.n_frames == timing.n_frames
    np.testing.assert_array_equal(seq.frames.t_us, timing.timestamps_us)
    np.testing.assert_array_equal(seq.frames.window_t1_us["interval"], timing.exposure_end_us)
    assert seq.rgb(3).shape == (480, 640, 3) and seq.rgb_path(3).name == "000003.png"
    windows = seq.windows(3)
    assert set(windows) == set(seq.window_names) and windows["interval"].shape == (2, 480, 640)
    # nested windows: the interval holds at least the exposure's events
    assert windows["interval"].astype(int).sum() >= windows["exposure"].astype(int).sum()
    table, meta = read_labels_or_empty(seq.folder)
    assert len(table) and meta is not None and meta.sequence == "synth_day"
    assert seq.row_of(5) == 5


def test_find_converted(converted_root: Path) -> None:
    assert [s.name for s in find_converted(converted_root)] == ["synth_day", "synth_night"]
    assert [s.name for s in find_converted(converted_root / "synth_night")] == ["synth_night"]
    assert find_converted(converted_root / "synth_night")[0].illumination == "night"


def test_not_converted_is_a_clear_error(tmp_path: Path, converted_root: Path) -> None:
    with pytest.raises(DsecmodError, match="no converted sequences"):
        find_converted(tmp_path)
    broken = tmp_path / "broken"
    shutil.copytree(converted_root / "synth_night", broken)
    (broken / "events.h5").unlink()
    with pytest.raises(DsecmodError, match="lacks events.h5"):
        ConvertedSequence.open(broken)
    with pytest.raises(DsecmodError, match="frame 999 was not converted"):
        ConvertedSequence.open(converted_root / "synth_night").row_of(999)
