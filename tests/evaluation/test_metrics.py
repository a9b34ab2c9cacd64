"""Frame AP, tubes and video AP on small cases computed by hand, invariances and degenerate inputs."""

from __future__ import annotations

import numpy as np
import pytest

from dsecmod.errors import DsecmodError
from dsecmod.evaluation import evaluate
from dsecmod.evaluation.ap import pr_to_ap
from dsecmod.evaluation.iou import box_iou_inclusive, tube_iou
from dsecmod.evaluation.predictions import empty_detections, empty_tubelets
from dsecmod.labels.canonical import LABEL_DTYPE, LabelsMeta
from dsecmod.labels.collection import LabelSet

CORNERS = ("x1", "y1", "x2", "y2")


def labels(rows: list[tuple], name: str = "seq") -> dict[str, LabelSet]:
    """rows (frame, track, class, x1, y1, x2, y2[, moving])."""
    table = np.array([(r[0], 0, r[1], r[2], *r[3:7], r[7] if len(r) > 7 else 1) for r in rows], LABEL_DTYPE)
    return {name: LabelSet(name, table, LabelsMeta(name, "test"))}


def detections(rows: list[tuple], name: str = "seq") -> np.ndarray:
    """rows (frame, class, score, x1, y1, x2, y2)."""
    det = empty_detections(len(rows))
    for i, (frame, cls, score, *box) in enumerate(rows):
        det[i] = (name, frame, *box, score, cls)
    return det


def track(frames: range, track_id: int = 1, cls: str = "car", x: float = 100, moving: int = 1) -> list[tuple]:
    """A 40x30 box moving 2 px a frame."""
    return [(f, track_id, cls, x + 2 * f, 50, x + 2 * f + 39, 79, moving) for f in frames]


def as_detections(rows: list[tuple], score: float = 1.0) -> list[tuple]:
    return [(r[0], r[2], score, *r[3:7]) for r in rows]


def test_iou_counts_inclusive_pixels() -> None:
    # 10x10 boxes (pixels 0..9) shifted by 5: 50 shared pixels of 150
    assert box_iou_inclusive(np.array([[0, 0, 9, 9]]), np.array([[5, 0, 14, 9]]))[0, 0] == pytest.approx(1 / 3)
    # exactly half: a true positive at 0.5 with ACT's areas (with x2 - x1 areas it would be 81/171 < 0.5)
    gt = labels([(0, 1, "car", 0, 0, 9, 9)])
    assert evaluate(detections([(0, "car", 0.9, 0, 0, 9, 19)]), gt).frame_map == 1.0
    assert evaluate(detections([(0, "car", 0.9, 0, 0, 9, 20)]), gt).frame_map == 0.0


def test_pr_to_ap_integrates_trapezoids_from_precision_one() -> None:
    # points (p, r): (1, 0) -> (1, .5) -> (.5, .5) -> (2/3, 1)
    assert pr_to_ap(np.array([1, 0.5, 2 / 3]), np.array([0.5, 0.5, 1])) == pytest.approx(0.5 + 0.5 * (0.5 + 2 / 3) / 2)


def test_ground_truth_as_predictions_scores_one() -> None:
    rows = track(range(30)) + track(range(5, 40), 2, "pedestrian", x=300) + track(range(20), 3, x=10, moving=0)
    gt = labels(rows)
    result = evaluate(detections(as_detections([r for r in rows if r[7] == 1])), gt)
    assert result.frame_map == 1.0
    assert result.video_map == {"0.2": 1.0, "0.5": 1.0, "0.5:0.95": 1.0}
    assert result.per_class["car"].ground_truth_tubes == 1 and result.per_class["pedestrian"].ground_truth_boxes == 35
    assert result.per_class["bus"].frame_ap is None  # no ground truth: undefined, not in the mean


