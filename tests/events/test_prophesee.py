"""The EVT 2.0 decoder: exact agreement with expelliarmus on real Gen3 files, hand-made words, user errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dsecmod.errors import DsecmodError
from dsecmod.events.prophesee import read_evt2
from tests.conftest import real_file

REAL_EVT2 = [
    ("expelliarmus_gen3_evt2/evt2_sample.raw", 539_481),
    ("faery_gen3_evt2/evt2.raw", 521_252),
]


@pytest.mark.parametrize(("relative", "n_events"), REAL_EVT2)
def test_real_files_match_expelliarmus_exactly(relative: str, n_events: int) -> None:
    from expelliarmus import Wizard

    path = real_file(f"events/{relative}")
    events, size = read_evt2(path)
    reference = Wizard(encoding="evt2").read(path)
    assert size == (640, 480)
    assert len(events) == len(reference) == n_events
    for field in ("t", "x", "y", "p"):
        np.testing.assert_array_equal(getattr(events, field), reference[field], err_msg=field)
    assert (events.x.dtype, events.y.dtype, events.p.dtype, events.t.dtype) == (
        np.uint16,
        np.uint16,
        np.uint8,
        np.int64,
    )


def _cd(kind: int, x: int, y: int, t_low: int) -> int:
    return (kind << 28) | (t_low << 22) | (x << 11) | y


def _time_high(value: int) -> int:
    return (0x8 << 28) | value


def _write(path: Path, header: str, words: list[int], tail: bytes = b"") -> Path:
    path.write_bytes(header.encode("ascii") + np.asarray(words, dtype="<u4").tobytes() + tail)
    return path


def test_hand_made_words_decode(tmp_path: Path) -> None:
    words = [
        _cd(0x1, 9, 9, 1),  # before any TIME_HIGH: dropped
        _time_high(5),
        _cd(0x1, 3, 4, 7),
        (0xA << 28) | 123,  # EXT_TRIGGER: ignored
        _cd(0x0, 2047, 2047, 63),
        (0xE << 28) | 1,  # OTHERS: ignored
        (0xF << 28) | 2,  # CONTINUED: ignored
        _time_high(0x0FFFFFFF),
        _cd(0x0, 0, 0, 0),
    ]
    events, size = read_evt2(_write(tmp_path / "hand.raw", "% evt 2.0\n% geometry 320x240\n", words))
    assert size == (320, 240)
    np.testing.assert_array_equal(events.x, [3, 2047, 0])
    np.testing.assert_array_equal(events.y, [4, 2047, 0])
    np.testing.assert_array_equal(events.p, [1, 0, 0])
    np.testing.assert_array_equal(events.t, [5 << 6 | 7, 5 << 6 | 63, 0x0FFFFFFF << 6])


@pytest.mark.parametrize(
    ("header", "size"),
    [
        ("% format EVT2;height=720;width=1280\n% end\n", (1280, 720)),
        ("% Date 2020-09-14\n% evt 2.0\n", (640, 480)),
        ("% plugin_name hal_plugin_gen3_fx3\n", (640, 480)),
    ],
)
def test_header_sets_sensor_size(tmp_path: Path, header: str, size: tuple[int, int]) -> None:
    events, found = read_evt2(_write(tmp_path / "size.raw", header, [_time_high(1), _cd(0x1, 1, 2, 3)]))
    assert found == size
    assert len(events) == 1


def test_data_word_starting_with_percent_is_not_header(tmp_path: Path) -> None:
    # TIME_HIGH 0x25 is stored as bytes 25 00 00 80: its first byte is '%' but the "line" is not text.
    words = [_time_high(0x25), _cd(0x1, 1, 2, 3), _cd(0x1, 4, 5, 6)]
    events, _ = read_evt2(_write(tmp_path / "percent.raw", "% evt 2.0\n", words))
    np.testing.assert_array_equal(events.t, [0x25 << 6 | 3, 0x25 << 6 | 6])


def test_header_only_gives_no_events(tmp_path: Path) -> None:
    events, _ = read_evt2(_write(tmp_path / "empty.raw", "% evt 2.0\n", []))
    assert len(events) == 0
    assert events.t.dtype == np.int64


@pytest.mark.parametrize(
    ("name", "header", "tail", "problem"),
    [
        ("truncated.raw", "% evt 2.0\n", b"\x01\x02", "whole number of 32-bit words"),
        ("evt3.raw", "% evt 3.0\n", b"", "not EVT 2.0"),
        ("format3.raw", "% format EVT3;height=720;width=1280\n", b"", "not EVT2"),
        ("noheader.raw", "", b"", "no '%' header"),
        ("geometry.raw", "% geometry 640-480\n", b"", "not WIDTHxHEIGHT"),
        ("width.raw", "% format EVT2;height=480;width=wide\n", b"", "not a whole number"),
    ],
)
def test_bad_files_raise_with_path(tmp_path: Path, name: str, header: str, tail: bytes, problem: str) -> None:
    path = _write(tmp_path / name, header, [_time_high(1), _cd(0x1, 1, 2, 3)], tail)
    with pytest.raises(DsecmodError, match=problem) as caught:
        read_evt2(path)
    assert caught.value.path == path
    assert str(path) in str(caught.value)
    assert caught.value.fix


def test_missing_file_raises_with_path(tmp_path: Path) -> None:
    path = tmp_path / "absent.raw"
    with pytest.raises(DsecmodError) as caught:
        read_evt2(path)
    assert caught.value.path == path
    assert str(path) in str(caught.value)
