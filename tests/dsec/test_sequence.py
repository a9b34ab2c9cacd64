"""Sequence folders: both layouts, the summary and its problems, `dsecmod info`."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from dsecmod.commands import main
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError


def test_summary_of_a_synthetic_sequence(synth_day: Path) -> None:
    s = Sequence(synth_day).summary()
    assert s.problems == ()
    assert s.n_frames == s.n_images == 23
    assert 1.1 < s.duration_s < 1.3
    assert 1.0 < s.event_rate_mev_s < 20.0
    lo, med, hi = s.exposure_ms
    assert 0.5 <= lo <= med <= hi < 5.0
    assert s.n_boxes and s.n_boxes > 20


def download_layout(src: Path, dst: Path) -> Path:
    """The same sequence as the per-sequence DSEC downloads name their files, unzipped side by side."""
    name = dst.name
    (dst / f"{name}_events_left").mkdir(parents=True)
    shutil.copy(src / "events/left/events.h5", dst / f"{name}_events_left/events.h5")
    shutil.copy(src / "events/left/rectify_map.h5", dst / f"{name}_events_left/rectify_map.h5")
    shutil.copytree(src / "images/left/rectified", dst / f"{name}_images_rectified_left")
    shutil.copy(src / "images/timestamps.txt", dst / f"{name}_image_timestamps.txt")
    shutil.copy(src / "images/left/exposure_timestamps.txt", dst / f"{name}_image_exposure_timestamps_left.txt")
    (dst / f"{name}_calibration").mkdir()
    shutil.copy(src / "calibration/cam_to_cam.yaml", dst / f"{name}_calibration/cam_to_cam.yaml")
    return dst


def test_download_names_layout(tmp_path: Path, synth_day: Path) -> None:
    seq = Sequence(download_layout(synth_day, tmp_path / "zurich_city_09_b"))
    assert seq.find("events").name == "events.h5"
    assert seq.find("exposure").name == "zurich_city_09_b_image_exposure_timestamps_left.txt"
    summary = seq.summary()
    assert summary.problems == ()
    assert summary.n_frames == Sequence(synth_day).summary().n_frames
    assert len(seq.image_paths) == summary.n_frames
    assert seq.image(0).shape == (1080, 1440, 3)


def test_problems_are_listed(tmp_path: Path, synth_day: Path) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(synth_day, broken)
    (broken / "images/left/rectified/000003.png").unlink()
    (broken / "events/left/rectify_map.h5").unlink()
    seq = Sequence(broken)
    problems = "\n".join(seq.summary().problems)
    assert "22 images but 23 timestamps" in problems
    assert "rectify_map.h5" in problems
    with pytest.raises(DsecmodError, match="22 images but 23 timestamps"):
        _ = seq.image_paths
    # the rectify map is then rebuilt from the calibration, identical to the written one
    assert seq.rectify_map.xy.shape == (480, 640, 2)


def test_exposure_count_mismatch(tmp_path: Path, synth_day: Path) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(synth_day, broken)
    exposure = broken / "images/left/exposure_timestamps.txt"
    exposure.write_text("\n".join(exposure.read_text().splitlines()[:-2]))
    with pytest.raises(DsecmodError) as info:
        _ = Sequence(broken).frame_timing
    assert "exposure_timestamps.txt" in str(info.value) and "timestamps.txt" in str(info.value)


def test_info_command(capsys: pytest.CaptureFixture[str], synth_day: Path) -> None:
    assert main(["info", str(synth_day)]) == 0
    out = capsys.readouterr().out
    assert "M events/s" in out and "problems    none" in out and "exposure" in out
    assert main(["info", str(synth_day), "--json", "--full"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["n_frames"] == 23 and data["problems"] == []


def test_info_on_bad_input_is_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["info", str(tmp_path / "nothing")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sequence folder not found" in err and "Fix:" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["info", str(empty)]) == 1
    out = capsys.readouterr().out
    assert "no events file" in out and "no timestamps file" in out