def test_shifted_missing_duplicated_and_low_scored_by_hand() -> None:
    gt = labels(
        [
            (0, 1, "car", 0, 0, 39, 39),
            (0, 2, "car", 100, 0, 139, 39),
            (1, 1, "car", 0, 0, 39, 39),
            (1, 2, "car", 100, 0, 139, 39),
        ]
    )
    exact = [
        (0, "car", 0.9, 0, 0, 39, 39),
        (0, "car", 0.8, 100, 0, 139, 39),
        (1, "car", 0.7, 0, 0, 39, 39),
        (1, "car", 0.6, 100, 0, 139, 39),
    ]
    assert evaluate(detections(exact), gt).frame_map == 1.0
    # missing two of four: precision 1 up to recall 0.5
    assert evaluate(detections(exact[:2]), gt).frame_map == pytest.approx(0.5)
    # the second shifted by 30 px (IoU 10/70): a false positive; curve (1, .25) (.5, .25) (2/3, .5) (.75, .75)
    shifted = [exact[0], (0, "car", 0.8, 130, 0, 169, 39), *exact[2:]]
    expected = 0.25 * 1 + 0 + 0.25 * (0.5 + 2 / 3) / 2 + 0.25 * (2 / 3 + 0.75) / 2
    assert evaluate(detections(shifted), gt).frame_map == pytest.approx(expected)
    # a duplicate of the best box ranked second: (1, .25) (.5, .25) (2/3, .5) (.75, .75) (.8, 1)
    # (as given: --nms none; the default soft NMS rescores the duplicate by 1 - IoU = 0, so it ranks last: AP 1)
    duplicated = [exact[0], (0, "car", 0.85, 0, 0, 39, 39), *exact[1:]]
    expected = 0.25 + 0.25 * (0.5 + 2 / 3) / 2 + 0.25 * (2 / 3 + 0.75) / 2 + 0.25 * (0.75 + 0.8) / 2
    assert evaluate(detections(duplicated), gt, nms="none").frame_map == pytest.approx(expected)
    assert evaluate(detections(duplicated), gt).frame_map == 1.0
    assert evaluate(detections(duplicated), gt, nms="hard").frame_map == 1.0
    # a false positive scored below every true one changes nothing; scored above, it halves the first step
    assert evaluate(detections([*exact, (0, "car", 0.1, 300, 300, 339, 339)]), gt).frame_map == 1.0
    top_fp = [(0, "car", 0.95, 300, 300, 339, 339), *exact]
    expected = 0 + 0.25 * (0 + 0.5) / 2 + 0.25 * (0.5 + 2 / 3) / 2 + 0.25 * (2 / 3 + 0.75) / 2 + 0.25 * (0.75 + 0.8) / 2
    assert evaluate(detections(top_fp), gt).frame_map == pytest.approx(expected)


def test_order_of_predictions_does_not_matter() -> None:
    rng = np.random.default_rng(0)
    rows = track(range(40)) + track(range(40), 2, "pedestrian", x=200)
    gt = labels(rows)
    det = detections(as_detections(rows))
    det["score"] = rng.choice([0.3, 0.6, 0.9], len(det))  # many ties
    det["x1"] += rng.normal(0, 4, len(det)).clip(-8, 8)
    extra = detections([(int(f), "car", 0.6, 400, 300, 450, 350) for f in rng.integers(0, 40, 30)])
    table = np.concatenate([det, extra])
    first = evaluate(table, gt).to_json()
    for seed in range(3):
        assert evaluate(table[np.random.default_rng(seed).permutation(len(table))], gt).to_json() == first
    assert 0 < first["frame_map@0.5"] < 1


def test_static_objects_are_false_positives_or_left_out() -> None:
    gt = labels([(0, 1, "car", 0, 0, 39, 39), (0, 2, "car", 100, 0, 139, 39, 0)])
    det = detections([(0, "car", 0.9, 100, 0, 139, 39), (0, "car", 0.8, 0, 0, 39, 39)])
    assert evaluate(det, gt).frame_map == pytest.approx(1 * (0 + 0.5) / 2)  # (p, r): (1, 0) -> (0, 0) -> (.5, 1)
    assert evaluate(det, gt, static="ignore").frame_map == 1.0
    # a detection that matches the moving object is still a true positive under "ignore"
    assert evaluate(det[1:], gt, static="ignore").frame_map == 1.0


def test_degenerate_inputs_have_defined_results() -> None:
    gt = labels(track(range(20)))
    nothing = evaluate(empty_detections(), gt)
    assert nothing.frame_map == 0.0 and nothing.video_map["0.5"] == 0.0
    assert any("no predictions" in w for w in nothing.warnings)
    static_only = labels(track(range(20), moving=0))
    result = evaluate(detections(as_detections(track(range(20)))), static_only)
    assert result.frame_map is None and result.video_map["0.2"] is None and result.to_json()["frame_map@0.5"] is None
    elsewhere = detections(as_detections(track(range(20))), name="elsewhere")
    with pytest.raises(DsecmodError, match="no prediction is for a ground-truth sequence.*elsewhere.*has seq"):
        evaluate(elsewhere, gt)
    other = evaluate(elsewhere, gt, allow_unmatched=True)
    assert other.frame_map == 0.0 and any("without ground truth are left out: elsewhere" in w for w in other.warnings)
    with pytest.raises(DsecmodError, match="not in the ground truth's taxonomy"):
        evaluate(detections([(0, "Moving", 0.9, 0, 0, 9, 9)]), gt)
    one_box = detections([(0, "Moving", 0.9, *track(range(1))[0][3:7])])
    assert evaluate(one_box, gt, class_agnostic=True).frame_map == pytest.approx(1 / 20)  # precision 1 to recall 1/20


