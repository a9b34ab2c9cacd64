"""`dsecmod review --save`: the recording read back with rerun's own reader holds what the sequence holds."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from dsecmod.commands import main
from dsecmod.converted import ConvertedSequence
from dsecmod.labels.canonical import read_labels
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.review.record import MAX_POINTS_PER_FRAME
from dsecmod.review.render import LEVEL_RGB, LEVELS, window_image


def read_rrd(path: Path) -> dict[str, list[dict]]:
    """entity path -> rows (time columns and components) of the recording in `path`; image bytes as numpy."""
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1  # the default layout travels along
    rows: dict[str, list[dict]] = defaultdict(list)
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        for i in range(batch.num_rows):
            row = {}
            for name, column in zip(batch.schema.names, batch.columns):
                if name.endswith((":blob", ":buffer")):  # one blob per row: list<list<uint8>>
                    row[name] = column[i].values[0].values.to_numpy()
                elif pa.types.is_duration(column.type):
                    row[name] = column.cast(pa.int64())[i].as_py()  # ns
                else:
                    row[name] = column[i].as_py()
            rows[chunk.entity_path].append(row)
    return rows


@pytest.fixture(scope="module")
def night(converted_root: Path) -> Path:
    return converted_root / "synth_night"


@pytest.fixture(scope="module")
def report(night: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("report") / "night.json"
    main(["labels", "check", str(night), "--converted", str(night), "--json", str(path)])
    return path


@pytest.fixture(scope="module")
def recording(night: Path, report: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[dict]]:
    out = tmp_path_factory.mktemp("review") / "night.rrd"
    assert main(["review", str(night), "--report", str(report), "--save", str(out), "--quiet"]) == 0
    assert not out.with_name("night.rrd.tmp").exists()
    return read_rrd(out)


def test_entities_and_frames(recording: dict[str, list[dict]], night: Path) -> None:
    seq = ConvertedSequence.open(night)
    expected = {
        "/rgb",
        "/boxes/gt/moving",
        "/boxes/gt/static",
        "/boxes/pred",
        "/boxes/findings",
        "/findings",
        *(f"/events/{w}" for w in seq.window_names),
        *(f"/scalars/events/{w}" for w in seq.window_names),
        "/scalars/labels/moving_boxes",
        "/scalars/labels/findings",
    }
    assert expected <= set(recording)
    assert "/events/points" not in recording
    for entity in ("/rgb", "/events/interval", "/boxes/gt/moving", "/scalars/events/interval"):
        assert [r["frame"] for r in recording[entity]] == seq.frames.frame.tolist(), entity
    times = [r["time"] for r in recording["/rgb"]]
    assert times[1] - times[0] == pytest.approx(np.diff(seq.frames.t_us[:2])[0] * 1000, rel=1e-9)  # ns


def test_images_are_the_sequence_s(recording: dict[str, list[dict]], night: Path) -> None:
    seq = ConvertedSequence.open(night)
    row = 7
    assert recording["/rgb"][row]["EncodedImage:blob"].tobytes() == seq.rgb_path(row).read_bytes()
    # histograms go in as one-byte levels; the /events annotation context colours them as preview draws them
    levels = recording["/events/interval"][row]["SegmentationImage:buffer"].reshape(480, 640)
    np.testing.assert_array_equal(LEVEL_RGB[levels], window_image(seq.windows(row)["interval"], "levels"))
    (context,) = recording["/events"]
    infos = {e["class_id"]: e["class_description"]["info"] for e in context["AnnotationContext:context"][0]}
    assert len(infos) == len(LEVEL_RGB) and infos[LEVELS + 2]["label"] == "ON 1, OFF 2"
    assert tuple(infos[LEVELS + 2]["color"].to_bytes(4, "big")[:3]) == tuple(LEVEL_RGB[LEVELS + 2])  # RGBA
    counts = [r["Scalars:scalars"][0] for r in recording["/scalars/events/exposure"]]
    assert counts == seq.frames.window_events["exposure"].tolist()


def test_boxes_of_a_chosen_frame(recording: dict[str, list[dict]], night: Path) -> None:
    table, _ = read_labels(night)
    taxonomy = load_taxonomy()
    frame = int(np.bincount(table["frame"]).argmax())  # the busiest frame
    for entity, moving in (("/boxes/gt/moving", 1), ("/boxes/gt/static", 0)):
        truth = table[(table["frame"] == frame) & (table["moving"] == moving)]
        (row,) = (r for r in recording[entity] if r["frame"] == frame)
        centers, half = (
            np.array(row["Boxes2D:centers"] or np.zeros((0, 2))),
            np.array(row["Boxes2D:half_sizes"] or np.zeros((0, 2))),
        )
        boxes = np.concatenate([centers - half, centers + half], axis=1).reshape(-1, 4)
        expected = np.stack([truth["x1"], truth["y1"], truth["x2"], truth["y2"]], axis=1)
        np.testing.assert_allclose(boxes, expected, atol=1e-3)
        assert (row["Boxes2D:class_ids"] or []) == [taxonomy.class_id(c) for c in truth["class"]]
        # short labels on the image for moving objects only; the full text goes to the selection panel
        assert (row["Boxes2D:labels"] or []) == [
            f"{c} #{t}" if moving else "" for c, t in zip(truth["class"], truth["track_id"])
        ]
        info = row["info"] or []  # the text, then the findings on the track
        assert len(info) == len(truth) and all(
            text.startswith(f"{c} #{t}, labelled {'moving' if moving else 'static'}")
            for text, c, t in zip(info, truth["class"], truth["track_id"])
        )


def test_findings_at_their_frames(recording: dict[str, list[dict]], report: Path) -> None:
    findings = [f for f in json.loads(report.read_text())["findings"] if f["sequence"] == "synth_night"]
    assert findings  # the synthetic night has short tracks and gaps
    logged = recording["/findings"]
    assert len(logged) == len(findings)
    assert sorted(r["frame"] for r in logged) == sorted(f["frame"] if f["frame"] is not None else 0 for f in findings)
    assert all(
        any(f["code"] in text for text in r["TextLog:text"])
        for r, f in zip(
            sorted(logged, key=lambda r: (r["frame"], r["TextLog:text"][0])),
            sorted(findings, key=lambda f: (0 if f["frame"] is None else f["frame"], f["code"])),
        )
    )
    with_box = [f for f in findings if f["track_id"] is not None]
    per_frame = {r["frame"]: len(r["Boxes2D:labels"] or []) for r in recording["/boxes/findings"]}
    assert sum(per_frame.values()) >= 1 and sum(per_frame.values()) <= len(with_box)


def test_frames_and_points(night: Path, tmp_path: Path) -> None:
    out = tmp_path / "part.rrd"
    assert main(["review", str(night), "--frames", "3:7", "--points", "--save", str(out), "--quiet"]) == 0
    rows = read_rrd(out)
    assert [r["frame"] for r in rows["/rgb"]] == [3, 4, 5, 6]
    seq = ConvertedSequence.open(night)
    for r in rows["/events/points"]:
        n = len(r["Points2D:positions"])
        assert 0 < n <= min(MAX_POINTS_PER_FRAME, seq.frames.window_events["interval"][seq.row_of(r["frame"])])


def test_bad_inputs(night: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["review", str(tmp_path), "--save", str(tmp_path / "x.rrd")]) == 1
    assert "not a converted sequence" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["review", str(night), "--report", str(bad), "--save", str(tmp_path / "x.rrd")]) == 1
    err = capsys.readouterr().err
    assert "not a check report" in err and "bad.json" in err
    assert main(["review", str(night), "--frames", "900:910", "--save", str(tmp_path / "x.rrd")]) == 1
    assert "no converted frame" in capsys.readouterr().err
    assert not (tmp_path / "x.rrd").exists()


def test_serve_prints_the_url(night: Path) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "dsecmod",
            "review",
            str(night),
            "--frames",
            "0:3",
            "--serve",
            "--quiet",
            "--web-port",
            "9193",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        line = ""
        while time.monotonic() < deadline and "serving" not in line:
            line = proc.stdout.readline() if proc.stdout else ""
            if proc.poll() is not None:
                break
        assert "serving: open http://localhost:9193/?url=" in line
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_predictions_beside_the_labels(night: Path, tmp_path: Path) -> None:
    from dsecmod.evaluation.predictions import empty_detections, write_detections_csv

    table, _ = read_labels(night)
    moving = table[table["moving"] == 1]
    pred = empty_detections(len(moving))
    pred["sequence"], pred["frame"], pred["class"] = "synth_night", moving["frame"], moving["class"]
    for c in ("x1", "y1", "x2", "y2"):
        pred[c] = moving[c] + 2.0
    pred["score"] = np.linspace(0.9, 0.1, len(moving))
    write_detections_csv(tmp_path / "pred.csv", pred)
    out = tmp_path / "pred.rrd"
    assert main(["review", str(night), "--pred", str(tmp_path / "pred.csv"), "--save", str(out), "--quiet"]) == 0
    rows = read_rrd(out)
    frame = int(moving["frame"][0])
    (row,) = (r for r in rows["/boxes/pred"] if r["frame"] == frame)
    expected = pred[pred["frame"] == frame]
    assert expected["score"].min() >= 0.2  # the first frame's predictions score high: all shown
    assert row["Boxes2D:labels"] == [f"{c} {s:.2f}" for c, s in zip(expected["class"], expected["score"])]
    centers = np.array(row["Boxes2D:centers"])
    np.testing.assert_allclose(centers[:, 0], (expected["x1"] + expected["x2"]) / 2, atol=1e-3)
    # predictions below --min-score (default 0.2) are not shown
    assert sum(r["Scalars:scalars"][0] for r in rows["/scalars/labels/predictions"]) == (pred["score"] >= 0.2).sum()


def test_motion_decisions_colour_the_boxes(night: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """With a `labels motion` report each label box takes its track's decision colour, and the selection panel's
    text holds the decision, its score and its evidence."""
    from dsecmod.review.inputs import DECISION_RGB

    table, _ = read_labels(night)
    tracks = sorted(set(table["track_id"].tolist()))
    decisions = ["moving", "static", "uncertain"]
    report = {
        "report": "dsecmod labels motion",
        "sequence": "synth_night",
        "tracks": [
            {"track_id": t, "decision": decisions[i % 3], "score": 0.5 + i, "confidence": 0.7, "why": f"evidence {t}"}
            for i, t in enumerate(tracks)
        ],
    }
    (tmp_path / "motion.json").write_text(json.dumps(report))
    out = tmp_path / "night.rrd"
    assert main(["review", str(night), "--motion", str(tmp_path / "motion.json"), "--save", str(out), "--quiet"]) == 0
    rows = read_rrd(out)
    decided = {t["track_id"]: t for t in report["tracks"]}
    seen = 0
    for entity, moving in (("/boxes/gt/moving", True), ("/boxes/gt/static", False)):
        for row in rows[entity]:
            truth = table[(table["frame"] == row["frame"]) & (table["moving"] == int(moving))]
            for k, t in enumerate(truth["track_id"].tolist()):
                d = decided[t]
                rgb = np.array(DECISION_RGB[d["decision"]]) * (1 if moving else 2) // (1 if moving else 5)
                packed = int(row["Boxes2D:colors"][k])
                assert [(packed >> s) & 255 for s in (24, 16, 8)] == rgb.tolist()
                assert f"motion: {d['decision']}, score {d['score']:.2f}" in row["info"][k]
                assert f"evidence {t}" in row["info"][k]
                seen += 1
    assert seen == len(table)
    wrong = tmp_path / "other.json"
    wrong.write_text(json.dumps({**report, "sequence": "elsewhere"}))
    assert main(["review", str(night), "--motion", str(wrong), "--save", str(tmp_path / "x.rrd"), "--quiet"]) == 1
    first = report["tracks"][0]
    for bad in (  # refused, never rounded onto a track or drawn from a string
        {**first, "track_id": first["track_id"] + 0.9},
        {**first, "track_id": str(first["track_id"])},
        {**first, "score": "high"},
        {**first, "decision": "maybe"},
    ):
        wrong.write_text(json.dumps({**report, "tracks": [bad, *report["tracks"][1:]]}))
        assert main(["review", str(night), "--motion", str(wrong), "--save", str(tmp_path / "x.rrd"), "--quiet"]) == 1
    wrong.write_text(json.dumps({**report, "tracks": [{**first, "track_id": 10**6 + t} for t in tracks]}))
    assert main(["review", str(night), "--motion", str(wrong), "--save", str(tmp_path / "x.rrd"), "--quiet"]) == 1
    assert "none of the motion report's" in capsys.readouterr().err
    wrong.write_text('{"report": "dsecmod labels motion", "tracks": ' + "[" * 200_000 + "]" * 200_000 + "}")
    assert main(["review", str(night), "--motion", str(wrong), "--save", str(tmp_path / "x.rrd"), "--quiet"]) == 1
    assert "nested too deep" in capsys.readouterr().err
    nan = {**report, "tracks": [{**first, "score": float("nan"), "decision": "uncertain"}]}
    wrong.write_text(json.dumps(nan))  # a track without evidence: NaN, as labels motion writes it
    assert main(["review", str(night), "--motion", str(wrong), "--save", str(tmp_path / "x.rrd"), "--quiet"]) == 0
