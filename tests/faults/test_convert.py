"""Fault cases of `dsecmod convert` and `dsecmod info`: outputs over inputs or foreign folders, kills at every crash
point of the last phase, two runs into one OUT, damaged raw inputs and bad output paths (docs/convert.md)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from dsecmod.dsec.events import EventStream, write_events
from dsecmod.dsec.frames import write_exposure_timestamps, write_timestamps
from dsecmod.dsec.images import write_rgb_png
from dsecmod.files import CRASH_ENV, LOCK_FILE, output_lock

SEQ = "tiny"
CONFIG = "segment_frames: 2\n"  # three segments on tiny's frames: kills between and inside them


@pytest.fixture
def raw(workspace: Path) -> Path:
    return workspace / "raw" / SEQ


@pytest.fixture
def config(workspace: Path) -> Path:
    path = workspace / "config.yaml"
    path.write_text(CONFIG)
    return path


def convert_args(raw: Path, out: Path, *extra: str | Path) -> list[str | Path]:
    return ["convert", raw, "--out", out, "--quiet", *extra]


# --- data-loss: the output never replaces what dsecmod did not write -----------------------------------------------


@pytest.mark.fault("data-loss", "convert")
def test_out_holding_the_sequence_is_refused(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    """`convert DIR/tiny --out DIR` would make OUT/tiny the raw sequence itself (it used to be removed)."""
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, raw.parent)), raw, "outside")
    assert tree_digest(workspace) == before


@pytest.mark.fault("data-loss", "convert")
def test_out_inside_the_sequence_is_refused(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, raw / "converted")), raw, "outside")
    assert tree_digest(workspace) == before  # not even the --out folder was made


@pytest.mark.fault("data-loss", "convert")
def test_labels_inside_the_output_are_refused(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    """--labels OUT/tiny/labels.csv: replacing OUT/tiny would remove the labels being carried over."""
    out = workspace / "converted"
    before = tree_digest(workspace)
    user_error(
        cli(*convert_args(raw, out, "--labels", out / SEQ / "labels.csv", "--frames", "0:4")), out / SEQ / "labels.csv"
    )
    assert tree_digest(workspace) == before


@pytest.mark.fault("data-loss", "convert")
@pytest.mark.parametrize("damage", ["user folder", "extra file", "file", "file in rgb", "folder in rgb"])
def test_a_folder_dsecmod_did_not_write_is_never_removed(
    cli, user_error, workspace: Path, raw: Path, tree_digest, damage: str
) -> None:
    """OUT/tiny as a user's folder, a finished conversion holding a user's file (at its top or in rgb/), or a plain
    file: refused."""
    out = workspace / "converted"
    if damage == "user folder":
        shutil.rmtree(out / SEQ)
        (out / SEQ).mkdir()
        (out / SEQ / "notes.txt").write_text("mine\n")
    elif damage == "extra file":
        (out / SEQ / "predictions.csv").write_text("mine\n")
    elif damage == "file in rgb":
        (out / SEQ / "rgb" / "000000_marked.png").write_text("mine\n")
    elif damage == "folder in rgb":
        (out / SEQ / "rgb" / "picked").mkdir()
    else:
        shutil.rmtree(out / SEQ)
        (out / SEQ).write_text("mine\n")
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, out, "--frames", "0:4")), out / SEQ, "move it away")
    assert tree_digest(workspace) == before


@pytest.mark.fault("data-loss", "convert")
def test_a_foreign_partial_folder_is_refused(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    out = workspace / "converted"
    partial = out / f".{SEQ}.partial"
    partial.mkdir()
    (partial / "thesis.tex").write_text("mine\n")
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, out)), partial, "move it away")
    assert tree_digest(workspace) == before


@pytest.mark.fault("data-loss", "convert")
def test_our_partial_with_an_unreadable_run_key_is_redone(cli, workspace: Path, raw: Path) -> None:
    """A partial of ours (run_key and our layout) of another run is removed and converted afresh."""
    out = workspace / "out"
    partial = out / f".{SEQ}.partial"
    (partial / "segments").mkdir(parents=True)
    (partial / "run_key").write_bytes(b"\xff\x00garbage")
    (partial / "segments" / "000000.h5").write_bytes(b"half")
    outcome = cli(*convert_args(raw, out))
    assert outcome.code == 0, outcome.stderr
    assert sorted(os.listdir(out)) == [LOCK_FILE, SEQ] and (out / SEQ / "meta.yaml").is_file()


@pytest.mark.fault("data-loss", "convert")
def test_a_finished_conversion_of_another_run_is_replaced_and_said(cli, workspace: Path, raw: Path) -> None:
    out = workspace / "converted"
    outcome = cli(*convert_args(raw, out, "--frames", "0:4"))
    assert outcome.code == 0, outcome.stderr
    assert "replaced" in outcome.stdout and str(out / SEQ) in outcome.stdout
    assert len(list((out / SEQ / "rgb").iterdir())) == 4
    assert sorted(os.listdir(out)) == [LOCK_FILE, SEQ]


# --- crash: a kill at any point of the last phase; the rerun finishes byte-identically ----------------------------

# (crash point, what OUT/tiny holds after the kill: the old output, none (the old one moved aside) or the new one)
POINTS = [
    ("convert.segment@2", "old"),
    ("convert.merge@2", "old"),
    ("convert.frames", "old"),
    ("convert.meta", "old"),
    ("convert.cleanup@2", "old"),
    ("convert.rename", "none"),
    ("convert.renamed", "new"),
]


@pytest.mark.fault("crash", "convert")
@pytest.mark.parametrize("point, left", POINTS, ids=[p for p, _ in POINTS])
def test_a_kill_replacing_an_older_output_resumes_byte_identically(
    cli, cli_process, workspace: Path, raw: Path, config: Path, relative_digest, point: str, left: str
) -> None:
    """OUT/tiny holds a conversion of the default config; a run with another config is killed at `point`: until the
    new output is renamed in, OUT/tiny is the old one byte for byte (or, between the two renames, absent with the old
    one whole in OUT/.tiny.replaced); the rerun gives an uninterrupted run's bytes."""
    straight = workspace / "straight"
    assert cli(*convert_args(raw, straight, "--convert-config", config)).code == 0
    out = workspace / "converted"
    old = relative_digest(out / SEQ)
    killed = cli_process(*convert_args(raw, out, "--convert-config", config), env={CRASH_ENV: point})
    assert killed.code == -9, killed.stderr  # the crash point was reached
    if left == "none":
        assert not (out / SEQ).exists() and relative_digest(out / f".{SEQ}.replaced") == old
    else:
        expected = relative_digest(straight / SEQ) if left == "new" else old
        assert relative_digest(out / SEQ) == expected
    rerun = cli(*convert_args(raw, out, "--convert-config", config))
    assert rerun.code == 0, rerun.stderr
    assert relative_digest(out / SEQ) == relative_digest(straight / SEQ)
    assert sorted(os.listdir(out)) == [LOCK_FILE, SEQ]  # no partial or replaced folder left


