"""`dsecmod convert`: layout, exact window contents, alignment, resuming to identical bytes, bad input."""

from __future__ import annotations

import csv
import hashlib
import shutil
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
import yaml

from dsecmod.commands import main
from dsecmod.convert import ConvertConfig, convert
from dsecmod.dsec.frames import write_exposure_timestamps, write_timestamps
from dsecmod.dsec.images import read_rgb
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.labels.canonical import read_labels


@pytest.fixture(scope="module")
def converted(converted_root: Path, synth_day: Path) -> Path:
    return converted_root / synth_day.name


def tree_digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_layout(converted: Path, synth_day: Path) -> None:
    n = Sequence(synth_day).frame_timing.n_frames
    assert sorted(p.name for p in converted.iterdir()) == [
        "events.h5",
        "frames.csv",
        "labels.csv",
        "labels.yaml",
        "meta.yaml",
        "rgb",
    ]
    assert len(list((converted / "rgb").glob("*.png"))) == n
    assert read_rgb(converted / "rgb/000000.png").shape == (480, 640, 3)
    meta = yaml.safe_load((converted / "meta.yaml").read_text())
    assert (
        meta["frames"] == n and meta["target"] == "rectified" and meta["config_hash"] == ConvertConfig.load(None).hash
    )
    assert np.asarray(meta["homography_rgb_rect_to_event_rect"]).shape == (3, 3)
    with h5py.File(converted / "events.h5", "r") as f:
        assert sorted(f) == ["exposure", "exposure2x", "interval"]
        for name in f:
            ds = f[name]
            assert ds.shape == (n, 2, 480, 640) and ds.dtype == np.uint8 and ds.chunks == (1, 2, 480, 640)
            assert "32001" in ds._filters


def test_windows_hold_exactly_their_events(converted: Path, synth_day: Path) -> None:
    """frames.csv counts and every histogram equal a brute-force recount from the raw file."""
    seq = Sequence(synth_day)
    rect = seq.rectify_map.xy
    with open(converted / "frames.csv") as f:
        rows = list(csv.DictReader(f))
    with seq.events() as stream, h5py.File(converted / "events.h5", "r") as out:
        all_events = stream.read_range(0, stream.n_events)
        for i in (0, 7, len(rows) - 1):
            for name in ("exposure", "exposure2x", "interval"):
                t0, t1 = int(rows[i][f"{name}_t0_us"]), int(rows[i][f"{name}_t1_us"])
                sel = (all_events.t >= t0) & (all_events.t < t1)
                assert int(rows[i][f"{name}_events"]) == sel.sum()
                x, y, p = all_events.x[sel], all_events.y[sel], all_events.p[sel]
                xr = np.round(rect[y, x, 0]).astype(int)
                yr = np.round(rect[y, x, 1]).astype(int)
                ok = (xr >= 0) & (xr < 640) & (yr >= 0) & (yr < 480)
                expected = np.zeros((2, 480, 640), np.int64)
                np.add.at(expected, (p[ok].astype(int), yr[ok], xr[ok]), 1)
                np.testing.assert_array_equal(out[name][i], np.minimum(expected, 255).astype(np.uint8))


def test_other_representations_get_rectified_events(tmp_path: Path, synth_day: Path) -> None:
    """The general path (rectify, then represent): a voxel grid equals the numpy reference on brute-force events."""
    from dsecmod.events.representations import voxel_grid_reference

    config = tmp_path / "voxels.yaml"
    config.write_text("representation: voxel_grid\nrepresentation_params: {bins: 3}\n")
    assert (
        main(["convert", str(synth_day), "--out", str(tmp_path), "--config", str(config), "--frames", "3:6", "--quiet"])
        == 0
    )
    seq = Sequence(synth_day)
    rect = seq.rectify_map.xy
    with open(tmp_path / synth_day.name / "frames.csv") as f:
        row = list(csv.DictReader(f))[1]
    t0, t1 = int(row["interval_t0_us"]), int(row["interval_t1_us"])
    with seq.events() as stream, h5py.File(tmp_path / synth_day.name / "events.h5", "r") as out:
        ev = stream.window(t0, t1)
        xr, yr = np.round(rect[ev.y, ev.x, 0]).astype(int), np.round(rect[ev.y, ev.x, 1]).astype(int)
        ok = (xr >= 0) & (xr < 640) & (yr >= 0) & (yr < 480)
        expected = voxel_grid_reference(xr[ok], yr[ok], ev.p[ok], ev.t[ok], t0, t1, 3, 480, 640)
        assert out["interval"].shape == (3, 3, 480, 640) and out["interval"].dtype == np.float32
        np.testing.assert_array_equal(out["interval"][1], expected)


