"""Evaluation speed: `evaluate` (frame AP + tube building + video AP) on a large synthetic case against a
straightforward per-detection Python loop of ACT's frame AP (dict of ground truth per frame, numpy IoU of one
detection against that frame's boxes, delete the match) on a subset, compared per detection; each NMS mode
(soft, the paper's and the default; hard; none); and a test split of DSEC-MOD's size scored as RENet's output
comes (2,819 frames, the top 100 K = 3 tubelets of every start frame).

    python tools/bench/bench_eval.py [--frames 10000] [--boxes 50000] [--detections 200000] [--subset 20000]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import Row, best  # noqa: E402

from dsecmod.evaluation import evaluate  # noqa: E402
from dsecmod.evaluation.coded import Coding, code_labels, code_predictions  # noqa: E402
from dsecmod.evaluation.frame_ap import match_frames  # noqa: E402
from dsecmod.evaluation.iou import box_iou_inclusive  # noqa: E402
from dsecmod.evaluation.nms import NMS_MODES  # noqa: E402
from dsecmod.evaluation.predictions import empty_detections, empty_tubelets  # noqa: E402
from dsecmod.labels.canonical import LABEL_DTYPE, LabelsMeta  # noqa: E402
from dsecmod.labels.collection import LabelSet  # noqa: E402

SEQUENCES = 10
CORNERS = ("x1", "y1", "x2", "y2")


def make_case(frames: int, boxes: int, detections: int, seed: int = 0) -> tuple[dict[str, LabelSet], np.ndarray]:
    """Tracks of 100 frames moving a few px a frame; detections = two jittered copies of ground-truth boxes
    (scores 0.5..1) and clutter (scores 0..0.5)."""
    rng = np.random.default_rng(seed)
    per_sequence = frames // SEQUENCES
    n_tracks = boxes // 100
    sets, parts = {}, []
    for s in range(SEQUENCES):
        name = f"seq_{s:02d}"
        rows = []
        for track in range(n_tracks // SEQUENCES):
            first = int(rng.integers(0, per_sequence - 100))
            x, y, w, h = rng.uniform(0, 500), rng.uniform(0, 380), rng.uniform(20, 120), rng.uniform(20, 90)
            vx = rng.normal(0, 2)
            f = np.arange(first, first + 100)
            part = np.zeros(100, LABEL_DTYPE)
            part["frame"], part["track_id"], part["class"], part["moving"] = f, track + 1, "car", 1
            part["x1"], part["y1"] = x + vx * (f - first), y
            part["x2"], part["y2"] = part["x1"] + w, y + h
            rows.append(part)
        table = np.concatenate(rows)
        table = table[np.lexsort((table["track_id"], table["frame"]))]
        sets[name] = LabelSet(name, table, LabelsMeta(name, "bench"))
        parts.append((name, table))
    det = empty_detections(detections)
    truth = np.concatenate([t for _, t in parts])
    names = np.repeat([n for n, _ in parts], [len(t) for _, t in parts])
    copies = np.repeat(np.arange(len(truth)), 2)[: detections // 2]  # two per box while they last, half the detections
    det["sequence"][: len(copies)] = names[copies]
    det["frame"][: len(copies)] = truth["frame"][copies]
    for c in CORNERS:
        det[c][: len(copies)] = truth[c][copies] + rng.normal(0, 4, len(copies))
    clutter = slice(len(copies), detections)
    n = detections - len(copies)
    det["sequence"][clutter] = rng.choice(list(sets), n)
    det["frame"][clutter] = rng.integers(0, per_sequence, n)
    det["x1"][clutter], det["y1"][clutter] = rng.uniform(0, 560, n), rng.uniform(0, 420, n)
    det["x2"][clutter], det["y2"][clutter] = det["x1"][clutter] + 60, det["y1"][clutter] + 50
    x1, x2 = np.minimum(det["x1"], det["x2"]), np.maximum(det["x1"], det["x2"])
    y1, y2 = np.minimum(det["y1"], det["y2"]), np.maximum(det["y1"], det["y2"])
    det["x1"], det["x2"], det["y1"], det["y2"] = x1, x2, y1, y2
    det["score"] = np.where(np.arange(detections) < len(copies), 0.5, 0.0) + 0.5 * rng.random(detections)
    det["class"] = "car"
    return sets, det


def loop_frame_ap(sets: dict[str, LabelSet], det: np.ndarray, threshold: float = 0.5) -> float:
    """ACT's frame AP the plain way: one detection at a time in score order."""
    gt: dict[tuple[str, int], np.ndarray] = {}
    for name, s in sets.items():
        for f in np.unique(s.table["frame"]):
            rows = s.table[s.table["frame"] == f]
            gt[(name, int(f))] = np.stack([rows[c] for c in CORNERS], 1).astype(np.float64)
    n_gt = sum(len(v) for v in gt.values())
    tp = fp = 0
    precision, recall = [1.0], [0.0]
    for i in np.argsort(-det["score"], kind="stable"):
        key = (str(det["sequence"][i]), int(det["frame"][i]))
        box = np.array([[det[c][i] for c in CORNERS]], np.float64)
        positive = False
        if key in gt:
            ious = box_iou_inclusive(gt[key], box)[:, 0]
            j = int(np.argmax(ious))
            if ious[j] >= threshold:
                positive = True
                gt[key] = np.delete(gt[key], j, 0)
                if not len(gt[key]):
                    del gt[key]
        tp, fp = tp + positive, fp + (not positive)
        precision.append(tp / (tp + fp))
        recall.append(tp / n_gt)
    p, r = np.array(precision), np.array(recall)
    return float(np.sum((r[1:] - r[:-1]) * (p[1:] + p[:-1]) / 2))


