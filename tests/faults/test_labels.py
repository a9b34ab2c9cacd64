"""Fault cases of `dsecmod labels import | export | check | stats`: unsafe sequence names, bad values, files replaced
without --overwrite, output paths in the way, a checker that stops early, and a killed multi-sequence import."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from dsecmod.files import CRASH_ENV, LOCK_FILE, output_lock
from dsecmod.labels.canonical import LABEL_DTYPE, LabelsMeta, write_labels
from dsecmod.labels.collection import IMPORT_MARKER


def _tube(first: int = 1, n: int = 4, box: tuple[float, ...] = (10, 20, 50, 60)) -> np.ndarray:
    return np.array([[first + k, *box] for k in range(n)], np.float32)


def _pickle(path: Path, gttubes: dict[str, dict[int, list[np.ndarray]]], labels: list[str] | None = None) -> Path:
    """A release-style DSEC-GT.pkl of `gttubes`."""
    names = sorted(gttubes)
    content = {
        "labels": labels or ["Moving"],
        "gttubes": gttubes,
        "nframes": {n: 10 for n in names},
        "resolution": {n: (480, 640) for n in names},
        "train_videos": [names],
        "test_videos": [[]],
    }
    path.write_bytes(pickle.dumps(content, protocol=3))
    return path


def _labels(folder: Path, rows: list[str] | None = None, **meta: object) -> Path:
    """folder/labels.csv (+ labels.yaml, sequence = the folder's name, `meta` keys replaced) of one sequence: a
    valid track, plus raw `rows` appended."""
    table = np.zeros(4, LABEL_DTYPE)
    table["frame"], table["track_id"], table["class"], table["moving"] = np.arange(4), 1, "car", 1
    table["x1"], table["y1"], table["x2"], table["y2"] = 10, 20, 50, 60
    write_labels(folder, table, LabelsMeta(sequence=folder.name, source="test", n_frames=10))
    if rows:
        with (folder / "labels.csv").open("a") as f:
            f.write("".join(r + "\n" for r in rows))
    if meta:
        text = (folder / "labels.yaml").read_text()
        for key, value in meta.items():
            text = "\n".join(f"{key}: {value}" if line.startswith(f"{key}:") else line for line in text.splitlines())
        (folder / "labels.yaml").write_text(text + "\n")
    return folder


# --- unsafe-name -------------------------------------------------------------------------------------------------


@pytest.mark.fault("unsafe-name", "labels import")
@pytest.mark.parametrize("key", ["../../X", "/abs/X", "a/b", "..", "bad name", ""])
def test_pickle_key_cannot_leave_out(cli, user_error, tmp_path: Path, key: str) -> None:
    src = _pickle(tmp_path / "gt.pkl", {key: {0: [_tube()]}})
    user_error(
        cli("labels", "import", "--from", "renet-pkl", src, "--out", tmp_path / "w" / "out"),
        src,
        "cannot name a sequence folder",
    )
    assert [p.name for p in tmp_path.rglob("*")] == ["gt.pkl"] and not Path("/abs").exists()


@pytest.mark.fault("unsafe-name", "labels import")
def test_coco_sequence_cannot_leave_out(cli, user_error, tmp_path: Path) -> None:
    doc = {
        "images": [{"id": 1, "file_name": "rgb/000000.png", "width": 640, "height": 480, "sequence": "../up"}],
        "annotations": [],
        "categories": [{"id": 1, "name": "car"}],
    }
    src = tmp_path / "x.json"
    src.write_text(json.dumps(doc))
    user_error(cli("labels", "import", "--from", "coco", src, "--out", tmp_path / "out"), src, "../up")
    assert not (tmp_path / "out").exists() and not (tmp_path / "up").exists()


@pytest.mark.fault("unsafe-name", "labels import")
def test_cvat_task_name_cannot_leave_out(cli, user_error, tmp_path: Path) -> None:
    src = tmp_path / "x.xml"
    src.write_text(
        "<annotations><meta><task><name>../../up</name><size>5</size></task></meta>"
        '<track id="0" label="car"><box frame="0" xtl="1" ytl="2" xbr="30" ybr="40"/></track></annotations>'
    )
    user_error(cli("labels", "import", "--from", "cvat", src, "--out", tmp_path / "out"), src, "../../up")
    assert not (tmp_path / "out").exists()


@pytest.mark.fault("unsafe-name", "labels import")
def test_mot_folder_name_must_be_safe(cli, user_error, tmp_path: Path) -> None:
    gt = tmp_path / "mot" / "bad name" / "gt" / "gt.txt"
    gt.parent.mkdir(parents=True)
    gt.write_text("1,1,10,20,30,40,1,1,1\n")
    user_error(cli("labels", "import", "--from", "mot", tmp_path / "mot", "--out", tmp_path / "out"), gt, "bad name")


@pytest.mark.fault("unsafe-name", "labels export")
def test_labels_yaml_sequence_must_be_safe(cli, user_error, tmp_path: Path) -> None:
    folder = _labels(tmp_path / "labels" / "seq_a", sequence="../../up")
    user_error(
        cli("labels", "export", "--to", "mot", folder, "--out", tmp_path / "mot"), folder / "labels.yaml", "../../up"
    )
    assert not (tmp_path / "mot").exists()


@pytest.mark.fault("unsafe-name", "labels stats")
def test_folder_name_must_be_safe(cli, user_error, tmp_path: Path) -> None:
    _labels(tmp_path / "labels" / "bad name")
    user_error(cli("labels", "stats", tmp_path / "labels"), "bad name", "labels.csv")


# --- bad-value ---------------------------------------------------------------------------------------------------


@pytest.mark.fault("bad-value", "labels import")
@pytest.mark.parametrize(
    "tube, problem",
    [
        (_tube(box=(10, 20, np.nan, 60)), "finite corners"),
        (_tube(box=(50, 20, 10, 60)), "x2 > x1"),
        (_tube(first=0), "frame 0: the frame must be a whole number >= 1"),
        (np.array([[1.5, 10, 20, 50, 60]], np.float32), "whole number"),
    ],
)
def test_pickle_values_are_checked_at_import(cli, user_error, tmp_path: Path, tube: np.ndarray, problem: str) -> None:
    src = _pickle(tmp_path / "gt.pkl", {"seq_a": {0: [_tube(), tube]}})
    user_error(cli("labels", "import", "--from", "renet-pkl", src, "--out", tmp_path / "out"), src, "seq_a", problem)
    assert not (tmp_path / "out" / "seq_a").exists()


@pytest.mark.fault("bad-value", "labels import")
def test_renet_round_trip_of_dsec_mod_labels_is_readable(cli, tmp_path: Path) -> None:
    _labels(tmp_path / "labels" / "synth_day")
    first, second = tmp_path / "a.pkl", tmp_path / "b.pkl"
    assert (
        cli(
            "labels", "export", "--to", "renet-pkl", tmp_path / "labels", "--out", first, "--split-file", "synthetic"
        ).code
        == 0
    )
    assert cli("labels", "import", "--from", "renet-pkl", first, "--out", tmp_path / "back").code == 0
    assert "taxonomy: dsec-mod" in (tmp_path / "back" / "synth_day" / "labels.yaml").read_text()
    check = cli("labels", "check", tmp_path / "back")
    assert not check.traceback and "error" not in check.stderr and check.code == 0, check.stderr
    assert cli("labels", "export", "--to", "renet-pkl", tmp_path / "back", "--out", second).code == 0
    assert first.read_bytes() == second.read_bytes()


@pytest.mark.fault("bad-value", "labels import")
def test_pickle_labels_of_no_taxonomy(cli, user_error, tmp_path: Path) -> None:
    src = _pickle(tmp_path / "gt.pkl", {"seq_a": {0: [_tube()]}}, labels=["kite"])
    user_error(cli("labels", "import", "--from", "renet-pkl", src, "--out", tmp_path / "out"), src, "no known taxonomy")


@pytest.mark.fault("bad-value", "labels import")
@pytest.mark.parametrize("field, value", [("w", -20.0), ("x", np.nan), ("h", np.inf)])
def test_dsec_det_bad_boxes_are_refused(
    cli, user_error, workspace: Path, tree_digest, field: str, value: float
) -> None:
    from dsecmod.dsec.sequence import Sequence

    seq = workspace / "raw" / "tiny"
    stamps = Sequence(seq).frame_timing.timestamps_us
    tracks = np.zeros(
        2,
        [
            ("t", "<u8"),
            ("x", "<f4"),
            ("y", "<f4"),
            ("w", "<f4"),
            ("h", "<f4"),
            ("class_id", "u1"),
            ("class_confidence", "<f4"),
            ("track_id", "<u4"),
        ],
    )
    tracks["t"], tracks["x"], tracks["y"], tracks["w"], tracks["h"] = stamps[:2], 100, 100, 40, 30
    tracks[field][1] = value
    src = workspace / "tracks.npy"
    np.save(src, tracks)
    before = tree_digest(workspace)
    message = user_error(
        cli("labels", "import", "--from", "dsec-det", src, "--sequence", seq, "--out", workspace / "out"),
        src,
        "need finite x, y and w, h > 0",
    )
    assert "outside" not in message
    assert tree_digest(workspace) == before


@pytest.mark.fault("bad-value", "labels stats")
@pytest.mark.parametrize(
    "damage, file, problem",
    [
        (
            lambda f: (f / "labels.csv").write_bytes((f / "labels.csv").read_bytes() + b"4,0,1,caf\xe9,1,2,30,40,1\n"),
            "labels.csv",
            "not UTF-8",
        ),
        (
            lambda f: (f / "labels.yaml").write_bytes(b"sequence: seq_\xff\nsource: x\n"),
            "labels.yaml",
            "labels metadata",
        ),
        (lambda f: _labels(f, ["4,0,2147483648,car,1,2,30,40,1"]), "labels.csv", "track_id 2147483648 is outside"),
        (lambda f: _labels(f, ["2147483648,0,2,car,1,2,30,40,1"]), "labels.csv", "frame 2147483648 is outside"),
        (lambda f: _labels(f, n_frames='"abc"'), "labels.yaml", "'n_frames' is 'abc'"),
        (lambda f: _labels(f, n_frames=2**40), "labels.yaml", "'n_frames'"),
        (lambda f: _labels(f, sequence="[a, b]"), "labels.yaml", "'sequence' is ['a', 'b']"),
        (lambda f: _labels(f, image_width="true"), "labels.yaml", "'image_width'"),
        (lambda f: _labels(f, taxonomy="kites"), "labels.yaml", "unknown taxonomy"),
    ],
)
def test_bad_labels_are_one_clear_error(
    cli, user_error, tmp_path: Path, tree_digest, damage, file: str, problem: str
) -> None:
    folder = _labels(tmp_path / "labels" / "seq_a")
    damage(folder)
    before = tree_digest(tmp_path)
    user_error(cli("labels", "stats", folder), folder / file, problem)
    assert tree_digest(tmp_path) == before


# --- data-loss and output-path -----------------------------------------------------------------------------------


@pytest.mark.fault("data-loss", "labels import")
def test_import_replaces_nothing_without_overwrite(cli, user_error, tmp_path: Path, tree_digest) -> None:
    src = _pickle(tmp_path / "gt.pkl", {"seq_a": {0: [_tube()]}})
    _labels(tmp_path / "out" / "seq_a", ["9,0,7,car,1,2,30,40,1"])  # someone's own labels
    before = tree_digest(tmp_path)
    user_error(
        cli("labels", "import", "--from", "renet-pkl", src, "--out", tmp_path / "out"),
        tmp_path / "out" / "seq_a" / "labels.csv",
        "--overwrite",
    )
    assert tree_digest(tmp_path) == before
    assert cli("labels", "import", "--from", "renet-pkl", src, "--out", tmp_path / "out", "--overwrite").code == 0
    assert "9,0,7" not in (tmp_path / "out" / "seq_a" / "labels.csv").read_text()


@pytest.mark.fault("data-loss", "labels export")
@pytest.mark.parametrize("fmt, out", [("coco", "x.json"), ("renet-pkl", "x.pkl"), ("mot", "mot"), ("cvat", "x.xml")])
def test_export_replaces_nothing_without_overwrite(cli, user_error, tmp_path: Path, fmt: str, out: str) -> None:
    labels = _labels(tmp_path / "labels" / "synth_day")
    target = tmp_path / out / "synth_day.txt" if fmt == "mot" else tmp_path / out
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(b"not ours")
    split = ("--split-file", "synthetic") if fmt == "renet-pkl" else ()
    user_error(cli("labels", "export", "--to", fmt, labels, "--out", tmp_path / out, *split), target, "--overwrite")
    assert target.read_bytes() == b"not ours"
    assert cli("labels", "export", "--to", fmt, labels, "--out", tmp_path / out, *split, "--overwrite").code == 0
    assert target.read_bytes() != b"not ours"


@pytest.mark.fault("output-path", "labels import")
@pytest.mark.parametrize("under", ["", "sub"])
def test_import_out_in_the_way_of_a_file(cli, user_error, tmp_path: Path, tree_digest, under: str) -> None:
    src = _pickle(tmp_path / "gt.pkl", {"seq_a": {0: [_tube()]}})
    (tmp_path / "file").write_text("x")
    before = tree_digest(tmp_path)
    user_error(
        cli("labels", "import", "--from", "renet-pkl", src, "--out", tmp_path / "file" / under),
        tmp_path / "file",
        "in the way of a file",
    )
    assert tree_digest(tmp_path) == before


@pytest.mark.fault("output-path", "labels export")
@pytest.mark.parametrize("fmt, out", [("coco", "x.json"), ("renet-pkl", "x.pkl"), ("mot", "mot"), ("cvat", "c")])
def test_export_out_under_a_file(cli, user_error, tmp_path: Path, fmt: str, out: str) -> None:
    labels = _labels(tmp_path / "labels" / "synth_day")
    (tmp_path / "file").write_text("x")
    user_error(
        cli("labels", "export", "--to", fmt, labels, "--out", tmp_path / "file" / out),
        tmp_path / "file",
        "in the way of a file",
    )
    assert (tmp_path / "file").read_text() == "x"


# --- lenient-check -----------------------------------------------------------------------------------------------


@pytest.mark.fault("lenient-check", "labels check")
def test_check_reports_every_bad_row_and_writes_the_report(cli, tmp_path: Path) -> None:
    folder = _labels(
        tmp_path / "labels" / "seq_a",
        [
            "4,0,1,kite,10,20,50,60,1",
            "5,0,1,car,nan,20,50,60,1",
            "6,0,1,car,50,20,10,60,1",
            "7,0,1,car,x,20,50,60,1",
            "8,0,1,car,10,20",
            "9,0,1,car,10,20,50,60,7",
            "12,0,1,car,10,20,50,60,1",
        ],
    )
    report = tmp_path / "report.json"
    outcome = cli("labels", "check", folder, "--json", report)
    assert outcome.code == 1 and not outcome.traceback, outcome.stderr
    found = json.loads(report.read_text())["findings"]
    codes = sorted((f["code"], f["frame"]) for f in found if f["severity"] == "error")
    assert codes == [
        ("box-degenerate", 5),
        ("box-degenerate", 6),
        ("frame-outside", 12),
        ("row-malformed", None),
        ("row-malformed", None),
        ("row-malformed", None),
        ("unknown-class", 4),
    ]
    lines = {f["message"].split(":")[0] for f in found if f["code"] == "row-malformed"}
    assert lines == {"labels.csv line 9", "labels.csv line 10", "labels.csv line 11"}


@pytest.mark.fault("lenient-check", "labels check")
@pytest.mark.parametrize("given", ["folder", "csv", "root"])
def test_check_without_sequence_uses_labels_yaml_frame_count(cli, tmp_path: Path, given: str) -> None:
    folder = _labels(tmp_path / "labels" / "seq_a", ["10,0,1,car,10,20,50,60,1"])
    target = {"folder": folder, "csv": folder / "labels.csv", "root": tmp_path / "labels"}[given]
    outcome = cli("labels", "check", target)
    assert outcome.code == 1 and "frame-outside" in outcome.stdout and "frame 10 is not one of" in outcome.stdout


# --- crash -------------------------------------------------------------------------------------------------------


@pytest.mark.fault("crash", "labels import")
def test_killed_import_reruns_into_the_same_bytes(
    cli, cli_process, user_error, relative_digest, tmp_path: Path
) -> None:
    src = _pickle(tmp_path / "gt.pkl", {f"seq_{c}": {0: [_tube(), _tube(3, box=(5, 5, 25, 35))]} for c in "abc"})
    args = ("labels", "import", "--from", "renet-pkl", src)
    assert cli(*args, "--out", tmp_path / "clean").code == 0
    killed = cli_process(*args, "--out", tmp_path / "out", env={CRASH_ENV: "labels.import@2"})
    assert killed.code == -9, killed.stderr
    assert (tmp_path / "out" / IMPORT_MARKER).is_file() and not (tmp_path / "out" / "seq_c").exists()
    user_error(cli("labels", "stats", tmp_path / "out"), IMPORT_MARKER, "run the same import again")
    assert cli(*args, "--out", tmp_path / "out").code == 0
    assert relative_digest(tmp_path / "out", (LOCK_FILE,)) == relative_digest(tmp_path / "clean", (LOCK_FILE,))


@pytest.mark.fault("concurrency", "labels import")
def test_second_import_into_a_locked_folder(cli, user_error, tmp_path: Path) -> None:
    src = _pickle(tmp_path / "gt.pkl", {"seq_a": {0: [_tube()]}})
    out = tmp_path / "out"
    with output_lock(out):
        user_error(cli("labels", "import", "--from", "renet-pkl", src, "--out", out), out, f"pid {os.getpid()}")
    assert sorted(p.name for p in out.iterdir()) == [LOCK_FILE]
    assert cli("labels", "import", "--from", "renet-pkl", src, "--out", out).code == 0


@pytest.mark.fault("silent", "labels check")
def test_check_of_a_converted_sequence_says_when_the_motion_rules_cannot_run(
    cli, workspace: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The motion rules need the raw events that meta.yaml's source names: converted from a relative path, the
    source is recorded absolute (found from any directory); a source that cannot be found skips them, and says so."""
    raw = workspace / "raw" / "tiny"
    monkeypatch.chdir(workspace)
    assert cli("convert", "raw/tiny", "--out", "conv", "--frames", "0:4", "--quiet").code == 0
    conv = workspace / "conv" / "tiny"
    assert f"source: {raw}" in (conv / "meta.yaml").read_text()
    monkeypatch.chdir(tmp_path)  # another directory: the motion rules still run, without a note
    outcome = cli("labels", "check", conv, "--converted", conv)
    assert "skipped" not in outcome.stdout, outcome.stdout
    meta = conv / "meta.yaml"
    meta.write_text(meta.read_text().replace(f"source: {raw}", "source: raw/tiny"))  # as an earlier dsecmod wrote it
    outcome = cli("labels", "check", conv, "--converted", conv)
    assert "note: tiny: moving-looks-static and static-looks-moving skipped" in outcome.stdout
    assert "relative path" in outcome.stdout and "--sequence" in outcome.stdout
