"""Event windows exactly as defined, on synthetic sequences; presets and bad specs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.events.windows import WindowSpec, windows_from_config


def test_dsec_mod_windows_by_hand(synth_day: Path) -> None:
    timing = Sequence(synth_day).frame_timing
    s, e, t = timing.exposure_start_us, timing.exposure_end_us, timing.timestamps_us
    windows = {w.name: w.bounds(timing) for w in windows_from_config("dsec-mod")}
    for i in range(timing.n_frames):
        assert (windows["exposure"][0][i], windows["exposure"][1][i]) == (s[i], e[i])
        assert (windows["exposure2x"][0][i], windows["exposure2x"][1][i]) == (e[i] - 2 * (e[i] - s[i]), e[i])
        interval = t[1] - t[0] if i == 0 else t[i] - t[i - 1]
        assert (windows["interval"][0][i], windows["interval"][1][i]) == (e[i] - interval, e[i])
        # they nest: all end at the exposure end, each contains the shorter
        assert windows["interval"][0][i] <= windows["exposure2x"][0][i] <= windows["exposure"][0][i]


def test_renet_release_windows(synth_day: Path) -> None:
    timing = Sequence(synth_day).frame_timing
    for w, ms in zip(windows_from_config("renet-release"), (15, 30, 50)):
        t0, t1 = w.bounds(timing)
        np.testing.assert_array_equal(t1, timing.timestamps_us)
        np.testing.assert_array_equal(t1 - t0, ms * 1000)


def test_user_windows() -> None:
    specs = windows_from_config(
        [
            {"name": "short", "anchor": "exposure_start", "duration": "500us"},
            {"name": "half", "anchor": "image_time", "duration": "0.5*interval"},
        ]
    )
    assert [s.name for s in specs] == ["short", "half"]


@pytest.mark.parametrize(
    "entry, message",
    [
        ({"name": "w", "anchor": "noon", "duration": "exposure"}, "anchor"),
        ({"name": "w", "anchor": "exposure_end", "duration": "a while"}, "duration"),
        ({"name": "w w", "anchor": "exposure_end", "duration": "exposure"}, "identifier"),
        ({"name": "w", "anchor": "exposure_end"}, "name, anchor and duration"),
    ],
)
def test_bad_window_specs(entry: dict, message: str) -> None:
    with pytest.raises(DsecmodError, match=message):
        windows_from_config([entry])


def test_unknown_preset_and_duplicates() -> None:
    with pytest.raises(DsecmodError, match="unknown window preset"):
        windows_from_config("nope")
    w = {"name": "a", "anchor": "exposure_end", "duration": "exposure"}
    with pytest.raises(DsecmodError, match="distinct"):
        windows_from_config([w, w])
    assert WindowSpec("a", "exposure_end", "3*exposure").duration == "3*exposure"
