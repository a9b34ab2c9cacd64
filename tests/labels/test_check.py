"""`dsecmod labels check`: the synthetic ground truth passes, and each injected fault fires exactly its rule.

The synthetic sequence is 1.2 s, 23 frames: its motorcyclist (track 6) enters in the last frame, so the release's
tube length of 15 frames would flag it; CONFIG lowers `min_track_frames` to 1 (the default is tested on its own).
One warning fires legitimately on the ground truth: track 1 (the car ahead) is hidden behind car 3 in frames 8..14,
and the generator labels only visible objects: a `track-gap`.
A fault counts by the findings it adds to those of the unchanged table (code, frame, track). Table rules run
without events (fast); the event rules on the raw sequence, and once on a converted copy of its first 8 frames.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dsecmod.commands.labels import check_main as main
from dsecmod.commands.labels import configure_check as configure
from dsecmod.convert import ConvertConfig, convert
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.events.windows import windows_from_config
from dsecmod.labels.canonical import sort_labels, write_labels
from dsecmod.labels.check import (
    RULES,
    CheckConfig,
    Finding,
    check,
    converted_event_source,
    load_check_config,
    raw_event_source,
)
from dsecmod.labels.collection import LabelSet, load_label_sets
from dsecmod.labels.split import Split

NAME = "synth_day"
DEFAULTS = load_check_config()
CONFIG = replace(DEFAULTS, min_track_frames=1)
CLEAN = {("track-gap", 8, 1)}

Key = tuple[str, int | None, int | None]


@pytest.fixture(scope="module")
def truth(synth_day: Path) -> LabelSet:
    return load_label_sets(synth_day)[NAME]


@pytest.fixture(scope="module")
def raw(synth_day: Path) -> dict[str, Sequence]:
    return {NAME: Sequence(synth_day)}


@pytest.fixture(scope="module")
def converted(synth_day: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Frames 0..7 of synth_day converted (interval window only), labels carried over."""
    out = tmp_path_factory.mktemp("converted")
    config = ConvertConfig(windows=tuple(w for w in windows_from_config("dsec-mod") if w.name == "interval"))
    convert([synth_day], out, config, frames=slice(0, 8), progress=False)
    return out / NAME


def keys(findings: list[Finding]) -> set[Key]:
    return {(f.code, f.frame, f.track_id) for f in findings}


def run(
    truth: LabelSet,
    table: np.ndarray,
    config: CheckConfig = CONFIG,
    n_frames: int | None = None,
    sequences: dict[str, Sequence] | None = None,
    split: Split | None = None,
) -> list[Finding]:
    meta = replace(truth.meta, n_frames=n_frames)
    return check({NAME: LabelSet(NAME, sort_labels(table), meta)}, config, sequences, split=split)


def row(table: np.ndarray, frame: int, track: int) -> int:
    (i,) = np.flatnonzero((table["frame"] == frame) & (table["track_id"] == track))
    return int(i)


