"""Fault cases of `dsecmod labels motion` and `labels compare`: output paths in the way, labels that do not fit
the sequence, a missing sequence, and a killed write that a rerun finishes into the same bytes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dsecmod.files import CRASH_ENV, LOCK_FILE
from dsecmod.labels.canonical import read_labels, write_labels


@pytest.mark.fault("output-path", "labels motion")
def test_out_is_a_file(cli, user_error, workspace: Path, tree_digest) -> None:
    raw = workspace / "raw" / "tiny"
    out = workspace / "taken"
    out.write_text("mine")
    before = tree_digest(workspace)
    user_error(cli("labels", "motion", raw, "--sequence", raw, "--out", out, "--quiet"), out)
    assert tree_digest(workspace) == before


@pytest.mark.fault("bad-value", "labels motion")
def test_labels_beyond_the_sequence(cli, user_error, workspace: Path, tmp_path: Path) -> None:
    raw = workspace / "raw" / "tiny"
    table, meta = read_labels(raw)
    table["frame"][-1] = 10_000
    labels = tmp_path / "labels" / "tiny"
    write_labels(labels, table, meta)
    user_error(
        cli("labels", "motion", labels, "--sequence", raw, "--out", tmp_path / "out", "--quiet"),
        raw,
        "outside the sequence",
    )
    assert not (tmp_path / "out").exists()


@pytest.mark.fault("bad-value", "labels motion")
def test_missing_sequence(cli, user_error, workspace: Path, tmp_path: Path) -> None:
    raw = workspace / "raw" / "tiny"
    gone = tmp_path / "nowhere" / "tiny"
    outcome = cli("labels", "motion", raw, "--sequence", gone, "--out", tmp_path / "out", "--quiet")
    user_error(outcome, gone)


@pytest.mark.fault("bad-value", "labels compare")
def test_compare_sets_without_a_common_sequence(cli, user_error, workspace: Path, tmp_path: Path) -> None:
    table, meta = read_labels(workspace / "raw" / "tiny")
    write_labels(tmp_path / "other" / "elsewhere", table, replace(meta, sequence="elsewhere"))
    user_error(
        cli("labels", "compare", workspace / "raw" / "tiny", tmp_path / "other"),
        tmp_path / "other",
        "share no sequence",
    )


@pytest.mark.fault("crash", "labels motion")
def test_killed_write_is_finished_by_a_rerun(
    cli_process, workspace: Path, tmp_path: Path, tree_digest, relative_digest
) -> None:
    raw = workspace / "raw" / "tiny"
    args = ("labels", "motion", raw, "--sequence", raw, "--quiet")
    inputs = tree_digest(raw)
    clean = cli_process(*args, "--out", tmp_path / "clean")
    assert clean.code == 0, clean.stderr
    killed = cli_process(*args, "--out", tmp_path / "out", env={CRASH_ENV: "labels.import@1"})
    assert killed.code == -9
    rerun = cli_process(*args, "--out", tmp_path / "out")
    assert rerun.code == 0, rerun.stderr
    assert relative_digest(tmp_path / "out", (LOCK_FILE,)) == relative_digest(tmp_path / "clean", (LOCK_FILE,))
    assert tree_digest(raw) == inputs
    table, _ = read_labels(tmp_path / "out" / "tiny")
    assert set(np.unique(table["moving"])) <= {0, 1}


@pytest.mark.fault("silent", "labels motion")
def test_labels_of_another_sequence_are_refused(
    cli, user_error, synth_day: Path, synth_night: Path, tmp_path: Path
) -> None:
    """Labels meet only the sequence they are of: the night's labels against the day's events (or timestamps)
    would give decisions, or a tracks.npy, of the wrong sequence without a word."""
    out = tmp_path / "out"
    motion = cli("labels", "motion", synth_night, "--sequence", synth_day, "--out", out)
    assert "synth_night" in user_error(motion, synth_day)
    assert not out.exists()
    check = cli("labels", "check", synth_night, "--sequence", synth_day)
    assert "synth_night" in user_error(check, synth_day.name)
    npy = tmp_path / "tracks.npy"
    export = cli("labels", "export", "--to", "dsec-det", synth_night, "--out", npy, "--sequence", synth_day)
    assert "synth_night" in user_error(export, synth_day)
    assert not npy.exists()
