"""timestamps.txt, exposure_timestamps.txt: the real file parses and writes back byte for byte; bad files are named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dsecmod.dsec.frames import (
    EXPOSURE_HEADER,
    FrameTiming,
    read_exposure_timestamps,
    read_frame_timing,
    read_timestamps,
    write_exposure_timestamps,
    write_timestamps,
)
from dsecmod.errors import DsecmodError
from tests.conftest import real_file

EXPOSURE = "dsec/interlaken_00_c/interlaken_00_c_image_exposure_timestamps_left.txt"

increments = st.lists(st.integers(1, 10**7), min_size=1, max_size=300)
origins = st.integers(-(10**12), 10**15)


def test_real_exposure_file() -> None:
    start, end = read_exposure_timestamps(real_file(EXPOSURE))
    assert len(start) == len(end) == 537
    assert start.dtype == end.dtype == np.int64
    assert (start[0], end[0]) == (51805200087, 51805201557)
    exposure = end - start
    assert (exposure.min(), exposure.max()) == (786, 2614)  # 0.8 to 2.6 ms by day
    assert np.median(np.diff(start)) == pytest.approx(50_000, abs=100)


def test_real_exposure_round_trips_byte_for_byte(tmp_path: Path) -> None:
    original = real_file(EXPOSURE).read_bytes()
    assert not original.endswith(b"\n")
    out = tmp_path / "exposure_timestamps.txt"
    write_exposure_timestamps(out, *read_exposure_timestamps(real_file(EXPOSURE)))
    assert out.read_bytes() == original
    assert [p.name for p in tmp_path.iterdir()] == [out.name]


@pytest.mark.parametrize("header", [True, False])
@pytest.mark.parametrize("ending", [b"", b"\n", b"\n\n \n", b"\r\n"])
def test_exposure_header_and_final_newline_are_optional(header: bool, ending: bytes, tmp_path: Path) -> None:
    rows = b"10, 12\n20, 25\n30, 30"
    if ending == b"\r\n":
        rows = rows.replace(b"\n", b"\r\n")
    path = tmp_path / "exposure.txt"
    path.write_bytes((EXPOSURE_HEADER.encode() + b"\n" if header else b"") + rows + ending)
    start, end = read_exposure_timestamps(path)
    np.testing.assert_array_equal(start, [10, 20, 30])
    np.testing.assert_array_equal(end, [12, 25, 30])


@pytest.mark.parametrize("content", [b"5\n7\n9", b"5\n7\n9\n", b"5\n7\n9\n\n\n", b" 5 \r\n7\r\n9\r\n"])
def test_timestamps_tolerate_endings(content: bytes, tmp_path: Path) -> None:
    path = tmp_path / "timestamps.txt"
    path.write_bytes(content)
    ts = read_timestamps(path)
    assert ts.dtype == np.int64
    np.testing.assert_array_equal(ts, [5, 7, 9])


def test_write_timestamps_form(tmp_path: Path) -> None:
    path = tmp_path / "timestamps.txt"
    write_timestamps(path, np.array([1, 22, 333], dtype=np.uint32))
    assert path.read_bytes() == b"1\n22\n333\n"


def test_write_exposure_form(tmp_path: Path) -> None:
    path = tmp_path / "exposure.txt"
    write_exposure_timestamps(path, np.array([1, 5]), np.array([3, 9]))
    assert path.read_bytes() == b"# exposure_start_timestamp_us, exposure_end_timestamp_us\n1, 3\n5, 9"


def test_writers_reject_bad_arrays(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="integer"):
        write_timestamps(tmp_path / "t.txt", np.array([1.5, 2.5]))
    with pytest.raises(ValueError, match="one-dimensional"):
        write_timestamps(tmp_path / "t.txt", np.zeros((2, 2), np.int64))
    with pytest.raises(ValueError, match="start has 2 values but end has 1"):
        write_exposure_timestamps(tmp_path / "e.txt", np.array([1, 2]), np.array([3]))
    assert list(tmp_path.iterdir()) == []


def test_write_into_missing_folder(tmp_path: Path) -> None:
    out = tmp_path / "nope" / "timestamps.txt"
    with pytest.raises(DsecmodError, match="cannot write") as info:
        write_timestamps(out, np.array([1, 2]))
    assert str(out) in str(info.value)


def test_read_frame_timing(tmp_path: Path) -> None:
    ts, ex = tmp_path / "timestamps.txt", tmp_path / "exposure.txt"
    write_timestamps(ts, np.array([100, 150, 210]))
    write_exposure_timestamps(ex, np.array([90, 140, 200]), np.array([92, 145, 203]))
    timing = read_frame_timing(ts, ex)
    assert timing.n_frames == 3
    np.testing.assert_array_equal(timing.exposure_us, [2, 5, 3])
    np.testing.assert_array_equal(timing.interval_us, [50, 60])


def test_frame_timing_count_mismatch(tmp_path: Path) -> None:
    ts, ex = tmp_path / "timestamps.txt", tmp_path / "exposure.txt"
    write_timestamps(ts, np.array([100, 150, 210]))
    write_exposure_timestamps(ex, np.array([90, 140]), np.array([92, 145]))
    with pytest.raises(DsecmodError) as info:
        read_frame_timing(ts, ex)
    text = str(info.value)
    assert str(ts) in text and str(ex) in text and "3 frame timestamps" in text and "2 exposure rows" in text


def test_frame_timing_validates_lengths() -> None:
    with pytest.raises(ValueError, match="differ in length"):
        FrameTiming(np.arange(3), np.arange(3), np.arange(2))
    with pytest.raises(ValueError, match="one-dimensional"):
        FrameTiming(np.zeros((2, 2)), np.arange(2), np.arange(2))


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "holds no frames"),
        (b"\n \n", "holds no frames"),
        (b"100\n200\nabc\n", "line 3: 'abc' is not an integer"),
        (b"100\n200.5\n", "line 2: '200.5' is not an integer"),
        (b"100\n\n200\n", "line 2 is blank"),
        (b"100\n \r\n200\n", "line 2 is blank"),
        (b"100\n200\n1_000\n", "line 3: '1_000' is not an integer"),
        (b"100\n200 300\n", "line 2 has 2 value(s), expected one integer"),
        (b"100\n99999999999999999999\n", "line 2: 99999999999999999999 does not fit in int64"),
        (b"100\n200\n200\n", "line 3: timestamp 200 us is not after the previous 200 us"),
        (b"100\n300\n200\n\n", "line 3: timestamp 200 us is not after the previous 300 us"),
    ],
)
def test_bad_timestamps(content: bytes, message: str, tmp_path: Path) -> None:
    path = tmp_path / "timestamps.txt"
    path.write_bytes(content)
    with pytest.raises(DsecmodError) as info:
        read_timestamps(path)
    text = str(info.value)
    assert str(path) in text and message in text and "Fix:" in text


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"# header", "holds no frames"),
        (b"# header\n1, 2\n3, x", "line 3: 'x' is not an integer"),
        (b"1, 2\n3", "line 2 has 1 value(s), expected 2 comma-separated integers"),
        (b"# header\n1, 2\n3, 4, 5", "line 3 has 3 value(s)"),
        (b"1, 2, 3\n4, 5, 6", "line 1 has 3 value(s)"),
        (b"1 2\n", "line 1 has 1 value(s)"),
        (b"# header\n10, 12\n9, 11", "line 3: exposure start 9 us is not after the previous 10 us"),
        (b"# header\n10, 12\n20, 19\n", "line 3: exposure ends at 19 us, before it starts at 20 us"),
        (b"# header\n\n10, 12", "line 2 is blank"),
        (b"10, 12\n  \n20, 22", "line 2 is blank"),
    ],
)
def test_bad_exposure(content: bytes, message: str, tmp_path: Path) -> None:
    path = tmp_path / "exposure.txt"
    path.write_bytes(content)
    with pytest.raises(DsecmodError) as info:
        read_exposure_timestamps(path)
    text = str(info.value)
    assert str(path) in text and message in text and "exposure_timestamps.txt" in text


@pytest.mark.parametrize("reader", [read_timestamps, read_exposure_timestamps])
def test_missing_file(reader: object, tmp_path: Path) -> None:
    path = tmp_path / "absent.txt"
    with pytest.raises(DsecmodError, match="file not found") as info:
        reader(path)  # type: ignore[operator]
    assert str(path) in str(info.value)


def test_missing_file_in_frame_timing(tmp_path: Path) -> None:
    ts = tmp_path / "timestamps.txt"
    write_timestamps(ts, np.array([1, 2]))
    with pytest.raises(DsecmodError, match="file not found") as info:
        read_frame_timing(ts, tmp_path / "absent.txt")
    assert str(tmp_path / "absent.txt") in str(info.value)


def test_100k_lines(tmp_path: Path) -> None:
    start = 51_805_200_087 + 50_000 * np.arange(100_000, dtype=np.int64)
    ts, ex = tmp_path / "timestamps.txt", tmp_path / "exposure.txt"
    write_timestamps(ts, start + 750)
    write_exposure_timestamps(ex, start, start + 1500)
    timing = read_frame_timing(ts, ex)
    assert timing.n_frames == 100_000
    np.testing.assert_array_equal(timing.exposure_end_us, start + 1500)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(origin=origins, steps=increments)
def test_timestamps_round_trip(tmp_path: Path, origin: int, steps: list[int]) -> None:
    ts = origin + np.cumsum(np.array(steps, dtype=np.int64))
    path = tmp_path / "timestamps.txt"
    write_timestamps(path, ts)
    back = read_timestamps(path)
    assert back.dtype == np.int64
    np.testing.assert_array_equal(back, ts)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(origin=origins, steps=increments, data=st.data())
def test_exposure_round_trip(tmp_path: Path, origin: int, steps: list[int], data: st.DataObject) -> None:
    start = origin + np.cumsum(np.array(steps, dtype=np.int64))
    durations = data.draw(st.lists(st.integers(0, 20_000), min_size=len(steps), max_size=len(steps)))
    end = start + np.array(durations, dtype=np.int64)
    path = tmp_path / "exposure.txt"
    write_exposure_timestamps(path, start, end)
    written = path.read_bytes()
    assert written.startswith(EXPOSURE_HEADER.encode() + b"\n") and not written.endswith(b"\n")
    back_start, back_end = read_exposure_timestamps(path)
    np.testing.assert_array_equal(back_start, start)
    np.testing.assert_array_equal(back_end, end)
    write_exposure_timestamps(path, back_start, back_end)
    assert path.read_bytes() == written
