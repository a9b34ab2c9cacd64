"""The evaluation against a plain re-statement of ACT's / MOC's loops (lists, dicts, one prediction at a time, no
grouping and no numba) on random scenes: frame AP, tube building and video AP must agree exactly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dsecmod.evaluation import evaluate
from dsecmod.evaluation.predictions import empty_detections, empty_tubelets
from dsecmod.labels.canonical import LABEL_DTYPE, LabelsMeta
from dsecmod.labels.collection import LabelSet

CLASSES = ("car", "pedestrian")


# --- the reference: ACT's rules written out one step at a time --------------------------------------------------


def ref_iou(a: list[float], b: list[float]) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0]) + 1
    h = min(a[3], b[3]) - max(a[1], b[1]) + 1
    if w <= 0 or h <= 0:
        return 0.0
    area = lambda r: (r[2] - r[0] + 1) * (r[3] - r[1] + 1)  # noqa: E731
    return w * h / (area(a) + area(b) - w * h)


def ref_ap(outcomes: list[bool], n_gt: int) -> float:
    tp = fp = 0
    points = [(1.0, 0.0)]
    for positive in outcomes:
        tp, fp = tp + positive, fp + (not positive)
        points.append((tp / (tp + fp), tp / n_gt))
    return sum((r1 - r0) * (p1 + p0) / 2 for (p0, r0), (p1, r1) in zip(points, points[1:]))


def ref_nms(
    items: list[tuple[float, list[list[float]]]], threshold: float, top_k: int | None = None, mode: str = "soft"
) -> list:
    """items (score, K boxes), the paper's written protocol: walk by falling score; the current top item is kept;
    each later item whose IoU summed over the K frames with it exceeds threshold * K leaves the walk, its score
    times (1 - summed IoU) (soft) or dropped (hard); then sort by the new scores and keep the top k."""
    order = sorted(items, key=lambda it: -it[0])
    if mode == "none":
        return order[:top_k]
    done = []
    while order:
        best, order = order[0], order[1:]
        done.append(best)
        k = len(best[1])
        walk = []
        for o in order:
            total = sum(ref_iou(best[1][q], o[1][q]) for q in range(k))
            if total <= threshold * k:
                walk.append(o)
            elif mode == "soft":
                done.append((o[0] * (1 - total), o[1]))
        order = walk
    return sorted(done, key=lambda it: -it[0])[:top_k]


def ref_frame_nms(dets: list[tuple], mode: str = "soft") -> list[tuple]:
    """Per-frame boxes (seq, frame, cls, score, box) after NMS 0.6 per frame and class."""
    frames: dict[tuple, list] = {}
    for s, f, c, score, box in dets:
        frames.setdefault((s, f, c), []).append((score, [box]))
    return [
        (s, f, c, score, boxes[0])
        for (s, f, c), items in frames.items()
        for score, boxes in ref_nms(items, 0.6, mode=mode)
    ]


def ref_frame_ap(dets: list[tuple], gts: list[tuple], cls: str, threshold: float) -> float:
    """dets (seq, frame, cls, score, box), gts (seq, frame, cls, box): ACT's frameAP for one class."""
    gt: dict[tuple, list] = {}
    for s, f, c, box in gts:
        if c == cls:
            gt.setdefault((s, f), []).append(box)
    n_gt = sum(len(v) for v in gt.values())
    outcomes = []
    for s, f, _c, _score, box in sorted((d for d in dets if d[2] == cls), key=lambda d: (-d[3], d[0], d[1], *d[4])):
        positive = False
        if (s, f) in gt:
            ious = [ref_iou(g, box) for g in gt[(s, f)]]
            best = int(np.argmax(ious))
            if ious[best] >= threshold:
                positive = True
                del gt[(s, f)][best]
                if not gt[(s, f)]:
                    del gt[(s, f)]
        outcomes.append(positive)
    return ref_ap(outcomes, n_gt)