def test_tubelet_frames_go_through_nms_and_link_into_one_tube() -> None:
    rows = track(range(30))
    gt = labels(rows)
    k = 3
    tubelets = empty_tubelets(k, 28)
    for start in range(28):
        boxes = [rows[start + q][3:7] for q in range(k)]
        tubelets[start] = ("seq", start, boxes, 0.5 + 0.01 * start, "car")
    result = evaluate(tubelets, gt)
    # each frame gets up to 3 identical boxes; soft NMS keeps all 84, the copies at score x (1 - IoU) = 0, below
    # every true one; hard NMS keeps one a frame: no duplicate false positives either way
    assert result.per_class["car"].detections == 84
    assert (
        result.frame_map == pytest.approx(1.0) and result.video_map["0.5"] == 1.0 and result.per_class["car"].tubes == 1
    )
    hard = evaluate(tubelets, gt, nms="hard")
    assert hard.per_class["car"].detections == 30 and hard.frame_map == 1.0 and hard.video_map["0.5"] == 1.0


def test_tubes_end_after_k_frames_without_extension_and_short_ones_drop() -> None:
    rows = track(range(40))
    gt = labels(rows)
    frames = [f for f in range(40) if f not in (25, 26)]  # two frames missed
    one_frame = evaluate(detections(as_detections([rows[f] for f in frames])), gt)
    # K = 1: the gap ends the tube: 0..24 (25 frames) and 27..39 (13 frames, dropped: < 15)
    assert one_frame.per_class["car"].tubes == 1
    # ST-IoU 25/40 = 0.625: a hit at 0.5, 0.55, 0.6 of the ten thresholds 0.5:0.95
    assert one_frame.video_map["0.5"] == 1.0 and one_frame.video_map["0.5:0.95"] == pytest.approx(0.3)
    k = 3
    tubelets = empty_tubelets(k, len(frames))
    for i, start in enumerate(frames):
        tubelets[i] = ("seq", start, [rows[min(start + q, 39)][3:7] for q in range(k)], 0.9, "car")
    bridged = evaluate(tubelets, gt)
    assert bridged.per_class["car"].tubes == 1 and bridged.video_map["0.5"] == 1.0  # K = 3 bridges 3 start frames
    short = detections(as_detections(rows[:14]))
    assert evaluate(short, gt).per_class["car"].tubes == 0  # 14 frames < 15
    short_truth = evaluate(short, labels(rows[:14]))
    assert short_truth.video_map["0.2"] == 0.0 and any(
        "1 of 1 ground-truth tubes are shorter" in w for w in short_truth.warnings
    )
    faint = detections(as_detections(rows, score=0.004))
    assert evaluate(faint, gt).per_class["car"].tubes == 0  # mean score < 0.005


def test_tube_iou_is_temporal_iou_times_mean_spatial_iou() -> None:
    box = np.array([[0.0, 0, 9, 9]] * 10)
    assert tube_iou(0, 10, box, 5, 10, box) == pytest.approx(5 / 15)
    half = np.array([[5.0, 0, 14, 9]] * 10)
    assert tube_iou(0, 10, box, 0, 10, half) == pytest.approx(1 / 3)
    assert tube_iou(0, 10, box, 10, 10, box) == 0.0


def test_video_ap_three_d_nms_and_temporal_overlap() -> None:
    rows = track(range(40))
    gt = labels(rows)
    # a second tube 12 px aside over 30 frames: per frame IoU 0.54 (kept by NMS 0.6, not linked into the first),
    # ST-IoU 30/40 x 0.54 > 0.3 with the first: 3D NMS removes it, so it is no false positive
    aside = [(r[0], r[2], 0.8, r[3] + 12, r[4], r[5] + 12, r[6]) for r in rows[:30]]
    assert evaluate(detections(aside), gt).per_class["car"].tubes == 1
    both = evaluate(detections(as_detections(rows, 0.9) + aside), gt)
    assert both.per_class["car"].tubes == 1 and both.per_class["car"].detections == 70 and both.video_map["0.2"] == 1.0
    # a tube over the first 16 of 40 frames: temporal IoU 0.4: a hit at 0.2, a miss at 0.5
    partial = evaluate(detections(as_detections(rows[:16])), gt)
    assert partial.video_map["0.2"] == 1.0 and partial.video_map["0.5"] == 0.0
