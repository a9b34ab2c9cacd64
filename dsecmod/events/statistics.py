"""Summary statistics of an event stream, to compare synthetic streams with real Prophesee Gen3 recordings.

The figures are those that tell a real recording from a naive synthetic one: event rate, polarity balance, how
events concentrate in few pixels, per-pixel burstiness, quiet pixels and hot pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dsecmod.events.record import Events

BURST_GAP_US = 1000
"""Same-pixel gaps shorter than this (1 ms) count as bursts."""
HOT_MEAN_FACTOR = 20.0
"""A hot pixel has more than this many times the mean count of active pixels ..."""
HOT_ROBUST_Z = 10.0
"""... and lies more than this many robust standard deviations (1.4826 x MAD) above the median active count."""
_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class EventStatistics:
    """Statistics of one event stream on a width x height sensor; NaN where a value is undefined.

    n_events: number of events. duration_s: last minus first timestamp (0.0 for fewer than 2 events).
    rate_mev_s: million events per second over duration_s (NaN when the duration is 0). on_fraction: share of
    ON events. median_pixel_interval_us: median time gap over all pairs of consecutive events at the same pixel
    (NaN without such a pair). top1_fraction: share of events in the 1% busiest pixels of the full array
    (ceil(width*height/100) pixels). active_pixel_fraction / quiet_pixel_fraction: share of the array's pixels
    with at least one / no event. burst_fraction: share of same-pixel gaps below BURST_GAP_US. hot_pixel_count:
    pixels whose count exceeds both HOT_MEAN_FACTOR x the mean active count and the median active count plus
    HOT_ROBUST_Z robust standard deviations. Requiring both is deliberately conservative: the mean test alone
    flags ordinary busy pixels when most active pixels are sparse, the robust test alone flags every pixel above
    the median when the MAD is 0.
    """

    n_events: int
    duration_s: float
    rate_mev_s: float
    on_fraction: float
    median_pixel_interval_us: float
    top1_fraction: float
    active_pixel_fraction: float
    quiet_pixel_fraction: float
    burst_fraction: float
    hot_pixel_count: int


def event_statistics(events: Events, width: int, height: int) -> EventStatistics:
    """Compute `EventStatistics` of events with time-ordered t on a width x height sensor."""
    n = len(events)
    if n and (int(events.x.max()) >= width or int(events.y.max()) >= height):
        raise ValueError(f"events lie outside the {width}x{height} sensor")
    if np.any(np.diff(events.t) < 0):
        raise ValueError("event timestamps are not non-decreasing")
    n_pixels = width * height
    pixel = events.y.astype(np.int64) * width + events.x.astype(np.int64)
    counts = np.bincount(pixel, minlength=n_pixels)
    active = counts[counts > 0]

    order = np.argsort(pixel, kind="stable")
    sorted_pixel = pixel[order]
    gaps = np.diff(events.t[order])[sorted_pixel[1:] == sorted_pixel[:-1]]

    duration_us = events.duration_us
    top_k = -(-n_pixels // 100)
    return EventStatistics(
        n_events=n,
        duration_s=duration_us / 1e6,
        rate_mev_s=n / duration_us if duration_us else math.nan,
        on_fraction=float(np.mean(events.p == 1)) if n else math.nan,
        median_pixel_interval_us=float(np.median(gaps)) if len(gaps) else math.nan,
        top1_fraction=float(np.sort(counts)[-top_k:].sum() / n) if n else math.nan,
        active_pixel_fraction=len(active) / n_pixels,
        quiet_pixel_fraction=(n_pixels - len(active)) / n_pixels,
        burst_fraction=float(np.mean(gaps < BURST_GAP_US)) if len(gaps) else math.nan,
        hot_pixel_count=_hot_pixel_count(active),
    )


def _hot_pixel_count(active: np.ndarray) -> int:
    """Count the active pixels that are outliers both against the mean and in robust (median, MAD) terms."""
    if not len(active):
        return 0
    median = float(np.median(active))
    sigma = _MAD_TO_SIGMA * float(np.median(np.abs(active - median)))
    threshold = max(HOT_MEAN_FACTOR * float(active.mean()), median + HOT_ROBUST_Z * sigma)
    return int(np.count_nonzero(active > threshold))


_TABLE_ROWS: tuple[tuple[str, str, str], ...] = (
    ("events", "n_events", ",d"),
    ("duration (s)", "duration_s", ".4f"),
    ("rate (M events/s)", "rate_mev_s", ".2f"),
    ("ON fraction", "on_fraction", ".3f"),
    ("median per-pixel interval (us)", "median_pixel_interval_us", ".1f"),
    ("events in top-1% pixels", "top1_fraction", ".3f"),
    ("active pixels", "active_pixel_fraction", ".4f"),
    ("quiet pixels", "quiet_pixel_fraction", ".4f"),
    (f"same-pixel gaps < {BURST_GAP_US} us", "burst_fraction", ".3f"),
    ("hot pixels", "hot_pixel_count", "d"),
)


def statistics_table(rows: dict[str, EventStatistics]) -> str:
    """Render the statistics as a Markdown table with one column per named recording, for the docs."""
    if not rows:
        raise ValueError("statistics_table needs at least one recording")
    names = [name.replace("|", "\\|") for name in rows]
    lines = ["| statistic | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for label, field, spec in _TABLE_ROWS:
        cells = [_cell(getattr(stats, field), spec) for stats in rows.values()]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _cell(value: float, spec: str) -> str:
    """Format one value, writing n/a for an undefined (NaN) one."""
    return "n/a" if isinstance(value, float) and math.isnan(value) else format(value, spec)