def ref_spread(tubelets: list[tuple], mode: str = "soft") -> list[tuple]:
    """Tubelets (seq, start, cls, score, K boxes) -> per-frame boxes after NMS 0.6 per frame and class."""
    return ref_frame_nms(
        [(s, start + q, c, score, box) for s, start, c, score, boxes in tubelets for q, box in enumerate(boxes)], mode
    )


def ref_tubes(tubelets: list[tuple], k: int, mode: str = "soft") -> list[tuple]:
    """MOC's tube building for every (sequence, class): (seq, cls, score, first frame, [boxes per frame])."""
    out = []
    for s, c in sorted({(t[0], t[2]) for t in tubelets}):
        mine = [t for t in tubelets if t[0] == s and t[2] == c]
        by_frame: dict[int, list] = {}
        for t in mine:
            by_frame.setdefault(t[1], []).append((t[3], t[4]))
        finished, current = [], []
        for frame in range(min(by_frame), max(by_frame) + 1):
            fresh = ref_nms(by_frame.get(frame, []), 0.6, top_k=10, mode=mode)
            current.sort(key=lambda tube: -np.mean([x[1][0] for x in tube]))
            done = []
            for i, tube in enumerate(current):
                last_frame, (_, last_boxes) = tube[-1]
                offset = frame - last_frame
                if offset < k:
                    ious = [
                        np.mean([ref_iou(f[1][q], last_boxes[q + offset]) for q in range(k - offset)]) for f in fresh
                    ]
                else:
                    ious = [ref_iou(f[1][0], last_boxes[k - 1]) for f in fresh]
                valid = [j for j, v in enumerate(ious) if v >= 0.5]
                if valid:
                    j = max(valid, key=lambda j: (fresh[j][0], -j))
                    tube.append((frame, fresh.pop(j)))
                elif offset >= k:
                    done.append(i)
            for i in reversed(done):
                finished.append(current.pop(i))
            current += [[(frame, f)] for f in fresh]
        for tube in finished + current:
            score = float(np.mean([x[1][0] for x in tube]))
            begin, end = tube[0][0], tube[-1][0] + k - 1
            if score < 0.005 or end + 1 - begin < 15:
                continue
            sums = np.zeros((end + 1 - begin, 4))
            counts = np.zeros(end + 1 - begin)
            for frame, (_, boxes) in tube:
                for q in range(k):
                    sums[frame - begin + q] += boxes[q]
                    counts[frame - begin + q] += 1
            out.append((s, c, score, begin, sums / counts[:, None]))
    return out


def ref_tube_iou(start_a: int, boxes_a: np.ndarray, start_b: int, boxes_b: np.ndarray) -> float:
    first, last = max(start_a, start_b), min(start_a + len(boxes_a), start_b + len(boxes_b)) - 1
    if last < first:
        return 0.0
    spatial = np.mean([ref_iou(boxes_a[f - start_a], boxes_b[f - start_b]) for f in range(first, last + 1)])
    union = max(start_a + len(boxes_a), start_b + len(boxes_b)) - min(start_a, start_b)
    return float(spatial * (last - first + 1) / union)


def ref_video_ap(tubes: list[tuple], gt_tubes: list[tuple], cls: str, threshold: float) -> float:
    """tubes (seq, cls, score, start, boxes) after 3D NMS 0.3 per video; gt_tubes (seq, cls, start, boxes)."""
    kept = []
    for s in sorted({t[0] for t in tubes}):
        order = sorted((t for t in tubes if t[0] == s and t[1] == cls), key=lambda t: -t[2])
        while order:
            best, order = order[0], order[1:]
            kept.append(best)
            order = [o for o in order if ref_tube_iou(best[3], best[4], o[3], o[4]) <= 0.3]
    gt: dict[str, list] = {}
    for s, c, start, boxes in gt_tubes:
        if c == cls:
            gt.setdefault(s, []).append((start, boxes))
    n_gt = sum(len(v) for v in gt.values())
    outcomes = []
    for s, _, _, start, boxes in sorted(kept, key=lambda t: -t[2]):
        positive = False
        if s in gt:
            ious = [ref_tube_iou(g[0], g[1], start, boxes) for g in gt[s]]
            best = int(np.argmax(ious))
            if ious[best] >= threshold:
                positive = True
                del gt[s][best]
                if not gt[s]:
                    del gt[s]
        outcomes.append(positive)
    return ref_ap(outcomes, n_gt) if n_gt else float("nan")