def with_row(table: np.ndarray, frame: int, track: int, new_track: int, dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
    """`table` plus a copy of the box (frame, track) as `new_track`, shifted by (dx, dy)."""
    extra = table[[row(table, frame, track)]].copy()
    extra["track_id"] = new_track
    for c, d in (("x1", dx), ("x2", dx), ("y1", dy), ("y2", dy)):
        extra[c] += d
    return np.concatenate([table, extra])


def unknown_class(t: np.ndarray) -> np.ndarray:
    t["class"][row(t, 5, 4)] = "spaceship"  # past read_labels, which would refuse it
    return t


def box_outside(t: np.ndarray) -> np.ndarray:
    t["x2"][row(t, 15, 3)] += 10  # car 3 already touches the right edge (640)
    return t


def degenerate(t: np.ndarray) -> np.ndarray:
    i = row(t, 16, 13)
    t["y2"][i] = t["y1"][i] + 1
    return t


def duplicate_track(t: np.ndarray) -> np.ndarray:
    return with_row(t, 10, 4, 4, dy=150)  # a second box of the bus in frame 10, on the empty road below


def gap(t: np.ndarray) -> np.ndarray:
    return np.delete(t, row(t, 10, 3))


def jump(t: np.ndarray) -> np.ndarray:
    i = row(t, 5, 4)
    t["y1"][i] += 200
    t["y2"][i] += 200
    return t


def resize(t: np.ndarray) -> np.ndarray:
    i = row(t, 5, 1)  # 1.5 x wider, 1.7 x higher about the centre: area x2.55, IoU with its neighbours ~0.37
    for lo, hi, k in (("x1", "x2", 1.5), ("y1", "y2", 1.7)):
        c, half = (t[lo][i] + t[hi][i]) / 2, (t[hi][i] - t[lo][i]) * k / 2
        t[lo][i], t[hi][i] = c - half, c + half
    return t


def near_duplicate(t: np.ndarray) -> np.ndarray:
    return with_row(t, 5, 1, 99, dx=0.5, dy=0.5)


def few_moving_classes(t: np.ndarray) -> np.ndarray:
    return t[t["track_id"] != 6]  # the motorcyclist: car and bus remain


FAULTS: list[tuple[str, Callable[[np.ndarray], np.ndarray], set[tuple[int | None, int | None]]]] = [
    ("unknown-class", unknown_class, {(5, 4)}),
    ("box-outside", box_outside, {(15, 3)}),
    ("box-degenerate", degenerate, {(16, 13)}),
    ("duplicate-track", duplicate_track, {(10, 4)}),
    ("track-gap", gap, {(10, 3)}),
    ("track-jump", jump, {(5, 4), (6, 4)}),
    ("track-resize", resize, {(5, 1), (6, 1)}),
    ("near-duplicate", near_duplicate, {(5, 99)}),
    ("few-moving-classes", few_moving_classes, {(None, None)}),
]


def test_clean_ground_truth_with_events_has_no_errors(truth: LabelSet, raw: dict[str, Sequence]) -> None:
    findings = run(truth, truth.table, sequences=raw)
    assert not [f for f in findings if f.severity == "error"]
    assert keys(findings) == CLEAN
    assert keys(run(truth, truth.table)) == CLEAN


@pytest.mark.parametrize(("code", "fault", "where"), FAULTS, ids=[f[0] for f in FAULTS])
def test_each_table_fault_fires_exactly_its_rule(
    truth: LabelSet, code: str, fault: Callable[[np.ndarray], np.ndarray], where: set[tuple[int | None, int | None]]
) -> None:
    findings = run(truth, fault(truth.table.copy()))
    new = keys(findings) - CLEAN
    assert new == {(code, frame, track) for frame, track in where}
    assert all(f.severity == RULES[code].severity and f.sequence == NAME for f in findings if f.code == code)


def test_frame_outside_needs_the_frame_count(truth: LabelSet) -> None:
    t = with_row(truth.table, 22, 1, 1)
    t["frame"][-1] = 23  # the car ahead one frame past the sequence's 23
    assert keys(run(truth, t)) == CLEAN
    assert keys(run(truth, t, n_frames=23)) - CLEAN == {("frame-outside", 23, 1)}


def test_release_tube_length_flags_the_late_motorcyclist(truth: LabelSet) -> None:
    assert keys(run(truth, truth.table, DEFAULTS)) - CLEAN == {("track-short", 22, 6)}


def test_sequence_in_both_parts_of_a_split(truth: LabelSet) -> None:
    leaky = Split("leaky", {"train": (NAME,), "test": (NAME, "other")}, {}, {})
    findings = run(truth, truth.table, split=leaky)
    assert keys(findings) - CLEAN == {("split-overlap", None, None)}
    (f,) = (f for f in findings if f.code == "split-overlap")
    assert f.severity == "error" and "train and test" in f.message


def test_unlabelled_frame_is_a_missed_cluster(truth: LabelSet, raw: dict[str, Sequence]) -> None:
    """Frame 0 without its boxes (car 1, car 3 and the bus; tracks 1, 3, 4 then start at frame 1)."""
    findings = run(truth, truth.table[truth.table["frame"] != 0], sequences=raw)
    assert keys(findings) - CLEAN == {("missed-cluster", 0, None)}
    (missed,) = (f for f in findings if f.code == "missed-cluster")
    x1, y1, x2, y2 = missed.box
    removed = truth.table[truth.table["frame"] == 0]
    # the reported region overlaps a box that was removed
    assert any(min(x2, b["x2"]) > max(x1, b["x1"]) and min(y2, b["y2"]) > max(y1, b["y1"]) for b in removed)


def test_moving_box_on_the_sky_holds_no_events(truth: LabelSet, raw: dict[str, Sequence]) -> None:
    t = truth.table.copy()
    i = row(t, 22, 6)  # the motorcyclist, 190 px up into the empty sky
    t["y1"][i] -= 190
    t["y2"][i] -= 190
    assert keys(run(truth, t, sequences=raw)) - CLEAN == {("box-no-events", 22, 6)}


def test_objects_without_labels_are_missed_clusters(truth: LabelSet, raw: dict[str, Sequence]) -> None:
    """No boxes at all: the moving road users show up as missed clusters in many frames (and nothing else fires
    but the class count)."""
    findings = run(truth, truth.table[:0], sequences=raw)
    assert {f.code for f in findings} == {"missed-cluster", "few-moving-classes"}
    assert len({f.frame for f in findings if f.code == "missed-cluster"}) >= 10  # 12 of 23


def test_converted_events_equal_the_raw_ones(truth: LabelSet, raw: dict[str, Sequence], converted: Path) -> None:
    """The same counts from both sources, but where a converted polarity histogram saturates (255)."""
    frames = np.arange(8)
    from_raw = raw_event_source(raw[NAME], truth.meta.frame_space, "interval")
    from_converted = converted_event_source(converted, truth.meta.frame_space, "interval")
    assert list(from_converted.frames) == list(frames)
    for a, b in zip(from_raw.counts(frames), from_converted.counts(frames), strict=True):
        assert np.all((a == b) | (b >= 255))


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    configure(parser)
    return parser.parse_args(argv)


def test_cli_report_and_exit_status(
    truth: LabelSet, synth_day: Path, converted: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Converted labels of frames 0..7 pass (only cars and a bus move there); the 23-frame labels do not fit."""
    (tmp_path / "checks.yaml").write_text("min_track_frames: 1\n")
    report = tmp_path / "report.json"
    config = ["--thresholds", str(tmp_path / "checks.yaml"), "--json", str(report)]
    assert main(parse([str(converted), "--converted", str(converted.parent), *config])) == 0
    data = json.loads(report.read_text())
    assert set(data) == {"report", "findings", "summary", "config"} and data["report"] == "dsecmod labels check"
    assert data["config"]["min_track_frames"] == 1
    assert [(f["code"], f["severity"]) for f in data["findings"]] == [("few-moving-classes", "warning")]
    assert set(data["findings"][0]) == {"code", "severity", "sequence", "frame", "track_id", "message", "box"}
    assert data["summary"]["by_code"] == {"few-moving-classes": 1} and data["summary"]["errors"] == 0

    assert main(parse([str(synth_day), "--converted", str(converted), *config])) == 1
    data = json.loads(report.read_text())
    past = int(np.count_nonzero(truth.table["frame"] >= 8))
    assert data["summary"]["by_code"]["frame-outside"] == past == data["summary"]["errors"]
    out = capsys.readouterr().out
    assert f"{NAME}: " in out and "frame-outside" in out and f"{past} errors" in out


def test_cli_without_events_on_a_faulty_file(
    truth: LabelSet, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_labels(tmp_path / NAME, box_outside(truth.table.copy()), truth.meta)
    assert main(parse([str(tmp_path / NAME / "labels.csv")])) == 1
    out = capsys.readouterr().out
    assert "box-outside" in out and "note: no --sequence or --converted" in out


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("bogus: 1\n", r"unknown check thresholds keys \['bogus'\].*use only: box_outside_tolerance_px"),
        ("min_track_frames: 1.5\n", "min_track_frames is 1.5, expected int"),
        ("split: 3\n", "split is 3, expected str"),
        ("event_window: 15ms\n", "not a dsec-mod window"),
        ("- 1\n", "must be a mapping"),
    ],
)
def test_config_errors(tmp_path: Path, text: str, problem: str) -> None:
    (tmp_path / "c.yaml").write_text(text)
    with pytest.raises(DsecmodError, match=problem):
        load_check_config(tmp_path / "c.yaml")


def test_real_release_has_no_errors(realdata: Path) -> None:
    """The DSEC-MOD release pickle (class-agnostic, no events): a few tubes overlap others or change size abruptly."""
    from dsecmod.labels.formats import renet_pkl

    findings = check(renet_pkl.read(realdata / "renet/DSEC-GT.pkl").sets, DEFAULTS)
    assert Counter(f.code for f in findings) == {"near-duplicate": 11, "track-resize": 13}


def test_motion_thresholds_are_labels_motions_defaults() -> None:
    """The motion rules' `motion_threshold` and `motion_uncertain_band` (annotations/checks.yaml) are the settings
    `labels motion` decides with, so both commands agree on the default thresholds."""
    from dsecmod.labels.motion import MotionConfig

    assert (DEFAULTS.motion_threshold, DEFAULTS.motion_uncertain_band) == (
        MotionConfig().threshold,
        MotionConfig().uncertain_band,
    )
    assert DEFAULTS.motion_labelled_fraction == 0.5
