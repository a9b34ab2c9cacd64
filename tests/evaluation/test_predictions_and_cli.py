"""Prediction files (detections CSV, tubelets CSV, MOC/RENet pickle folders) and `dsecmod eval` end to end."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml

from dsecmod.commands import main as cli
from dsecmod.errors import DsecmodError
from dsecmod.evaluation import evaluate
from dsecmod.evaluation.predictions import (
    AGNOSTIC_CLASS,
    empty_detections,
    empty_tubelets,
    read_detections_csv,
    read_moc_pickles,
    read_predictions,
    read_tubelets_csv,
    write_detections_csv,
    write_tubelets_csv,
)
from dsecmod.labels.canonical import LABEL_DTYPE, LabelsMeta, write_labels
from dsecmod.labels.collection import load_label_sets


def random_detections(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    det = empty_detections(n)
    det["sequence"] = rng.choice(["zurich_city_13_a", "synth_day"], n)
    det["frame"] = rng.integers(0, 100, n)
    xy = np.round(rng.uniform(0, 600, (n, 2)), 2)
    det["x1"], det["y1"] = xy[:, 0], xy[:, 1]
    det["x2"], det["y2"] = xy[:, 0] + np.round(rng.uniform(0, 40, n), 2), xy[:, 1] + 12.5
    det["score"] = rng.random(n)
    det["class"] = rng.choice(["car", "pedestrian"], n)
    return det


def test_detections_csv_round_trip(tmp_path: Path) -> None:
    det = random_detections(500)
    path = write_detections_csv(tmp_path / "det.csv", det)
    assert path.read_text().splitlines()[0] == "sequence,frame,x1,y1,x2,y2,score,class"
    back = read_detections_csv(path)
    assert back.dtype == det.dtype and np.array_equal(back, det)
    assert len(read_predictions(write_detections_csv(tmp_path / "none.csv", empty_detections()))) == 0


def test_tubelets_csv_round_trip(tmp_path: Path) -> None:
    det = random_detections(300, seed=1)
    tubelets = empty_tubelets(3, len(det))
    for c in ("sequence", "score", "class"):
        tubelets[c] = det[c]
    tubelets["start_frame"] = det["frame"]
    boxes = (
        np.stack([det[c].astype(np.float64) for c in ("x1", "y1", "x2", "y2")], 1)[:, None, :] + np.arange(3)[:, None]
    )
    tubelets["boxes"] = boxes.round(2)  # the files hold two decimals
    path = write_tubelets_csv(tmp_path / "tubelets.csv", tubelets)
    assert path.read_text().splitlines()[0].startswith("sequence,start_frame,score,class,x1_0,y1_0,x2_0,y2_0,x1_1")
    back = read_tubelets_csv(path)
    assert np.array_equal(back, tubelets)
    with pytest.raises(DsecmodError, match="holds tubelets"):
        read_detections_csv(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("sequence,frame,x1\n", "header is"),
        ("sequence,frame,x1,y1,x2,y2,score,class\ns,0,1,1,5,5,0.5\n", "line 2 has 7 fields"),
        ("sequence,frame,x1,y1,x2,y2,score,class\ns,0,1,1,5,5,0.5,car\ns,zero,1,1,5,5,0.5,car\n", "line 3: 'zero'"),
        ("sequence,frame,x1,y1,x2,y2,score,class\ns,0,9,1,5,5,0.5,car\n", "x2 >= x1"),
        ("sequence,frame,x1,y1,x2,y2,score,class\ns,0,1,1,5,5,nan,car\n", "finite score"),
    ],
)
def test_bad_prediction_files_name_the_problem(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DsecmodError, match=message) as info:
        read_predictions(path)
    assert info.value.path == path


def write_moc_folder(root: Path, video: str, frames: dict[int, dict]) -> Path:
    (root / video).mkdir(parents=True, exist_ok=True)
    for frame, content in frames.items():
        (root / video / f"{frame:05d}.pkl").write_bytes(pickle.dumps(content, protocol=3))
    return root


def test_moc_pickles_become_zero_based_tubelets(tmp_path: Path) -> None:
    k = 2
    row = np.array([[10, 20, 50, 60, 12, 20, 52, 60, 0.7]], np.float32)
    root = write_moc_folder(tmp_path / "inference", "zurich_city_13_a", {1: {1: row}, 2: {1: row, 2: row[:0]}})
    tubelets = read_moc_pickles(root)
    assert len(tubelets) == 2 and tubelets.dtype["boxes"].shape == (k, 4)
    assert tubelets["start_frame"].tolist() == [0, 1] and set(tubelets["class"]) == {AGNOSTIC_CLASS}
    assert tubelets["boxes"][0, 1].tolist() == [12, 20, 52, 60] and tubelets["score"][0] == pytest.approx(0.7)
    named = read_predictions(root, ("car", "pedestrian"))
    assert set(named["class"]) == {"car"}
    with pytest.raises(DsecmodError, match="label key 3"):
        read_predictions(write_moc_folder(tmp_path / "bad", "v", {1: {3: row}}), ("car", "pedestrian"))


def test_hostile_moc_pickle_is_refused(tmp_path: Path) -> None:
    (tmp_path / "run" / "v").mkdir(parents=True)
    (tmp_path / "run" / "v" / "00001.pkl").write_bytes(pickle.dumps({1: print}, protocol=3))
    with pytest.raises(DsecmodError, match="refused to unpickle"):
        read_moc_pickles(tmp_path / "run")


def labelled_root(root: Path) -> Path:
    """Two sequences in DIR/<seq>/labels.csv with synth.yaml naming their illumination."""
    for name, illumination, x in (("seq_day", "day", 100), ("seq_night", "night", 300)):
        rows = [(f, f * 1000, 1, "car", x + f, 50, x + f + 40, 90, 1) for f in range(30)]
        write_labels(root / name, np.array(rows, LABEL_DTYPE), LabelsMeta(name, "test", n_frames=30))
        (root / name / "synth.yaml").write_text(yaml.safe_dump({"illumination": illumination}))
    return root


def test_eval_command_prints_the_paper_table_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = labelled_root(tmp_path / "labels")
    det = empty_detections(44)
    det["sequence"] = ["seq_day"] * 30 + ["seq_night"] * 14  # night: 14 of its 30 frames, a tube too short to keep
    det["frame"] = list(range(30)) + list(range(14))
    for i, name in enumerate(("x1", "y1", "x2", "y2")):
        det[name] = [(100 + f, 50, 140 + f, 90)[i] for f in range(30)] + [
            (300 + f, 50, 340 + f, 90)[i] for f in range(14)
        ]
    det["score"], det["class"] = 0.9, "car"
    pred = write_detections_csv(tmp_path / "pred.csv", det)
    out = tmp_path / "eval.json"
    assert cli(["eval", "--pred", str(pred), "--gt", str(root), "--by", "illumination", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "F-mAP@0.5" in printed and "V-mAP@0.2" in printed and "night" in printed
    scores = json.loads(out.read_text())
    direct = evaluate(det, load_label_sets(root))
    assert scores["frame_map@0.5"] == pytest.approx(direct.frame_map) == pytest.approx(44 / 60)
    assert scores["per_illumination"]["day"]["frame_map@0.5"] == 1.0
    assert scores["per_illumination"]["night"]["frame_map@0.5"] == pytest.approx(14 / 30)
    assert scores["per_illumination"]["night"]["video_map@0.2"] == 0.0
    assert scores["video_map@0.5"] == pytest.approx(0.5)  # one of the two tubes found, at precision 1
    assert all(0 <= scores[k] <= 1 for k in ("frame_map@0.5", "video_map@0.2", "video_map@0.5"))
    assert scores["per_class"]["car"]["ground_truth_boxes"] == 60


def test_eval_command_split_file_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = labelled_root(tmp_path / "labels")
    pred = write_detections_csv(tmp_path / "pred.csv", empty_detections())
    split = tmp_path / "split.yaml"
    split.write_text(yaml.safe_dump({"name": "mine", "train": ["seq_day"], "test": ["seq_night"]}))
    out = tmp_path / "eval.json"
    assert (
        cli(
            [
                "eval",
                "--pred",
                str(pred),
                "--gt",
                str(root),
                "--split",
                "test",
                "--split-file",
                str(split),
                "--json",
                str(out),
            ]
        )
        == 0
    )
    assert json.loads(out.read_text())["sequences"] == ["seq_night"]
    capsys.readouterr()
    assert cli(["eval", "--pred", str(pred), "--gt", str(root), "--split", "test"]) == 1  # not DSEC-MOD names
    assert "use --part all" in capsys.readouterr().err
    assert cli(["eval", "--pred", str(tmp_path / "missing.csv"), "--gt", str(root)]) == 1
    assert "predictions file not found" in capsys.readouterr().err
    for name in ("seq_day", "seq_night"):
        (root / name / "synth.yaml").unlink()
    assert cli(["eval", "--pred", str(pred), "--gt", str(root), "--by", "illumination"]) == 1
    assert "illumination of no sequence is known" in capsys.readouterr().err


def test_release_ground_truth_scores_one_on_the_test_split(
    realdata: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from dsecmod.labels.collection import write_label_sets
    from dsecmod.labels.formats import renet_pkl

    sets = renet_pkl.read(realdata / "renet" / "DSEC-GT.pkl").sets
    write_label_sets(tmp_path / "labels", sets)
    det = empty_detections(sum(len(s.table) for s in sets.values()))
    tables = [s.table for s in sets.values()]
    det["sequence"] = np.repeat(list(sets), [len(t) for t in tables])
    truth = np.concatenate(tables)
    for c in ("frame", "x1", "y1", "x2", "y2", "class"):
        det[c] = truth[c]
    det["score"] = 1.0
    every = evaluate(det, sets)
    # ground-truth tubes are the release's: 698 tubes, 54,068 boxes
    assert every.per_class["Moving"].ground_truth_tubes == 698 and every.per_class["Moving"].ground_truth_boxes == 54068
    assert every.frame_map == 1.0
    pred = write_detections_csv(tmp_path / "gt_as_pred.csv", det)
    out = tmp_path / "test.json"
    assert (
        cli(["eval", "--pred", str(pred), "--gt", str(tmp_path / "labels"), "--split", "test", "--json", str(out)]) == 0
    )
    scores = json.loads(out.read_text())
    assert len(scores["sequences"]) == 5 and scores["per_class"]["Moving"]["ground_truth_tubes"] == 122
    assert (scores["frame_map@0.5"], scores["video_map@0.2"], scores["video_map@0.5"]) == (1.0, 1.0, 1.0)
    assert "of 11 sequences without ground truth are left out" in capsys.readouterr().err  # the train sequences


def test_eval_command_reads_a_moc_folder_class_agnostic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = labelled_root(tmp_path / "labels")
    frames = {}
    for start in range(28):  # K = 3 tubelets over seq_day's 30 frames, pickles named by 1-based start frame
        boxes = [[100 + f, 50, 140 + f, 90] for f in range(start, start + 3)]
        frames[start + 1] = {1: np.array([sum(boxes, []) + [0.8]], np.float32)}
    folder = write_moc_folder(tmp_path / "inference", "seq_day", frames)
    out = tmp_path / "eval.json"
    assert cli(["eval", "--pred", str(folder), "--gt", str(root), "--json", str(out)]) == 0
    assert "scored class-agnostic" in capsys.readouterr().out
    scores = json.loads(out.read_text())
    # seq_day found whole, seq_night not at all: recall 1/2 at precision 1, one of two tubes
    assert scores["frame_map@0.5"] == pytest.approx(0.5) and scores["video_map@0.5"] == pytest.approx(0.5)
    assert list(scores["per_class"]) == [AGNOSTIC_CLASS]
    assert cli(["eval", "--pred", str(folder), "--gt", str(root), "--pickle-taxonomy", "dsec-mod"]) == 0
    assert "car" in capsys.readouterr().out


def test_eval_refuses_predictions_that_cannot_be_meant_for_the_ground_truth(
    realdata: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The release's test ground truth given back 1-based (the typical slip) stops with the sequence and frame
    range; misnamed sequences only stop when none is known; --allow-unmatched scores them; --nms is recorded."""
    from dsecmod.labels.collection import write_label_sets
    from dsecmod.labels.formats import renet_pkl

    sets = {n: s for n, s in renet_pkl.read(realdata / "renet" / "DSEC-GT.pkl").sets.items() if n == "zurich_city_13_b"}
    write_label_sets(tmp_path / "labels", sets)
    truth = sets["zurich_city_13_b"].table
    det = empty_detections(len(truth))
    det["sequence"] = "zurich_city_13_b"
    for c in ("frame", "x1", "y1", "x2", "y2", "class"):
        det[c] = truth[c]
    det["score"] = np.linspace(1, 0.5, len(det))
    det["frame"] += 1  # 1-based
    pred = write_detections_csv(tmp_path / "one_based.csv", det)
    labels = str(tmp_path / "labels")
    assert cli(["eval", "--pred", str(pred), "--gt", labels]) == 1
    err = capsys.readouterr().err
    assert "predictions of zurich_city_13_b reach frame 313 but it has frames 0..312" in err and "0-based" in err
    out = tmp_path / "eval.json"
    assert (
        cli(["eval", "--pred", str(pred), "--gt", labels, "--allow-unmatched", "--nms", "hard", "--json", str(out)])
        == 0
    )
    assert "past the sequence's end are scored as false positives" in capsys.readouterr().err
    report = json.loads(out.read_text())
    # off by one frame scores nearly as well (slow objects): why the slip must stop the evaluation, not pass
    assert report["settings"]["nms"] == "hard" and 0.5 < report["frame_map@0.5"] < 1
    det["frame"] -= 1
    det["sequence"] = "zurich_city_13_x"
    misnamed = write_detections_csv(tmp_path / "misnamed.csv", det)
    assert cli(["eval", "--pred", str(misnamed), "--gt", labels]) == 1
    err = capsys.readouterr().err
    assert "no prediction is for a ground-truth sequence" in err and "zurich_city_13_x" in err
    assert "the ground truth has zurich_city_13_b" in err
    known = det.copy()
    known["sequence"] = "zurich_city_13_b"
    mixed = write_detections_csv(tmp_path / "mixed.csv", np.concatenate([known, det[:10]]))
    assert cli(["eval", "--pred", str(mixed), "--gt", labels, "--json", str(out)]) == 0
    assert (
        "10 predictions of 1 sequences without ground truth are left out: zurich_city_13_x" in capsys.readouterr().err
    )
    assert json.loads(out.read_text())["settings"]["nms"] == "soft"