@pytest.mark.fault("crash", "convert")
@pytest.mark.parametrize("point", ["convert.segment", "convert.meta", "convert.cleanup"])
def test_a_kill_into_an_empty_out_leaves_nothing_finished(
    cli, cli_process, workspace: Path, raw: Path, config: Path, relative_digest, point: str
) -> None:
    straight, out = workspace / "straight", workspace / "out"
    assert cli(*convert_args(raw, straight, "--convert-config", config)).code == 0
    killed = cli_process(*convert_args(raw, out, "--convert-config", config), env={CRASH_ENV: point})
    assert killed.code == -9, killed.stderr
    assert not (out / SEQ).exists()  # nothing looks finished
    rerun = cli(*convert_args(raw, out, "--convert-config", config))
    assert rerun.code == 0 and "resumed" in rerun.stdout, rerun.stdout
    assert relative_digest(out / SEQ) == relative_digest(straight / SEQ)
    assert sorted(os.listdir(out)) == [LOCK_FILE, SEQ]


# --- concurrency -----------------------------------------------------------------------------------------------------


@pytest.mark.fault("concurrency", "convert")
def test_a_second_run_into_one_out_fails_at_once(
    cli_process, user_error, workspace: Path, raw: Path, tree_digest
) -> None:
    """While another run holds OUT's lock, convert fails naming its pid and touches nothing."""
    out = workspace / "converted"
    with output_lock(out):
        before = tree_digest(workspace)
        user_error(cli_process(*convert_args(raw, out, "--frames", "0:4")), f"pid {os.getpid()}", out)
        assert tree_digest(workspace) == before


# --- bad-value: damaged raw inputs, each one line naming the file --------------------------------------------------


@pytest.mark.fault("bad-value", "convert")
def test_rectify_map_of_the_wrong_shape(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    path = raw / "events/left/rectify_map.h5"
    with h5py.File(path, "w") as f:
        f["rectify_map"] = np.zeros((100, 100, 2), np.float32)
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, workspace / "out")), path, "(100, 100, 2)")
    assert tree_digest(workspace) == before and not (workspace / "out").exists()


@pytest.mark.fault("bad-value", "convert")
def test_a_missing_labels_file(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    missing = workspace / "nowhere" / "gt.csv"
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, workspace / "out", "--labels", missing)), missing, "labels.csv")
    assert tree_digest(workspace) == before and not (workspace / "out").exists()


