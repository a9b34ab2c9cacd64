"""What is in a DSEC sequence and what is wrong with it: the summary `dsecmod info` prints, and the full event scan."""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from dsecmod.dsec.events import EventStream
from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH, SequenceSummary


def format_summary(s: SequenceSummary) -> str:
    """The text `dsecmod info` prints: name, duration, events, frames, exposure, labels, download state and problems, a
    line each."""

    def opt(value: object, fmt: str) -> str:
        return "unknown" if value is None else format(value, fmt)

    lines = [f"sequence    {s.name}  ({s.path})"]
    if s.duration_s is not None:
        lines.append(
            f"duration    {s.duration_s:.3f} s  (events {s.t_first_us} .. {s.t_last_us} us, t_offset {s.t_offset})"
        )
    lines.append(f"events      {opt(s.n_events, ',')}  ({opt(s.event_rate_mev_s, '.2f')} M events/s)")
    rate = None if not s.frame_interval_us else 1e6 / s.frame_interval_us
    lines.append(
        f"frames      {opt(s.n_frames, ',')} timestamps, {s.n_images:,} images"
        f"  ({opt(rate, '.2f')} Hz, median interval {opt(s.frame_interval_us, ',.0f')} us)"
    )
    if s.exposure_ms:
        lo, med, hi = s.exposure_ms
        lines.append(f"exposure    min {lo:.2f} ms / median {med:.2f} ms / max {hi:.2f} ms")
    if s.n_boxes is not None:
        lines.append(f"labels      {s.n_boxes:,} boxes in labels.csv")
    if s.download is not None:
        lines.append(f"download    {s.download}")
    if s.problems:
        lines.append(f"problems    {len(s.problems)}")
        lines += [f"  - {p}" for p in s.problems]
    else:
        lines.append("problems    none")
    return "\n".join(lines)


def full_scan(stream: EventStream) -> list[str]:
    """Read every event once, in bounded chunks: time order, coordinate range, polarity values, ms_to_idx."""
    problems: list[str] = []
    ms = stream.ms_to_idx
    last_t = None
    bad_order = bad_xy = bad_p = 0
    index = 0
    recomputed: list[np.ndarray] = []
    next_ms = 0
    with tqdm(total=stream.n_events, unit="ev", unit_scale=True, desc="scan", mininterval=0.5) as bar:
        for chunk in stream.iter_chunks():
            t = chunk.t - stream.t_offset
            bad_order += int(np.count_nonzero(t[1:] < t[:-1]))
            if last_t is not None and t.size and t[0] < last_t:
                bad_order += 1
            bad_xy += int(np.count_nonzero((chunk.x >= EVENT_WIDTH) | (chunk.y >= EVENT_HEIGHT)))
            bad_p += int(np.count_nonzero(chunk.p > 1))
            if t.size:
                top = int(t[-1]) // 1000
                if top >= next_ms:
                    bounds = np.arange(next_ms, top + 1, dtype=np.int64) * 1000
                    recomputed.append(index + np.searchsorted(t, bounds, "left"))
                    next_ms = top + 1
                last_t = int(t[-1])
            index += len(chunk)
            bar.update(len(chunk))
    if bad_order:
        problems.append(f"{stream.path}: t decreases {bad_order} times; it must be non-decreasing")
    if bad_xy:
        problems.append(f"{stream.path}: {bad_xy} events lie outside the {EVENT_WIDTH}x{EVENT_HEIGHT} sensor")
    if bad_p:
        problems.append(f"{stream.path}: {bad_p} events have polarity other than 0/1")
    expected = np.concatenate(recomputed) if recomputed else np.zeros(0, np.int64)
    if len(expected) != len(ms) or np.any(expected != ms):
        problems.append(f"{stream.path}: ms_to_idx differs from the index recomputed from t")
    return problems