# --- random scenes ------------------------------------------------------------------------------------------------


def scene(seed: int, sequences: int = 2, frames: int = 40, tracks: int = 4) -> dict[str, LabelSet]:
    """Moving tracks with gaps and a few static boxes, over `sequences` sequences."""
    rng = np.random.default_rng(seed)
    sets = {}
    for s in range(sequences):
        rows = []
        for track in range(1, tracks + 1):
            first = int(rng.integers(0, frames // 3))
            length = int(rng.integers(10, frames - first))
            x, y, w, h = rng.uniform(0, 400), rng.uniform(0, 300), rng.uniform(20, 90), rng.uniform(20, 90)
            vx, vy = rng.normal(0, 3, 2)
            cls = CLASSES[track % 2]
            for f in range(first, first + length):
                if rng.random() < 0.05:  # a gap: the track becomes two tubes
                    continue
                t = f - first
                rows.append(
                    (f, 0, track, cls, x + vx * t, y + vy * t, x + vx * t + w, y + vy * t + h, int(rng.random() > 0.1))
                )
        table = np.array(rows, LABEL_DTYPE)
        name = f"seq_{s}"
        sets[name] = LabelSet(name, table[np.lexsort((table["track_id"], table["frame"]))], LabelsMeta(name, "test"))
    return sets


def noisy_boxes(rng: np.random.Generator, box: np.ndarray, jitter: float) -> np.ndarray:
    b = box + rng.normal(0, jitter, 4)
    return np.array([min(b[0], b[2]), min(b[1], b[3]), max(b[0], b[2]), max(b[1], b[3])])


def random_tubelets(sets: dict[str, LabelSet], k: int, seed: int) -> np.ndarray:
    """Per start frame: jittered copies of the ground truth's next K boxes (ends held) plus random ones."""
    rng = np.random.default_rng(seed)
    rows = []
    for name, s in sets.items():
        t = s.table
        for track in np.unique(t["track_id"]):
            mine = t[t["track_id"] == track]
            boxes = np.stack([mine[c] for c in ("x1", "y1", "x2", "y2")], 1).astype(np.float64)
            for i, f in enumerate(mine["frame"]):
                for _ in range(int(rng.integers(1, 3))):
                    seq_boxes = [noisy_boxes(rng, boxes[min(i + q, len(boxes) - 1)], 3.0) for q in range(k)]
                    rows.append((name, int(f), np.array(seq_boxes), rng.random(), str(mine["class"][0])))
        for _ in range(60):
            f = int(rng.integers(0, 40))
            x, y = rng.uniform(0, 500, 2)
            rows.append(
                (
                    name,
                    f,
                    np.array([[x, y, x + 40, y + 40]] * k) + rng.normal(0, 2, (k, 4)).clip(-1, 1),
                    rng.random() * 0.5,
                    CLASSES[int(rng.integers(0, 2))],
                )
            )
    table = empty_tubelets(k, len(rows))
    for i, row in enumerate(rows):
        table[i] = row
    return table


def as_detections(tubelets: np.ndarray) -> np.ndarray:
    """The first box of each tubelet as a per-frame detection."""
    det = empty_detections(len(tubelets))
    det["sequence"], det["frame"], det["score"], det["class"] = (
        tubelets[c] for c in ("sequence", "start_frame", "score", "class")
    )
    for i, c in enumerate(("x1", "y1", "x2", "y2")):
        det[c] = tubelets["boxes"][:, 0, i]
    return det


def reference_inputs(sets: dict[str, LabelSet], table: np.ndarray) -> tuple[list, list, list]:
    gts = [
        (name, int(r["frame"]), str(r["class"]), [float(r[c]) for c in ("x1", "y1", "x2", "y2")])
        for name, s in sets.items()
        for r in s.table
        if r["moving"] == 1
    ]
    tubelets = [
        (
            str(r["sequence"]),
            int(r["start_frame"]),
            str(r["class"]),
            float(r["score"]),
            [list(map(float, b)) for b in r["boxes"]],
        )
        for r in table
    ]
    gt_tubes = []
    for name, s in sets.items():
        moving = s.table[s.table["moving"] == 1]
        for track in np.unique(moving["track_id"]):
            rows = moving[moving["track_id"] == track]
            for run in np.split(rows, np.flatnonzero(np.diff(rows["frame"]) != 1) + 1):
                boxes = np.stack([run[c] for c in ("x1", "y1", "x2", "y2")], 1).astype(np.float64)
                gt_tubes.append((name, str(run["class"][0]), int(run["frame"][0]), boxes))
    return gts, tubelets, gt_tubes


# --- the comparisons ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["soft", "hard"])
@pytest.mark.parametrize(("seed", "k"), [(1, 3), (2, 1), (3, 2)])
def test_tubelets_agree_with_the_reference(seed: int, k: int, mode: str) -> None:
    sets = scene(seed)
    table = random_tubelets(sets, k, seed)
    result = evaluate(table, sets, nms=mode)
    assert result.settings["nms"] == mode
    gts, tubelets, gt_tubes = reference_inputs(sets, table)
    tubes = ref_tubes(tubelets, k, mode)
    assert len(tubes) > 3
    spread = ref_spread(tubelets, mode)
    for cls in CLASSES:
        assert result.per_class[cls].frame_ap == pytest.approx(ref_frame_ap(spread, gts, cls, 0.5), abs=1e-12)
        for t in (0.2, 0.5):
            assert result.per_class[cls].video_ap[f"{t:g}"] == pytest.approx(
                ref_video_ap(tubes, gt_tubes, cls, t), abs=1e-12
            )
    assert 0 < result.frame_map < 1


@pytest.mark.parametrize("mode", ["soft", "hard", "none"])
def test_detections_agree_with_the_reference(mode: str) -> None:
    sets = scene(4, sequences=3)
    det = as_detections(random_tubelets(sets, 1, 4))
    result = evaluate(det, sets, frame_iou=0.6, nms=mode)
    gts, _, gt_tubes = reference_inputs(sets, random_tubelets(sets, 1, 4))
    dets = [
        (
            str(r["sequence"]),
            int(r["frame"]),
            str(r["class"]),
            float(r["score"]),
            [float(r[c]) for c in ("x1", "y1", "x2", "y2")],
        )
        for r in det
    ]
    tubes = ref_tubes([(s, f, c, p, [b]) for s, f, c, p, b in dets], 1, mode)
    for cls in CLASSES:
        expected = ref_frame_ap(ref_frame_nms(dets, mode) if mode != "none" else dets, gts, cls, 0.6)
        assert result.per_class[cls].frame_ap == pytest.approx(expected, abs=1e-12)
        assert result.per_class[cls].video_ap["0.2"] == pytest.approx(
            ref_video_ap(tubes, gt_tubes, cls, 0.2), abs=1e-12
        )


def crossing(frames: int = 40, k: int = 3) -> tuple[dict[str, LabelSet], np.ndarray]:
    """Car A stands at x 100..139 while car B drives across it at 4 px a frame; exact tubelets, A's scored 0.9 and
    B's 0.8. Where B passes A their tubelets overlap by IoU > 0.6 on every frame: hard NMS drops B's, soft NMS
    keeps them with negative scores, so B's tube either breaks in two or runs through."""
    rows = []
    for f in range(frames):
        rows.append((f, 0, 1, "car", 100, 200, 139, 239, 1))
        rows.append((f, 0, 2, "car", 20 + 4 * f, 200, 59 + 4 * f, 239, 1))
    sets = {"seq_0": LabelSet("seq_0", np.array(rows, LABEL_DTYPE), LabelsMeta("seq_0", "test"))}
    table = empty_tubelets(k, 2 * (frames - k + 1))
    for start in range(frames - k + 1):
        for i, (track, score) in enumerate(((1, 0.9), (2, 0.8))):
            boxes = [[r[4], r[5], r[6], r[7]] for r in rows if r[2] == track and start <= r[0] < start + k]
            table[2 * start + i] = ("seq_0", start, np.array(boxes, np.float64), score, "car")
    return sets, table


def test_the_default_is_the_papers_soft_nms_not_hard() -> None:
    """The reference of the paper's protocol (soft) tells the default apart from hard NMS: on a scene where two
    cars cross, every figure of the default matches it, and hard NMS moves frame AP and video AP away from it."""
    sets, table = crossing()
    gts, tubelets, gt_tubes = reference_inputs(sets, table)
    soft, hard = evaluate(table, sets), evaluate(table, sets, nms="hard")
    for threshold, key in ((0.2, "0.2"), (0.5, "0.5")):
        paper = ref_video_ap(ref_tubes(tubelets, 3), gt_tubes, "car", threshold)
        assert soft.per_class["car"].video_ap[key] == pytest.approx(paper, abs=1e-12)
    assert soft.frame_map == pytest.approx(ref_frame_ap(ref_spread(tubelets), gts, "car", 0.5), abs=1e-12)
    assert soft.video_map["0.5"] == pytest.approx(1.0)  # both tubes whole
    assert hard.video_map["0.5"] < 0.75  # B's tube broken where it passes A
    assert hard.frame_map < soft.frame_map  # B's boxes beside A dropped, not kept with a lower score


def test_soft_nms_rescores_instead_of_dropping() -> None:
    """Two boxes on one frame overlapping by IoU 0.8: soft NMS keeps both, the second at score x 0.2; a tubelet
    pair whose IoU summed over K = 2 frames is 1.6 (> 0.6 x 2) gets weight 1 - 1.6 < 0 (ranked below a weaker,
    separate tubelet, then cut by the top k)."""
    from dsecmod.evaluation.coded import CodedBoxes
    from dsecmod.evaluation.nms import nms

    def rows(boxes: list, scores: list) -> CodedBoxes:
        n = len(scores)
        return CodedBoxes(
            np.zeros(n, np.int64),
            np.zeros(n, np.int64),
            np.zeros(n, np.int64),
            np.array(boxes, np.float64),
            np.array(scores),
            np.full(n, -1, np.int64),
        )

    near = [0.0, 0.0, 9.0, 11.0]  # [0,0,9,9] inside it: IoU 100 / 120
    pair = rows([[[0, 0, 9, 9]], [near]], [0.9, 0.8])
    soft = nms(pair, 0.6)
    assert soft.score.tolist() == pytest.approx([0.9, 0.8 * (1 - 100 / 120)])
    assert nms(pair, 0.6, mode="hard").score.tolist() == [0.9]
    assert nms(pair, 0.6, mode="none").score.tolist() == [0.9, 0.8]
    tubelets = rows([[[0, 0, 9, 9]] * 2, [near] * 2, [[50, 50, 59, 59]] * 2], [0.9, 0.8, 0.1])
    kept = nms(tubelets, 0.6, top_k=2)
    assert kept.score.tolist() == pytest.approx([0.9, 0.1])
    assert nms(tubelets, 0.6).score[-1] == pytest.approx(0.8 * (1 - 2 * 100 / 120))


def test_built_tubes_agree_with_the_reference() -> None:
    from dsecmod.evaluation.coded import Coding, code_predictions
    from dsecmod.evaluation.tubes import build_tubes

    sets = scene(5)
    table = random_tubelets(sets, 3, 5)
    coding = Coding(tuple(sorted(sets)), CLASSES)
    ours = build_tubes(code_predictions(table, coding, class_agnostic=False))
    reference = ref_tubes(reference_inputs(sets, table)[1], 3)
    assert len(ours) == len(reference) > 3
    offset = ours.offset
    mine = sorted(
        (
            coding.sequences[ours.sequence[i]],
            coding.classes[ours.cls[i]],
            round(ours.score[i], 12),
            int(ours.start[i]),
            ours.boxes[offset[i] : offset[i] + ours.length[i]].round(6).tolist(),
        )
        for i in range(len(ours))
    )
    theirs = sorted((s, c, round(p, 12), b, boxes.round(6).tolist()) for s, c, p, b, boxes in reference)
    assert mine == theirs


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_frame_ap_with_ties_agrees_with_the_reference(seed: int) -> None:
    """Coarse scores and boxes on a grid: many ties in score, in IoU and exact duplicates; ACT's loop with ties
    broken by (score, sequence, frame, corners) as the evaluation documents (boxes scored as given: the matching's
    tie rule, without NMS's rescoring)."""
    rng = np.random.default_rng(seed)
    grid = lambda n: rng.integers(0, 6, n) * 10.0  # noqa: E731
    rows = [
        (int(f), 1, str(c), x, y, x + 19, y + 19, 1)
        for f, c, x, y in zip(rng.integers(0, 3, 8), rng.choice(CLASSES, 8), grid(8), grid(8))
    ]
    table = np.array([(f, 0, t, c, x1, y1, x2, y2, m) for f, t, c, x1, y1, x2, y2, m in rows], LABEL_DTYPE)
    sets = {"seq_0": LabelSet("seq_0", table, LabelsMeta("seq_0", "test"))}
    n = int(rng.integers(0, 14))
    det = empty_detections(n)
    det["sequence"], det["frame"], det["class"] = "seq_0", rng.integers(0, 3, n), rng.choice(CLASSES, n)
    det["x1"], det["y1"] = grid(n), grid(n)
    det["x2"], det["y2"] = det["x1"] + rng.choice([19, 29], n), det["y1"] + 19
    det["score"] = rng.choice([0.25, 0.5, 0.75], n)
    result = evaluate(det, sets, nms="none")
    gts = [("seq_0", int(r["frame"]), str(r["class"]), [float(r[c]) for c in ("x1", "y1", "x2", "y2")]) for r in table]
    dets = [
        (
            str(r["sequence"]),
            int(r["frame"]),
            str(r["class"]),
            float(r["score"]),
            [float(r[c]) for c in ("x1", "y1", "x2", "y2")],
        )
        for r in det
    ]
    for cls in CLASSES:
        expected = ref_frame_ap(dets, gts, cls, 0.5) if any(g[2] == cls for g in gts) else None
        assert result.per_class[cls].frame_ap == (pytest.approx(expected, abs=1e-12) if expected is not None else None)


@pytest.mark.parametrize("mode", ["soft", "hard"])
def test_release_ground_truth_agrees_with_the_reference(mode: str) -> None:
    """The real release's ground truth (one test sequence of DSEC-GT.pkl) with sparse K = 3 tubelets: jittered
    true ones, near-duplicates and clutter, scored class-agnostic as the release is."""
    from dsecmod.labels.formats import renet_pkl
    from tests.conftest import real_file

    sets = {n: s for n, s in renet_pkl.read(real_file("renet/DSEC-GT.pkl")).sets.items() if n == "zurich_city_13_b"}
    table = random_tubelets(sets, 3, 7)
    table = table[table["start_frame"] + 3 <= sets["zurich_city_13_b"].meta.n_frames]  # none past the last frame
    table["class"] = "Moving"
    result = evaluate(table, sets, class_agnostic=True, nms=mode)
    gts, tubelets, gt_tubes = reference_inputs(sets, table)
    assert result.per_class["Moving"].ground_truth_tubes == len(gt_tubes) == 6
    assert result.frame_map == pytest.approx(ref_frame_ap(ref_spread(tubelets, mode), gts, "Moving", 0.5), abs=1e-12)
    tubes = ref_tubes(tubelets, 3, mode)
    for t in (0.2, 0.5):
        assert result.video_map[f"{t:g}"] == pytest.approx(ref_video_ap(tubes, gt_tubes, "Moving", t), abs=1e-12)
    assert 0 < result.frame_map < 1