@pytest.mark.fault("wrong-blame", "convert")
def test_labels_folder_of_another_sequence(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    """A folder holding one labels.csv is the labels of the sequence its labels.yaml names, and only of it."""
    other = workspace / "other_labels"
    other.mkdir()
    shutil.copy(raw / "labels.csv", other / "labels.csv")
    (other / "labels.yaml").write_text(
        (raw / "labels.yaml").read_text().replace(f"sequence: {SEQ}", "sequence: zurich_city_00_a")
    )
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, workspace / "out", "--labels", other)), other / "labels.csv", "zurich_city_00_a")
    assert tree_digest(workspace) == before and not (workspace / "out").exists()


@pytest.mark.fault("bad-value", "info")
def test_info_reports_a_rectify_map_of_the_wrong_shape(cli, raw: Path) -> None:
    path = raw / "events/left/rectify_map.h5"
    with h5py.File(path, "w") as f:
        f["rectify_map"] = np.zeros((100, 100, 2), np.float32)
    outcome = cli("info", raw)
    assert outcome.code == 1 and f"{path}" in outcome.stdout and "(100, 100, 2)" in outcome.stdout


def _shrink_one_image(raw: Path) -> Path:
    path = sorted((raw / "images/left/rectified").glob("*.png"))[2]
    write_rgb_png(path, np.zeros((480, 640, 3), np.uint8))
    return path


@pytest.mark.fault("bad-value", "convert")
def test_one_image_of_another_size(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    path = _shrink_one_image(raw)
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, workspace / "out")), path, "640x480")
    assert tree_digest(workspace) == before and not (workspace / "out").exists()


@pytest.mark.fault("bad-value", "info")
def test_info_reports_every_image_of_another_size(cli, raw: Path) -> None:
    path = _shrink_one_image(raw)
    outcome = cli("info", raw)
    assert outcome.code == 1 and f"{path}: size 640x480" in outcome.stdout


@pytest.mark.fault("bad-value", "convert")
def test_events_outside_the_sensor(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    """A damaged chunk decodes to any coordinates: x beyond 640 must not index the rectifier's table."""
    path = raw / "events/left/events.h5"
    with EventStream(path) as stream:
        events, offset = stream.read_range(0, stream.n_events), stream.t_offset
    events.x[len(events.x) // 2] = 700
    write_events(path, events, offset)
    before = tree_digest(raw)
    user_error(cli(*convert_args(raw, workspace / "out")), path, "outside the 640x480 sensor")
    assert tree_digest(raw) == before
    assert not (workspace / "out" / SEQ).exists()  # found while converting: only the hidden partial is left


@pytest.mark.fault("bad-value", "convert")
def test_a_sequence_without_frames(cli, user_error, workspace: Path, raw: Path, tree_digest) -> None:
    write_timestamps(raw / "images/timestamps.txt", np.zeros(0, np.int64))
    write_exposure_timestamps(raw / "images/left/exposure_timestamps.txt", np.zeros(0, np.int64), np.zeros(0, np.int64))
    for png in (raw / "images/left/rectified").glob("*.png"):
        png.unlink()
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, workspace / "out")), raw / "images/timestamps.txt", "no frames")
    assert tree_digest(workspace) == before


@pytest.mark.fault("silent", "convert")
@pytest.mark.parametrize("frames", ["2:1000", "1000:"])
def test_frames_reaching_past_the_sequence_are_refused(
    cli, user_error, workspace: Path, raw: Path, frames: str
) -> None:
    """--frames 2:1000 on a short sequence used to be clipped without a word."""
    user_error(cli(*convert_args(raw, workspace / "out", "--frames", frames)), f"--frames {frames}", raw)
    assert not (workspace / "out").exists()


# --- output-path -----------------------------------------------------------------------------------------------------


@pytest.mark.fault("output-path", "convert")
@pytest.mark.parametrize("where", ["out", "parent"])
def test_out_that_is_a_file_or_under_one(cli, user_error, workspace: Path, raw: Path, tree_digest, where: str) -> None:
    blocker = workspace / "blocker"
    blocker.write_text("mine\n")
    out = blocker if where == "out" else blocker / "out"
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, out)), blocker, "in the way")
    assert tree_digest(workspace) == before


@pytest.mark.fault("output-path", "convert")
def test_an_earlier_output_with_a_corrupt_meta_is_refused(
    cli, user_error, workspace: Path, raw: Path, tree_digest
) -> None:
    """OUT/tiny whose meta.yaml cannot be read is not known to be ours (a finished conversion always has a readable
    one, and no partial marker is ever in OUT/<seq>): refused, never removed."""
    out = workspace / "converted"
    (out / SEQ / "meta.yaml").write_text("{{{ not yaml\n")
    before = tree_digest(workspace)
    user_error(cli(*convert_args(raw, out)), out / SEQ, "meta.yaml", "move it away")
    assert tree_digest(workspace) == before
