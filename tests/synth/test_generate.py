"""The synthetic DSEC sequence: exact layout, labels, determinism, and physics that resembles real data."""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from dsecmod.commands import main
from dsecmod.dsec.calibration import read_calibration
from dsecmod.dsec.events import EventStream
from dsecmod.dsec.images import png_dimensions
from dsecmod.dsec.rectify import RectifyMap
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.events.prophesee import read_evt2
from dsecmod.events.statistics import event_statistics
from dsecmod.geometry.align import EventRectifier
from dsecmod.labels.canonical import COLUMNS, read_labels
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.synth.generate import SynthConfig, synthesize

LAYOUT = [
    "events/left/events.h5",
    "events/left/rectify_map.h5",
    "images/timestamps.txt",
    "images/left/exposure_timestamps.txt",
    "images/left/rectified/000000.png",
    "calibration/cam_to_cam.yaml",
    "labels.csv",
    "labels.yaml",
]


def test_exact_layout(synth_day: Path) -> None:
    for rel in LAYOUT:
        assert (synth_day / rel).is_file(), rel
    assert not list(synth_day.parent.glob(".*partial*"))
    assert png_dimensions(synth_day / "images/left/rectified/000000.png", "") == (1440, 1080)
    with h5py.File(synth_day / "events/left/events.h5", "r") as f:
        assert sorted(f) == ["events", "ms_to_idx", "t_offset"]
        assert "32001" in f["events/t"]._filters
    seq = Sequence(synth_day)
    assert len(seq.image_paths) == seq.frame_timing.n_frames
    header = (synth_day / "images/left/exposure_timestamps.txt").read_text().splitlines()[0]
    assert header == "# exposure_start_timestamp_us, exposure_end_timestamp_us"


def test_rectify_map_is_the_calibrations(synth_day: Path) -> None:
    calib = read_calibration(synth_day / "calibration/cam_to_cam.yaml")
    written = RectifyMap.from_h5(synth_day / "events/left/rectify_map.h5")
    np.testing.assert_allclose(written.xy, RectifyMap.from_calibration(calib).xy, atol=1e-4)


def test_timing_is_dsec_like(synth_day: Path, synth_night: Path) -> None:
    day, night = Sequence(synth_day).frame_timing, Sequence(synth_night).frame_timing
    assert np.all(np.abs(day.interval_us - 50_000) < 30)
    assert np.all((day.exposure_us > 500) & (day.exposure_us < 3_000))  # short by day
    assert np.all(np.abs(night.exposure_us - 15_000) < 10)  # pinned near 15 ms at night
    with EventStream(synth_day / "events/left/events.h5") as stream:
        assert stream.t_first_us <= day.exposure_start_us[0] and day.exposure_end_us[-1] <= stream.t_last_us
    # timestamps.txt is the stereo mean of mid-exposures: within a few us of the left mid-exposure
    mid = (day.exposure_start_us + day.exposure_end_us) / 2
    assert np.all(np.abs(mid - day.timestamps_us) < 10)


def test_labels(synth_day: Path) -> None:
    header = (synth_day / "labels.csv").read_text().splitlines()[0]
    assert header == ",".join(COLUMNS)
    table, meta = read_labels(synth_day)
    assert meta is not None and meta.frame_space == "rectified-event-640x480" and meta.taxonomy == "dsec-mod"
    timing = Sequence(synth_day).frame_timing
    np.testing.assert_array_equal(table["t_us"], timing.timestamps_us[table["frame"]])
    order = np.lexsort((table["track_id"], table["frame"]))
    np.testing.assert_array_equal(order, np.arange(len(table)))
    assert set(table["class"]) <= set(load_taxonomy().classes)
    assert {0, 1} <= set(table["moving"].tolist())  # parked cars and standing people are labelled static
    assert np.all((table["x1"] >= 0) & (table["x2"] <= 640) & (table["y1"] >= 0) & (table["y2"] <= 480))
    moving_classes = set(table["class"][table["moving"] == 1])
    assert len(moving_classes) >= 3  # DSEC-MOD: at least three types of moving objects per sequence


def rectified_event_counts(seq: Sequence, t0: int, t1: int) -> np.ndarray:
    with seq.events() as stream:
        ev, _ = EventRectifier.create(seq.rectify_map).rectify(stream.window(t0, t1))
    return np.bincount(ev.y.astype(np.int64) * 640 + ev.x, minlength=640 * 480).reshape(480, 640)


def test_events_concentrate_inside_moving_boxes(synth_day: Path, synth_night: Path) -> None:
    for path in (synth_day, synth_night):
        seq = Sequence(path)
        table, _ = read_labels(path)
        inside, outside = [], []
        for frame in range(2, seq.frame_timing.n_frames, 2):
            t = int(seq.frame_timing.timestamps_us[frame])
            counts = rectified_event_counts(seq, t - 10_000, t + 10_000)
            moving = np.zeros((480, 640), bool)
            anything = np.zeros((480, 640), bool)
            for r in table[table["frame"] == frame]:
                box = (slice(int(r["y1"]), int(np.ceil(r["y2"]))), slice(int(r["x1"]), int(np.ceil(r["x2"]))))
                anything[box] = True
                moving[box] |= bool(r["moving"])
            if moving.any():
                inside.append(counts[moving].mean())
                outside.append(counts[~anything].mean())
        assert np.mean(inside) > 1.15 * np.mean(outside), path.name


