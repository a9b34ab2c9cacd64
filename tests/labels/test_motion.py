"""labels/motion.py: the evidence of a track, the decisions on a synthetic street, and `dsecmod labels motion` /
the two check rules built on it (the estimator it decides from: tests/egomotion/)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dsecmod.dsec.sequence import Sequence
from dsecmod.labels.canonical import read_labels
from dsecmod.labels.check import check, load_check_config
from dsecmod.labels.collection import LabelSet, load_label_sets
from dsecmod.labels.motion import (
    DECISIONS,
    MotionConfig,
    _Channels,
    _evidence,
    estimate_motion,
)


def test_evidence_adds_up_over_a_track_but_not_past_the_systematic_error() -> None:
    """A constant residual of one random sigma per frame: its z grows as the square root of the independent
    frames, until the systematic error of the prediction caps it."""
    config = MotionConfig()
    n = 200
    residual = np.zeros((n, 3))
    residual[:, 0] = 10.0
    channels = _Channels(
        residual,
        np.full((n, 3), 10.0),
        np.tile([1.0, 0.0, 0.0], (n, 1)),
        (config.flow_frames_per_sample, config.flow_frames_per_sample, config.growth_frames_per_sample),
    )
    z = [_evidence(channels, np.arange(m))[1][0] for m in (4, 16, 64, 200)]
    assert z[0] == pytest.approx(10 / np.hypot(10, 1))
    assert z[1] == pytest.approx(10 / np.hypot(10 / 2, 1))
    assert z[0] < z[1] < z[2] < z[3] < 10.0  # capped by the systematic 1.0
    score, _, frames = _evidence(channels, np.arange(16))
    assert frames == 16 and score == pytest.approx(np.hypot(z[1], 0.0))


def test_decisions_on_a_synthetic_street(synth_day: Path) -> None:
    table, _ = read_labels(synth_day)
    given = table.copy()
    given["moving"] = 1  # as DSEC-Detection tracks come
    result = estimate_motion(Sequence(synth_day), given)
    assert len(result.table) == len(table) and set(np.unique(result.table["moving"])) <= {0, 1}
    assert sorted(t.track_id for t in result.tracks) == sorted(np.unique(table["track_id"]).tolist())
    assert {t.decision for t in result.tracks} <= set(DECISIONS)
    assert all(0.0 <= t.confidence <= 1.0 and t.why for t in result.tracks)
    decided = [t for t in result.tracks if t.decision != "uncertain"]
    truth = {int(tid): table["moving"][table["track_id"] == tid].mean() >= 0.5 for tid in np.unique(table["track_id"])}
    right = [t.decision == ("moving" if truth[t.track_id] else "static") for t in decided]
    assert decided and np.mean(right) >= 0.6, [(t.track_id, t.cls, t.decision, truth[t.track_id]) for t in decided]
    assert np.isfinite(result.speed_per_height).all()


def test_check_flags_a_flipped_moving_flag(synth_day: Path) -> None:
    """Flip the flag of every track the estimator decides: each must come back as the rule of its direction."""
    ((name, label_set),) = load_label_sets(synth_day).items()
    tracks = estimate_motion(Sequence(synth_day), label_set.table).tracks
    flipped = label_set.table.copy()
    expected = {}
    for t in tracks:
        if t.decision == "uncertain":
            continue
        rows = flipped["track_id"] == t.track_id
        flipped["moving"][rows] = 0 if t.decision == "moving" else 1
        expected[t.track_id] = "static-looks-moving" if t.decision == "moving" else "moving-looks-static"
    findings = check({name: LabelSet(name, flipped, label_set.meta)}, load_check_config(), {name: Sequence(synth_day)})
    found = {f.track_id: f.code for f in findings if f.code in ("moving-looks-static", "static-looks-moving")}
    assert expected and found == expected
    assert all("score" in f.message for f in findings if f.code.endswith("looks-moving"))


def test_labels_motion_command(synth_day: Path, tmp_path: Path) -> None:
    run = [sys.executable, "-m", "dsecmod", "labels", "motion", str(synth_day), "--sequence", str(synth_day), "--quiet"]
    done = subprocess.run(
        [*run, "--out", str(tmp_path / "mod"), "--json", str(tmp_path / "motion.json")], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    table, meta = read_labels(tmp_path / "mod" / "synth_day")
    assert len(table) == len(read_labels(synth_day)[0]) and meta is not None and "labels motion" in meta.source
    report = json.loads((tmp_path / "motion.json").read_text())
    assert report["report"] == "dsecmod labels motion" and {t["decision"] for t in report["tracks"]} <= set(DECISIONS)
    assert "decision" in done.stdout and "wrote" in done.stdout
    dropped = subprocess.run([*run, "--out", str(tmp_path / "moving"), "--drop-static"], capture_output=True, text=True)
    assert dropped.returncode == 0, dropped.stderr
    moving_only, _ = read_labels(tmp_path / "moving" / "synth_day")
    assert (moving_only["moving"] == 1).all() and len(moving_only) == int(table["moving"].sum())
    again = subprocess.run([*run, "--out", str(tmp_path / "mod")], capture_output=True, text=True)
    assert again.returncode == 1 and "Traceback" not in again.stderr and "--overwrite" in again.stderr
    into_input = subprocess.run([*run, "--out", str(synth_day.parent), "--overwrite"], capture_output=True, text=True)
    assert into_input.returncode == 1 and "never replaces its input" in into_input.stderr