def test_aligned_rgb_edges_meet_event_edges(converted: Path) -> None:
    """Strong RGB edges coincide with interval-window events; shifting the RGB by a few pixels breaks that."""
    with h5py.File(converted / "events.h5", "r") as f:
        frames = range(4, f["interval"].shape[0], 6)
        scores, shifted = [], []
        for i in frames:
            events = f["interval"][i].sum(axis=0).astype(np.float32)
            gray = cv2.cvtColor(read_rgb(converted / f"rgb/{i:06d}.png"), cv2.COLOR_RGB2GRAY).astype(np.float32)
            edges = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
            edges = cv2.GaussianBlur(edges, (0, 0), 1.5)
            valid = gray > 0
            scores.append(np.corrcoef(edges[valid], events[valid])[0, 1])
            moved = np.roll(edges, (6, 6), axis=(0, 1))
            shifted.append(np.corrcoef(moved[valid], events[valid])[0, 1])
    assert np.mean(scores) > 0.3
    assert np.mean(scores) > 1.5 * np.mean(shifted)


def test_boxes_hold_their_objects_in_both(converted: Path) -> None:
    table, meta = read_labels(converted)
    assert meta is not None and meta.frame_space == "rectified-event-640x480"
    inside_ev, outside_ev, inside_grad, outside_grad = [], [], [], []
    with h5py.File(converted / "events.h5", "r") as f:
        for i in range(2, f["interval"].shape[0], 3):
            rows = table[(table["frame"] == i) & (table["moving"] == 1)]
            if not len(rows):
                continue
            events = f["interval"][i].sum(axis=0).astype(np.float32)
            gray = cv2.cvtColor(read_rgb(converted / f"rgb/{i:06d}.png"), cv2.COLOR_RGB2GRAY).astype(np.float32)
            grad = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
            mask = np.zeros((480, 640), bool)
            for r in rows:
                mask[int(r["y1"]) : int(np.ceil(r["y2"])), int(r["x1"]) : int(np.ceil(r["x2"]))] = True
            inside_ev.append(events[mask].mean())
            outside_ev.append(events[~mask].mean())
            inside_grad.append(grad[mask].mean())
            outside_grad.append(grad[~mask & (gray > 0)].mean())
    assert np.mean(inside_ev) > 1.15 * np.mean(outside_ev)
    assert np.mean(inside_grad) > 1.15 * np.mean(outside_grad)


def test_interrupted_conversion_resumes_to_identical_bytes(tmp_path: Path, synth_day: Path) -> None:
    config_file = tmp_path / "config.yaml"
    config_file.write_text("segment_frames: 8\n")
    config = ConvertConfig.load(config_file)
    straight = tmp_path / "straight"
    convert([synth_day], straight, config, progress=False)
    resumed = tmp_path / "resumed"
    convert([synth_day], resumed, config, progress=False, stop_after_segments=1)  # killed after one segment
    assert not (resumed / synth_day.name).exists()  # nothing half-written looks finished
    assert (resumed / f".{synth_day.name}.partial/segments/000000.h5").is_file()
    reports = convert([synth_day], resumed, config, progress=False)
    assert reports[0].status == "resumed" and reports[0].frames == 23 - 8  # only the missing segments ran
    assert tree_digest(resumed / synth_day.name) == tree_digest(straight / synth_day.name)
    again = convert([synth_day], resumed, config, progress=False)
    assert again[0].status == "up to date"
    assert convert([synth_day], resumed, config, progress=False, frames=slice(0, 4))[0].status == "replaced"


def test_two_workers_give_the_same_output(tmp_path: Path, synth_day: Path, converted: Path) -> None:
    assert main(["convert", str(synth_day), "--out", str(tmp_path), "--workers", "2", "--quiet"]) == 0
    assert tree_digest(tmp_path / synth_day.name) == tree_digest(converted)


def test_distorted_target(tmp_path: Path, synth_day: Path) -> None:
    assert (
        main(["convert", str(synth_day), "--out", str(tmp_path), "--target", "distorted", "--frames", "0:4", "--quiet"])
        == 0
    )
    out = tmp_path / synth_day.name
    table, meta = read_labels(out)
    assert meta.frame_space == "distorted-event-640x480"
    assert set(table["frame"]) <= {0, 1, 2, 3}
    original, _ = read_labels(synth_day)
    assert len(table) <= np.isin(original["frame"], [0, 1, 2, 3]).sum()
    with h5py.File(out / "events.h5", "r") as f:
        assert f["interval"].shape[0] == 4


