"""events.h5: exact format, windowed reads against brute force, ms_to_idx, iterators, bad files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dsecmod.dsec.events import EventStream, EventWriter, ms_to_idx_for, write_events
from dsecmod.errors import DsecmodError
from dsecmod.events.record import Events

T_OFFSET = 51_805_200_000


@pytest.fixture(scope="module")
def event_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Events]:
    rng = np.random.default_rng(3)
    n = 300_000
    # bursty times: dense and empty stretches, repeated timestamps, a gap of several ms
    t_rel = np.sort(np.concatenate([rng.integers(0, 40_000, n // 2), rng.integers(55_000, 120_000, n // 2)]))
    events = Events(
        x=rng.integers(0, 640, n).astype(np.uint16),
        y=rng.integers(0, 480, n).astype(np.uint16),
        p=rng.integers(0, 2, n).astype(np.uint8),
        t=t_rel.astype(np.int64) + T_OFFSET,
    )
    path = tmp_path_factory.mktemp("ev") / "events.h5"
    write_events(path, events, T_OFFSET, chunk_events=4096)
    return path, events


def brute(events: Events, t0: int, t1: int) -> Events:
    return events[(events.t >= t0) & (events.t < t1)]


def assert_same(a: Events, b: Events) -> None:
    for f in "xypt":
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert a.t.dtype == np.int64


def test_exact_dsec_layout(event_file: tuple[Path, Events]) -> None:
    path, events = event_file
    with h5py.File(path, "r") as f:
        assert {k for k in f} == {"events", "ms_to_idx", "t_offset"}
        for name, dtype in {"x": np.uint16, "y": np.uint16, "p": np.uint8, "t": np.uint32}.items():
            ds = f[f"events/{name}"]
            assert ds.dtype == dtype and ds.shape == (len(events),)
            assert "32001" in ds._filters  # Blosc
            assert ds._filters["32001"][6] == 5  # codec 5 = ZSTD
        assert f["ms_to_idx"].dtype == np.uint64
        assert f["t_offset"].shape == () and f["t_offset"].dtype == np.int64
        assert int(f["t_offset"][()]) == T_OFFSET
        t_rel = f["events/t"][()]
        ms = f["ms_to_idx"][()]
    assert len(ms) == int(t_rel[-1]) // 1000 + 1
    assert ms[0] == 0
    for m in range(len(ms)):  # the definition, literally
        i = int(ms[m])
        assert i == len(t_rel) or t_rel[i] >= 1000 * m
        assert i == 0 or t_rel[i - 1] < 1000 * m
    np.testing.assert_array_equal(ms, ms_to_idx_for(t_rel))


def test_metadata_without_reading(event_file: tuple[Path, Events]) -> None:
    path, events = event_file
    with EventStream(path) as stream:
        assert stream.n_events == len(events)
        assert stream.t_offset == T_OFFSET
        assert stream.t_first_us == events.t[0] and stream.t_last_us == events.t[-1]


@settings(max_examples=150, deadline=None)
@given(a=st.integers(-5_000, 125_000), length=st.integers(0, 60_000))
def test_window_equals_brute_force(event_file: tuple[Path, Events], a: int, length: int) -> None:
    path, events = event_file
    t0 = T_OFFSET + a
    with EventStream(path) as stream:
        assert_same(stream.window(t0, t0 + length), brute(events, t0, t0 + length))


@pytest.mark.parametrize(
    "a, b",
    [
        (0, 1),
        (-(10**9), 10**12),
        (39_999, 55_001),
        (40_000, 55_000),
        (119_999, 10**9),
        (120_000, 130_000),
        (5_000, 5_000),
        (7_000, 6_000),
        (-500, 0),
        (1_000, 2_000),
        (999, 1_001),
    ],
)
def test_window_edges_and_empty(event_file: tuple[Path, Events], a: int, b: int) -> None:
    path, events = event_file
    with EventStream(path) as stream:
        assert_same(stream.window(T_OFFSET + a, T_OFFSET + b), brute(events, T_OFFSET + a, T_OFFSET + b))


class RecordingDataset:
    """Wraps an h5py dataset and records every slice read from it."""

    def __init__(self, ds: h5py.Dataset) -> None:
        self.ds, self.reads = ds, []

    def __getitem__(self, key):  # type: ignore[no-untyped-def]
        self.reads.append(key)
        return self.ds[key]

    def __len__(self) -> int:
        return len(self.ds)

    @property
    def dtype(self) -> np.dtype:
        return self.ds.dtype

    def read_direct(self, dest: np.ndarray, source_sel: slice) -> None:
        self.reads.append(source_sel)
        self.ds.read_direct(dest, source_sel)


def test_window_reads_only_the_ms_bounded_range(event_file: tuple[Path, Events]) -> None:
    path, events = event_file
    with EventStream(path) as stream:
        ms = stream.ms_to_idx
        recorders = {f: RecordingDataset(stream._datasets[f]) for f in "xypt"}
        stream._datasets.update(recorders)
        t0, t1 = T_OFFSET + 10_250, T_OFFSET + 12_750
        window = stream.window(t0, t1)
        lo_bound, hi_bound = ms[10], ms[13]
        for f, rec in recorders.items():
            for key in rec.reads:
                assert isinstance(key, slice)
                assert lo_bound <= key.start and key.stop <= hi_bound, (f, key)
        # x, y, p read exactly the refined range
        lo, hi = stream.index_range(t0, t1)
        assert recorders["x"].reads == [slice(lo, hi)]
        assert hi - lo == len(window)


def test_iterators_cover_everything_once(event_file: tuple[Path, Events]) -> None:
    path, events = event_file
    with EventStream(path) as stream:
        windows = list(stream.iter_windows(7_000))
        assert all(b - a == 7_000 for (a, _), (b, _) in zip(windows, windows[1:]))
        assert_same(Events.concatenate([w for _, w in windows]), events)
        chunks = list(stream.iter_chunks(50_000))
        assert [len(c) for c in chunks] == [50_000] * 6
        assert_same(Events.concatenate(chunks), events)


@pytest.mark.parametrize("shape", [(), (1,), None])
def test_t_offset_shapes(tmp_path: Path, make_events, shape) -> None:  # type: ignore[no-untyped-def]
    events = make_events(1000, t0=T_OFFSET)
    path = tmp_path / "events.h5"
    write_events(path, events, T_OFFSET, t_offset_shape=shape or ())
    if shape is None:  # an older file without t_offset: times are relative
        with h5py.File(path, "a") as f:
            del f["t_offset"]
    with EventStream(path) as stream:
        expected = T_OFFSET if shape is not None else 0
        assert stream.t_offset == expected
        assert stream.t_first_us == events.t[0] - T_OFFSET + expected


def test_writer_streams_in_pieces_identically(tmp_path: Path, make_events) -> None:  # type: ignore[no-untyped-def]
    events = make_events(100_000, span_us=300_000, t0=T_OFFSET)
    write_events(tmp_path / "whole.h5", events, T_OFFSET)
    with EventWriter(tmp_path / "pieces.h5", T_OFFSET, chunk_events=1000) as writer:
        for part in np.array_split(np.arange(len(events)), 37):
            writer.append(events[part])
    with EventStream(tmp_path / "whole.h5") as a, EventStream(tmp_path / "pieces.h5") as b:
        np.testing.assert_array_equal(a.ms_to_idx, b.ms_to_idx)
        assert_same(a.read_range(0, a.n_events), b.read_range(0, b.n_events))


def test_killed_write_leaves_no_finished_file(tmp_path: Path, make_events) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "events.h5"
    with pytest.raises(RuntimeError), EventWriter(path, T_OFFSET) as writer:
        writer.append(make_events(1000, t0=T_OFFSET))
        raise RuntimeError("killed")
    assert not path.exists() and not (tmp_path / "events.h5.tmp").exists()


def test_writer_rejects_unsorted(tmp_path: Path, make_events) -> None:  # type: ignore[no-untyped-def]
    events = make_events(100, t0=T_OFFSET)
    with pytest.raises(ValueError), EventWriter(tmp_path / "e.h5", T_OFFSET) as writer:
        writer.append(events[::-1])


# --- bad input: one clear error naming the file ----------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DsecmodError, match="not found") as info:
        EventStream(tmp_path / "nope.h5")
    assert "nope.h5" in str(info.value)


def test_truncated_file(tmp_path: Path, event_file: tuple[Path, Events]) -> None:
    data = event_file[0].read_bytes()
    path = tmp_path / "events.h5"
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(DsecmodError, match="truncated or corrupt") as info, EventStream(path) as stream:
        stream.window(stream.t_offset, stream.t_offset + 10**9)
    assert str(path) in str(info.value)


def test_missing_dataset_and_count_mismatch(tmp_path: Path, make_events) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "events.h5"
    write_events(path, make_events(500, t0=T_OFFSET), T_OFFSET)
    with h5py.File(path, "a") as f:
        data = f["events/p"][()]
        del f["events/p"]
        f["events/p"] = data[:-3]
    with pytest.raises(DsecmodError, match="count mismatch.*p=497"):
        EventStream(path)
    with h5py.File(path, "a") as f:
        del f["ms_to_idx"]
    with pytest.raises(DsecmodError, match="no dataset 'ms_to_idx'"):
        EventStream(path)


def test_non_monotonic_time_is_reported(tmp_path: Path, make_events) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "events.h5"
    events = make_events(5000, span_us=20_000, t0=T_OFFSET)
    write_events(path, events, T_OFFSET)
    with h5py.File(path, "a") as f:
        t = f["events/t"][()]
        t[2000:2010] = t[2000:2010][::-1] + 0
        t[2005] = t[1990] - 5
        f["events/t"][...] = t
    with EventStream(path) as stream, pytest.raises(DsecmodError, match="decrease"):
        stream.window(stream.t_first_us, stream.t_last_us + 1)


def test_wrong_ms_to_idx_length(tmp_path: Path, make_events) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "events.h5"
    write_events(path, make_events(500, t0=T_OFFSET), T_OFFSET)
    with h5py.File(path, "a") as f:
        ms = f["ms_to_idx"][()]
        del f["ms_to_idx"]
        f["ms_to_idx"] = ms[:-2]
    with EventStream(path) as stream, pytest.raises(DsecmodError, match="ms_to_idx has"):
        stream.window(T_OFFSET, T_OFFSET + 1000)


def test_missing_blosc_filter_is_one_clear_message(synth_day: Path) -> None:
    """Without hdf5plugin, h5py cannot decode DSEC's events: the CLI must say so, naming the file and the fix."""
    code = (
        "import sys; sys.modules['hdf5plugin'] = None\n"
        "from dsecmod.commands import main\n"
        f"sys.exit(main(['info', {str(synth_day)!r}]))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    output = result.stdout + result.stderr
    assert result.returncode == 1
    assert "Traceback" not in output
    assert "hdf5plugin" in output and "events.h5" in output and "32001" in output


@pytest.mark.parametrize("n", [1, 2, 3, 7, 64, 1001])
def test_widening_in_place_gives_every_value(n: int) -> None:
    """`_refine` decodes t into the back half of the int64 result and widens it in place, front to back."""
    from dsecmod.dsec.events import _absolute_times

    rng = np.random.default_rng(n)
    t_rel = np.sort(rng.integers(0, 2**32, n, dtype=np.uint64)).astype(np.uint32)
    out = np.empty(n, np.int64)
    back = out.view(np.uint32)[n:]
    back[:] = t_rel
    assert _absolute_times(back, 51_805_200_000, out) == -1
    np.testing.assert_array_equal(out, t_rel.astype(np.int64) + 51_805_200_000)
    if n > 2:
        t_rel[n // 2] = 0
        back = out.view(np.uint32)[n:]
        back[:] = t_rel
        assert _absolute_times(back, 0, out) == n // 2
