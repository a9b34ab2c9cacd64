"""Event statistics: hand-computed values on tiny streams, the published figures of two real Gen3 recordings."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dsecmod.events.prophesee import read_evt2
from dsecmod.events.record import Events
from dsecmod.events.statistics import EventStatistics, event_statistics, statistics_table
from tests.conftest import real_file

NAN = math.nan


def _events(x: list[int], y: list[int], p: list[int], t: list[int]) -> Events:
    return Events(
        x=np.asarray(x, np.uint16), y=np.asarray(y, np.uint16), p=np.asarray(p, np.uint8), t=np.asarray(t, np.int64)
    )


def _hot_stream() -> Events:
    """50 pixels with one event each, then pixel (0, 9) firing 2000 times at 10 us."""
    x = list(range(10)) * 5 + [0] * 2000
    y = [row for row in range(5) for _ in range(10)] + [9] * 2000
    t = list(range(50)) + [100 + 10 * i for i in range(2000)]
    return _events(x, y, [1] * 2050, t)


# Sensor 10x10 throughout: 100 pixels, so the top 1% is the single busiest pixel.
CASES = {
    "empty": (Events.empty(), dict(n_events=0, duration_s=0.0, rate_mev_s=NAN, on_fraction=NAN,
                                   median_pixel_interval_us=NAN, top1_fraction=NAN, active_pixel_fraction=0.0,
                                   quiet_pixel_fraction=1.0, burst_fraction=NAN, hot_pixel_count=0)),
    "one event": (_events([3], [4], [1], [7]), dict(n_events=1, duration_s=0.0, rate_mev_s=NAN, on_fraction=1.0,
                                                     median_pixel_interval_us=NAN, top1_fraction=1.0,
                                                     active_pixel_fraction=0.01, quiet_pixel_fraction=0.99,
                                                     burst_fraction=NAN, hot_pixel_count=0)),
    # 10 events 100 us apart at one pixel, alternating polarity: span 900 us.
    "single pixel every 100 us": (
        _events([5] * 10, [5] * 10, [1, 0] * 5, [100 * i for i in range(10)]),
        dict(n_events=10, duration_s=900e-6, rate_mev_s=10 / 900, on_fraction=0.5, median_pixel_interval_us=100.0,
             top1_fraction=1.0, active_pixel_fraction=0.01, quiet_pixel_fraction=0.99, burst_fraction=1.0,
             hot_pixel_count=0),
    ),
    # Every pixel once, 1 us apart: no same-pixel pair at all.
    "uniform spread": (
        _events([i % 10 for i in range(100)], [i // 10 for i in range(100)], [1] * 100, list(range(100))),
        dict(n_events=100, duration_s=99e-6, rate_mev_s=100 / 99, on_fraction=1.0, median_pixel_interval_us=NAN,
             top1_fraction=0.01, active_pixel_fraction=1.0, quiet_pixel_fraction=0.0, burst_fraction=NAN,
             hot_pixel_count=0),
    ),
    # Pixel A at 0, 500, 3000 us (gaps 500, 2500), pixel B at 100, 200 us (gap 100): gaps 100, 500, 2500.
    "all OFF, two pixels": (
        _events([1, 2, 2, 1, 1], [0, 0, 0, 0, 0], [0] * 5, [0, 100, 200, 500, 3000]),
        dict(n_events=5, duration_s=3000e-6, rate_mev_s=5 / 3000, on_fraction=0.0, median_pixel_interval_us=500.0,
             top1_fraction=3 / 5, active_pixel_fraction=0.02, quiet_pixel_fraction=0.98, burst_fraction=2 / 3,
             hot_pixel_count=0),
    ),
    # Active mean 2050/51 = 40.2, so 20x mean = 804 < 2000; median 1, MAD 0: one hot pixel.
    "one hot pixel": (
        _hot_stream(),
        dict(n_events=2050, duration_s=20090e-6, rate_mev_s=2050 / 20090, on_fraction=1.0,
             median_pixel_interval_us=10.0, top1_fraction=2000 / 2050, active_pixel_fraction=0.51,
             quiet_pixel_fraction=0.49, burst_fraction=1.0, hot_pixel_count=1),
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", CASES)
def test_hand_computed_statistics(case: str) -> None:
    events, expected = CASES[case]
    stats = event_statistics(events, 10, 10)
    assert dataclasses.asdict(stats) == pytest.approx(expected, rel=1e-12, abs=1e-15, nan_ok=True)
    assert isinstance(stats.n_events, int) and isinstance(stats.hot_pixel_count, int)


def test_top1_uses_ceil_of_one_percent() -> None:
    # 15x10 = 150 pixels: the top 1% is ceil(1.5) = 2 pixels, holding 3 + 2 of the 6 events.
    events = _events([0, 1, 0, 1, 0, 2], [0, 0, 0, 0, 0, 0], [1] * 6, [0, 1, 2, 3, 4, 5])
    assert event_statistics(events, 15, 10).top1_fraction == pytest.approx(5 / 6)


def test_events_outside_sensor_are_rejected() -> None:
    with pytest.raises(ValueError, match="outside"):
        event_statistics(_events([10], [0], [1], [0]), 10, 10)


def test_unordered_timestamps_are_rejected() -> None:
    with pytest.raises(ValueError, match="non-decreasing"):
        event_statistics(_events([0, 0], [0, 0], [1, 1], [5, 4]), 10, 10)


# Published in shared/realdata/events/SOURCES.txt (rounded there: rate to 3 significant digits, fractions to
# 3 decimals, durations to 4 decimals, intervals to whole us); tolerances are half a unit of the last digit.
# active pixels and hot pixels are not published: they pin this code's values.
REAL = [
    ("expelliarmus_gen3_evt2/evt2_sample.raw", 539_481, 0.0500, 10.8, 0.682, 0.216, 99.0, 26_060, 5),
    ("faery_gen3_evt2/evt2.raw", 521_252, 0.0959, 5.44, 0.357, 0.200, 72.0, 48_728, 1),
]


@pytest.fixture(scope="module")
def real_statistics() -> dict[str, EventStatistics]:
    found = {}
    for relative, *_ in REAL:
        path = real_file(f"events/{relative}")
        events, (width, height) = read_evt2(path)
        found[relative] = event_statistics(events, width, height)
    return found


@pytest.mark.parametrize(("relative", "n", "duration", "rate", "on", "top1", "iet", "active", "hot"), REAL)
def test_real_recordings_match_published_figures(
    real_statistics: dict[str, EventStatistics],
    relative: str,
    n: int,
    duration: float,
    rate: float,
    on: float,
    top1: float,
    iet: float,
    active: int,
    hot: int,
) -> None:
    stats = real_statistics[relative]
    assert stats.n_events == n
    assert stats.duration_s == pytest.approx(duration, abs=5e-5)
    assert stats.rate_mev_s == pytest.approx(rate, abs=5e-3 if rate < 10 else 5e-2)
    assert stats.on_fraction == pytest.approx(on, abs=5e-4)
    assert stats.top1_fraction == pytest.approx(top1, abs=5e-4)
    assert stats.median_pixel_interval_us == iet
    assert stats.active_pixel_fraction == active / (640 * 480)
    assert stats.quiet_pixel_fraction == pytest.approx(1 - active / (640 * 480))
    assert 0.9 < stats.burst_fraction < 1.0
    assert stats.hot_pixel_count == hot


def test_statistics_table_renders_one_column_per_recording() -> None:
    rows = {
        "single | pixel": event_statistics(CASES["single pixel every 100 us"][0], 10, 10),
        "empty": event_statistics(Events.empty(), 10, 10),
    }
    lines = statistics_table(rows).splitlines()
    assert lines[0] == "| statistic | single \\| pixel | empty |"
    assert lines[1] == "|---|---|---|"
    assert len(lines) == 2 + len(dataclasses.fields(EventStatistics))
    assert "| events | 10 | 0 |" in lines
    assert "| median per-pixel interval (us) | 100.0 | n/a |" in lines
    assert "| hot pixels | 0 | 0 |" in lines


def test_statistics_table_needs_a_recording() -> None:
    with pytest.raises(ValueError):
        statistics_table({})