def test_labels_folder_holding_one_labels_csv(tmp_path: Path, synth_day: Path) -> None:
    """--labels DIR where DIR holds labels.csv itself (a sequence's folder, or one sequence's labels): those labels,
    as docs/labels.md says every command takes such a folder."""
    argv = ["convert", str(synth_day), "--out", str(tmp_path / "out"), "--frames", "0:4", "--labels", str(synth_day)]
    assert main([*argv, "--quiet"]) == 0
    table, _ = read_labels(synth_day)
    converted, meta = read_labels(tmp_path / "out" / synth_day.name)
    assert meta.sequence == synth_day.name and len(converted) == (table["frame"] < 4).sum() > 0


def test_labels_folder_per_sequence_keeps_their_taxonomy(tmp_path: Path, synth_day: Path) -> None:
    """--labels DIR takes each sequence's DIR/<seq>/labels.csv (what labels import writes), its taxonomy kept."""
    from dsecmod.labels.canonical import LabelsMeta, write_labels

    table, _ = read_labels(synth_day)
    table["class"] = "Moving"
    write_labels(
        tmp_path / "labels" / synth_day.name,
        table[table["frame"] < 4],
        LabelsMeta(sequence=synth_day.name, source="test", taxonomy="moving"),
    )
    assert (
        main(
            [
                "convert",
                str(synth_day),
                "--out",
                str(tmp_path / "out"),
                "--frames",
                "0:4",
                "--labels",
                str(tmp_path / "labels"),
                "--quiet",
            ]
        )
        == 0
    )
    converted, meta = read_labels(tmp_path / "out" / synth_day.name)
    assert meta.taxonomy == "moving" and len(converted) == (table["frame"] < 4).sum()
    table["frame"][0] = 100_000  # a box past the sequence's end: not carried, and counted for the warning
    write_labels(
        tmp_path / "labels" / synth_day.name,
        table,
        LabelsMeta(sequence=synth_day.name, source="test", taxonomy="moving"),
    )
    (report,) = convert(
        [synth_day],
        tmp_path / "out3",
        ConvertConfig.load(None),
        frames=slice(0, 4),
        labels=tmp_path / "labels",
        progress=False,
    )
    assert report.boxes_past_end == 1
    (tmp_path / "labels" / synth_day.name / "labels.csv").rename(tmp_path / "labels" / "elsewhere.csv")
    with pytest.raises(DsecmodError, match=f"no labels for {synth_day.name}"):
        convert(
            [synth_day],
            tmp_path / "out2",
            ConvertConfig.load(None),
            frames=slice(0, 4),
            labels=tmp_path / "labels",
            progress=False,
        )


@pytest.mark.parametrize(
    "text, message",
    [
        ("windows: nope\n", "unknown window preset"),
        ("colour: blue\n", "unknown convert config keys"),
        ("representation: pointcloud\n", "unknown representation"),
        ("windows: [{name: a, anchor: exposure_end, duration: forever}]\n", "duration"),
        ("windows: [oops\n", "not valid YAML"),
        ("segment_frames: many\n", "segment_frames is 'many', expected int"),
        ("interpolation: nearest\n", "interpolation is 'nearest', expected"),
    ],
)
def test_bad_configs(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "config.yaml"
    path.write_text(text)
    with pytest.raises(DsecmodError, match=message) as info:
        ConvertConfig.load(path)
    assert str(path) in str(info.value)


def test_timestamps_that_do_not_cover_the_events(
    tmp_path: Path, synth_day: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Image timestamps shifted 0.5 s later than the events (files that do not belong together): the late frames'
    windows reach past the last event, a clear error; --frames that stay inside the events convert."""
    shifted = tmp_path / "shifted"
    shutil.copytree(synth_day, shifted)
    timing = Sequence(synth_day).frame_timing
    write_timestamps(shifted / "images/timestamps.txt", timing.timestamps_us + 500_000)
    write_exposure_timestamps(
        shifted / "images/left/exposure_timestamps.txt",
        timing.exposure_start_us + 500_000,
        timing.exposure_end_us + 500_000,
    )
    assert main(["convert", str(shifted), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "do not cover the events" in err and "--frames" in err and "events.h5" in err
    assert main(["convert", str(shifted), "--out", str(tmp_path / "o"), "--frames", "0:5", "--quiet"]) == 0