def test_events_concentrate_on_edges(synth_day: Path) -> None:
    """Pixels on strong image edges fire far more than flat ones (events follow the brightness gradient)."""
    seq = Sequence(synth_day)
    calib = seq.calibration
    R = calib.R_rect0 @ calib.R_10.T @ calib.R_rect1.T
    H = calib.cameras["camRect0"].K @ R @ np.linalg.inv(calib.cameras["camRect1"].K)
    frame = seq.frame_timing.n_frames // 2
    gray = cv2.cvtColor(cv2.warpPerspective(seq.image(frame), H, (640, 480)), cv2.COLOR_RGB2GRAY).astype(np.float32)
    gradient = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    t = int(seq.frame_timing.timestamps_us[frame])
    counts = rectified_event_counts(seq, t - 10_000, t + 10_000)
    valid = gray > 0
    strong = valid & (gradient > np.quantile(gradient[valid], 0.9))
    flat = valid & (gradient < np.quantile(gradient[valid], 0.5))
    assert counts[strong].mean() > 4 * counts[flat].mean()


def test_night_is_dark_and_noisy_while_events_stay(synth_day: Path, synth_night: Path) -> None:
    day_img = Sequence(synth_day).image(10).astype(float)
    night_img = Sequence(synth_night).image(10).astype(float)
    assert night_img.mean() < 0.8 * day_img.mean()

    def noise(img: np.ndarray) -> float:
        """Sensor noise relative to brightness on the road (flat asphalt in the bottom of the frame)."""
        road = img[850:, 300:1140]
        return float(np.median(np.abs(road - cv2.GaussianBlur(road, (0, 0), 2))) / max(road.mean(), 1))

    assert noise(night_img) > noise(day_img)
    for path in (synth_day, synth_night):
        s = Sequence(path).summary()
        assert 1.0 <= s.event_rate_mev_s <= 20.0, path.name


def test_deterministic_for_a_seed(tmp_path: Path) -> None:
    def digest(folder: Path) -> str:
        h = hashlib.sha256()
        with EventStream(folder / "events/left/events.h5") as s:
            ev = s.read_range(0, s.n_events)
        for a in (ev.x, ev.y, ev.p, ev.t):
            h.update(a.tobytes())
        for rel in (
            "labels.csv",
            "images/timestamps.txt",
            "images/left/exposure_timestamps.txt",
            "images/left/rectified/000002.png",
            "calibration/cam_to_cam.yaml",
        ):
            h.update((folder / rel).read_bytes())
        return h.hexdigest()

    config = SynthConfig(seconds=0.3, seed=5)
    a = synthesize(tmp_path / "a", "s", config, progress=False).path
    b = synthesize(tmp_path / "b", "s", config, progress=False).path
    c = synthesize(tmp_path / "c", "s", SynthConfig(seconds=0.3, seed=6), progress=False).path
    assert digest(a) == digest(b) != digest(c)


def test_real_calibration_can_be_given(tmp_path: Path, realdata: Path) -> None:
    calib_path = realdata / "dsec/zurich_city_group_00_01_02_03_09_10_12_14/cam_to_cam.yaml"
    assert (
        main(["synth", str(tmp_path), "--name", "z", "--seconds", "0.25", "--calib", str(calib_path), "--quiet"]) == 0
    )
    assert (tmp_path / "z/calibration/cam_to_cam.yaml").read_bytes() == calib_path.read_bytes()
    assert Sequence(tmp_path / "z").summary().problems == ()


def test_existing_output_is_not_overwritten(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "s").mkdir()
    assert main(["synth", str(tmp_path), "--name", "s", "--seconds", "0.25", "--quiet"]) == 1
    assert "already exists" in capsys.readouterr().err
    with pytest.raises(DsecmodError, match="illumination"):
        SynthConfig(illumination="dusk")


REAL_GEN3 = ["expelliarmus_gen3_evt2/evt2_sample.raw", "faery_gen3_evt2/evt2.raw"]


def test_statistics_resemble_real_gen3_recordings(realdata: Path, synth_day: Path, synth_night: Path) -> None:
    """The same statistics code on real Prophesee Gen3 640x480 recordings and on 50 ms synthetic windows."""
    real = [event_statistics(read_evt2(realdata / "events" / rel)[0], 640, 480) for rel in REAL_GEN3]
    for path in (synth_day, synth_night):
        seq = Sequence(path)
        t = int(seq.frame_timing.timestamps_us[seq.frame_timing.n_frames // 2])
        with seq.events() as stream:
            s = event_statistics(stream.window(t - 50_000, t), 640, 480)
        assert 1.0 <= s.rate_mev_s <= 20.0
        assert 0.3 <= s.on_fraction <= 0.7  # real: 0.36 and 0.68
        lo, hi = min(r.top1_fraction for r in real), max(r.top1_fraction for r in real)
        assert 0.5 * lo <= s.top1_fraction <= 2 * hi  # busiest 1 % of pixels hold about a fifth of the events
        assert 0.5 <= s.quiet_pixel_fraction <= 0.97  # most pixels are quiet in 50 ms (real: 0.84, 0.92)
        assert s.hot_pixel_count >= 1  # hot pixels exist (real: 5 and 1)
        assert s.burst_fraction >= 0.15  # same-pixel gaps under 1 ms (real: 0.93, 0.96; see docs/synthetic-data.md)