def ours_frame_ap(sets: dict[str, LabelSet], det: np.ndarray) -> float:
    """Only the frame AP part of `evaluate` (coding, canonical order, grouped matching, the curve)."""
    coding = Coding(tuple(sorted(sets)), ("car",))
    truth = code_labels(sets, coding, 1, class_agnostic=False)
    matched = match_frames(
        code_predictions(det, coding, class_agnostic=False).canonical(),
        truth,
        truth.take(np.zeros(0, np.int64)),
        0.5,
        (len(coding.sequences), 1),
    )
    return float(matched.class_aps(np.ones(len(coding.sequences), np.bool_))[0])


def dsec_mod_test_case(
    frames: int = 2819,
    per_start: int = 100,
    k: int = 3,
    seed: int = 1,
) -> tuple[dict[str, LabelSet], np.ndarray]:
    """Ground truth of the test split's size (5 sequences, 2,819 frames, ~10k boxes) and a detector's output as
    RENet writes it: per start frame its top `per_start` tubelets, jittered copies of the K boxes ahead of every
    object there (scores 0.4..1) and clutter for the rest (scores 0..0.4)."""
    rng = np.random.default_rng(seed)
    sets, _ = make_case(frames, 10_000, 0, seed)
    rows = []
    for name, s in sets.items():
        last = int(s.table["frame"].max()) + 1
        by_track = {int(t): s.table[s.table["track_id"] == t] for t in np.unique(s.table["track_id"])}
        for start in range(last - k + 1):
            boxes = [
                np.stack([part[c][(part["frame"] >= start) & (part["frame"] < start + k)] for c in CORNERS], 1)
                for part in by_track.values()
            ]
            true = [b for b in boxes if len(b) == k][:per_start]
            for b in true:
                rows.append((name, start, b + rng.normal(0, 3, (k, 4)), 0.4 + 0.6 * rng.random(), "car"))
            for _ in range(per_start - len(true)):
                x, y = rng.uniform(0, 560), rng.uniform(0, 420)
                box = np.array([x, y, x + rng.uniform(10, 80), y + rng.uniform(10, 60)])
                rows.append((name, start, box + rng.normal(0, 2, (k, 4)), 0.4 * rng.random(), "car"))
    table = empty_tubelets(k, len(rows))
    for i, row in enumerate(rows):
        table[i] = row
    x1, x2 = (
        np.minimum(table["boxes"][..., 0], table["boxes"][..., 2]),
        np.maximum(table["boxes"][..., 0], table["boxes"][..., 2]),
    )
    y1, y2 = (
        np.minimum(table["boxes"][..., 1], table["boxes"][..., 3]),
        np.maximum(table["boxes"][..., 1], table["boxes"][..., 3]),
    )
    table["boxes"] = np.stack([x1, y1, x2, y2], -1)
    return sets, table


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--boxes", type=int, default=50_000)
    parser.add_argument("--detections", type=int, default=200_000)
    parser.add_argument("--subset", type=int, default=20_000, help="detections the loop baseline scores")
    args = parser.parse_args(argv)
    sets, det = make_case(args.frames, args.boxes, args.detections)
    for mode in NMS_MODES:  # compile the kernels (numba caches them on disk) outside the timing
        evaluate(det[:1000], sets, nms=mode)
    n_boxes = sum(len(s.table) for s in sets.values())
    for mode in NMS_MODES:
        mode_s, mode_result = best(lambda mode=mode: evaluate(det, sets, nms=mode), repeats=3)
        print(
            f"{args.frames} frames, {n_boxes} ground-truth boxes, {len(det)} detections, {mode} NMS: evaluate "
            f"{mode_s:.2f} s (frame AP + tubes + video AP), F-mAP {mode_result.frame_map:.4f}, V-mAP@0.5 "
            f"{mode_result.video_map['0.5']:.4f}, {mode_result.per_class['car'].tubes} tubes"
        )
        if mode == "none":
            ours_s, result = mode_s, mode_result
    tubelets = empty_tubelets(3, len(det))
    for c in ("sequence", "score", "class"):
        tubelets[c] = det[c]
    tubelets["start_frame"] = det["frame"]
    tubelets["boxes"] = np.stack([det[c] for c in CORNERS], 1)[:, None, :]  # the box held over K = 3 frames
    for mode in NMS_MODES:
        tubelets_s, tubelet_result = best(lambda mode=mode: evaluate(tubelets, sets, nms=mode), repeats=3)
        print(
            f"the same as {len(tubelets)} K=3 tubelets (spread over 3 frames + {mode} NMS 0.6 per frame): evaluate "
            f"{tubelets_s:.2f} s, F-mAP {tubelet_result.frame_map:.4f}, V-mAP@0.5 "
            f"{tubelet_result.video_map['0.5']:.4f}"
        )
    dsec_sets, dsec_tubelets = dsec_mod_test_case()
    for mode in NMS_MODES:
        dsec_s, dsec_result = best(lambda mode=mode: evaluate(dsec_tubelets, dsec_sets, nms=mode), repeats=2)
        print(
            f"DSEC-MOD test-split size ({sum(len(s.table) for s in dsec_sets.values())} boxes, "
            f"{len(dsec_tubelets)} K=3 tubelets: the top 100 of each start frame), {mode} NMS: evaluate "
            f"{dsec_s:.2f} s, F-mAP {dsec_result.frame_map:.4f}, V-mAP@0.5 {dsec_result.video_map['0.5']:.4f}"
        )
    subset_sets = {n: sets[n] for n in list(sets)[:1]}
    subset = det[det["sequence"] == list(sets)[0]][: args.subset]
    loop_s, loop_ap = best(lambda: loop_frame_ap(subset_sets, subset), repeats=1)
    ours_subset_s, ours_subset = best(lambda: evaluate(subset, subset_sets, nms="none"), repeats=3)
    assert abs(ours_subset.frame_map - loop_ap) < 1e-9, (ours_subset.frame_map, loop_ap)
    frame_s, frame_ap = best(lambda: ours_frame_ap(sets, det), repeats=3)  # as given (the loop's rule)
    assert abs(frame_ap - result.frame_map) < 1e-12
    per_det_loop = loop_s / len(subset)
    print(
        f"frame AP alone: ours {frame_s:.3f} s for {len(det)} detections = {frame_s / len(det) * 1e6:.2f} us per "
        f"detection: {per_det_loop / (frame_s / len(det)):.0f}x the loop"
    )
    per_det_ours = ours_s / len(det)
    print(
        f"loop baseline (frame AP only) on {len(subset)} detections: {loop_s:.2f} s = {per_det_loop * 1e6:.1f} us per "
        f"detection; ours on the same subset {ours_subset_s:.3f} s with video AP too (same frame AP)"
    )
    print(
        f"per detection: ours {per_det_ours * 1e6:.2f} us (everything) vs loop {per_det_loop * 1e6:.1f} us "
        f"(frame AP only): {per_det_loop / per_det_ours:.0f}x; the loop would take ~{per_det_loop * len(det):.0f} s "
        "for the whole case"
    )
    return [
        Row(
            "eval",
            "frame AP + tubes + video AP vs per-detection loop (frame AP only), a detection",
            per_det_loop,
            per_det_ours,
        )
    ]


if __name__ == "__main__":
    main()
