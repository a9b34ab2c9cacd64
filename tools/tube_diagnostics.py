"""Why a detector's video mAP is what it is: measurements of its tubelets and of the tubes linked from them.

    python tools/tube_diagnostics.py PRED.tubelets.csv [MORE.tubelets.csv ...] --gt CONVERTED_OR_LABELS [--top 20]
        [--tracks] [--ranked 15]

For each tubelet table (class-agnostic, the sanity baselines' setting), against the moving ground truth:
- frame mAP@0.5 and video mAP@0.2 / 0.5 (soft NMS, the paper's) with the table as given, and with each start
  frame cut to its `--top` best tubelets (what `baseline predict` keeps);
- *recall of tubelets*: of the (object, start frame) pairs whose object is on all K frames, the share with a
  tubelet at key-frame IoU >= 0.5 among all given, and among the 10 that tube building takes after the soft NMS;
  and how long such runs of consecutive start frames last (a tube needs 13 start frames for its 15 frames);
- *tubelet consistency*: for the best tubelet on each ground-truth object's K frames (by its key-frame IoU >= 0.5),
  the mean IoU with the ground truth on frame 1, 2, ..., K (a movement head that drifts loses IoU past frame 1);
- *links*: of consecutive start frames where an object has such a tubelet on both, the share whose tubelets
  overlap by mean IoU >= 0.5 over their shared frames (MOC's linking rule): a broken link ends or splits a tube;
- *tubes*: how many are built, their lengths, the share of ground-truth tubes whose best detected tube reaches
  ST-IoU 0.2 / 0.5, the temporal coverage of those best tubes, and the score of true against false tubes
  (score calibration: true tubes must outrank false ones for AP);
- `--ranked N`: the N best-scored tubes (after 3D NMS), each with its length and its ST-IoU with the nearest moving
  and static ground-truth tube: a false tube on a moving object is a fragment of it;
- `--tracks` (GT a converted root): per ground-truth track of 30 frames or more, its length, size, image speed,
  events per pixel in its box (the first window, every 10th frame) and each table's tubelet recall on it.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import numpy as np

from dsecmod.evaluation import evaluate
from dsecmod.evaluation.coded import Coding, code_labels, code_predictions
from dsecmod.evaluation.iou import box_iou_inclusive, tube_iou_matrix
from dsecmod.evaluation.nms import nms
from dsecmod.evaluation.predictions import empty_tubelets, read_predictions
from dsecmod.evaluation.tubes import TubeRules, Tubes, build_tubes, ground_truth_tubes
from dsecmod.evaluation.video_ap import nms_tubes
from dsecmod.labels.collection import LabelSet, load_label_sets


def top_per_start(table: np.ndarray, top: int) -> np.ndarray:
    """The `top` highest-scored tubelets of each (sequence, start frame)."""
    order = np.lexsort((-table["score"], table["start_frame"], table["sequence"]))
    table = table[order]
    key = np.char.add(table["sequence"].astype(str), table["start_frame"].astype(str))
    first = np.r_[True, key[1:] != key[:-1]]
    start = np.maximum.accumulate(np.where(first, np.arange(len(table)), 0))
    return table[np.arange(len(table)) - start < top]


def kept_for_linking(table: np.ndarray, sets: dict) -> np.ndarray:
    """The tubelets that tube building takes: per start frame the top 10 after the soft tubelet NMS."""
    coding = Coding(tuple(sorted(sets)), ("Moving",))
    kept = nms(code_predictions(table, coding, class_agnostic=True).canonical(), TubeRules().nms, TubeRules().top_k)
    out = empty_tubelets(table["boxes"].shape[1], len(kept))
    out["sequence"] = np.array(coding.sequences)[kept.sequence]
    out["start_frame"], out["boxes"], out["score"], out["class"] = kept.frame, kept.boxes, kept.score, "Moving"
    return out


def moving_tracks(sets: dict) -> Iterator[tuple[str, np.ndarray, dict[int, np.ndarray]]]:
    """Every moving ground-truth track: its sequence, its label rows and its box on each frame."""
    for name, s in sets.items():
        moving = s.table[s.table["moving"] == 1]
        for track in np.unique(moving["track_id"]):
            rows = moving[moving["track_id"] == track]
            yield (
                name,
                rows,
                {int(r["frame"]): np.array([r["x1"], r["y1"], r["x2"], r["y2"]], np.float64) for r in rows},
            )


def track_recall(mine: np.ndarray, by_frame: dict[int, np.ndarray], k: int) -> tuple[int, int, list[int]]:
    """For one track and the tubelets of its sequence: the start frames with a tubelet at key-frame IoU >= 0.5,
    the start frames where the track is on all K frames, and the lengths of the runs of consecutive hits."""
    found, pairs, runs, run = 0, 0, [], 0
    for start in range(min(by_frame), max(by_frame) + 1):
        hit = False
        if all(start + q in by_frame for q in range(k)):
            pairs += 1
            cand = mine["boxes"][mine["start_frame"] == start]
            hit = len(cand) > 0 and box_iou_inclusive(cand[:, 0], by_frame[start][None]).max() >= 0.5
            found += hit
        if hit:
            run += 1
        elif run:
            runs, run = runs + [run], 0
    return found, pairs, runs + [run] if run else runs


def recall_and_runs(table: np.ndarray, sets: dict, k: int) -> tuple[float, list[int], int]:
    """Share of (object, start frame) pairs with a tubelet at key-frame IoU >= 0.5, the lengths of the runs of
    consecutive such start frames, and the number of pairs."""
    found, pairs, runs = 0, 0, []
    for name, _, by_frame in moving_tracks(sets):
        f, p, r = track_recall(table[table["sequence"] == name], by_frame, k)
        found, pairs, runs = found + f, pairs + p, runs + r
    return found / max(pairs, 1), runs, pairs


def consistency_and_links(table: np.ndarray, sets: dict, k: int) -> tuple[np.ndarray, float, int]:
    """Mean IoU with the ground truth per tubelet frame (best key-frame match per object and start frame), the
    share of linkable consecutive pairs, and the number of pairs."""
    ious, links = [], []
    for name, _, by_frame in moving_tracks(sets):
        mine = table[table["sequence"] == name]
        best: dict[int, np.ndarray] = {}
        for start in sorted(by_frame):
            if not all(start + q in by_frame for q in range(k)):
                continue
            cand = mine[mine["start_frame"] == start]
            if not len(cand):
                continue
            key_iou = box_iou_inclusive(cand["boxes"][:, 0], by_frame[start][None])[:, 0]
            j = int(np.argmax(key_iou))
            if key_iou[j] < 0.5:
                continue
            best[start] = cand["boxes"][j]
            ious.append(
                [box_iou_inclusive(cand["boxes"][j, q][None], by_frame[start + q][None])[0, 0] for q in range(k)]
            )
        for start, boxes in best.items():
            if start + 1 in best:
                nxt = best[start + 1]
                shared = (
                    np.mean([box_iou_inclusive(nxt[q][None], boxes[q + 1][None])[0, 0] for q in range(k - 1)])
                    if k > 1
                    else box_iou_inclusive(nxt[0][None], boxes[0][None])[0, 0]
                )
                links.append(shared >= 0.5)
    return (
        (np.mean(ious, axis=0) if ious else np.zeros(k)),
        (float(np.mean(links)) if links else float("nan")),
        len(links),
    )


def tube_figures(table: np.ndarray, sets: dict) -> dict[str, float]:
    coding = Coding(tuple(sorted(sets)), ("Moving",))
    kept = {n: sets[n] for n in coding.sequences}
    truth = ground_truth_tubes(code_labels(kept, coding, 1, class_agnostic=True))
    tubes: Tubes = nms_tubes(build_tubes(code_predictions(table, coding, class_agnostic=True).canonical()))
    iou = tube_iou_matrix(
        truth.start, truth.length, truth.offset, truth.boxes, tubes.start, tubes.length, tubes.offset, tubes.boxes
    )
    same = truth.sequence[:, None] == tubes.sequence[None, :]
    iou = np.where(same, iou, 0.0)
    best = iou.max(axis=1) if len(tubes) else np.zeros(len(truth))
    best_tube = iou.argmax(axis=1) if len(tubes) else np.zeros(len(truth), np.int64)
    coverage = []
    for g, t in enumerate(best_tube):
        if len(tubes) and best[g] > 0:
            first = max(truth.start[g], tubes.start[t])
            last = min(truth.start[g] + truth.length[g], tubes.start[t] + tubes.length[t])
            coverage.append((last - first) / truth.length[g])
    true_tube = iou.max(axis=0) >= 0.5 if len(truth) and len(tubes) else np.zeros(len(tubes), np.bool_)
    return {
        "tubes": len(tubes),
        "tube_length_median": float(np.median(tubes.length)) if len(tubes) else 0.0,
        "gt_tubes": len(truth),
        "gt_found@0.2": float(np.mean(best >= 0.2)),
        "gt_found@0.5": float(np.mean(best >= 0.5)),
        "coverage_of_best": float(np.mean(coverage)) if coverage else 0.0,
        "score_true_tubes": float(np.median(tubes.score[true_tube])) if true_tube.any() else float("nan"),
        "score_false_tubes": float(np.median(tubes.score[~true_tube])) if (~true_tube).any() else float("nan"),
        "false_above_best_true": int(np.sum(tubes.score[~true_tube] > tubes.score[true_tube].max()))
        if true_tube.any()
        else len(tubes),
    }


def ranked_tubes(table: np.ndarray, sets: dict, n: int) -> list[str]:
    """The n best tubes after 3D NMS: sequence, score, length, ST-IoU with the nearest moving / static tube."""
    coding = Coding(tuple(sorted(sets)), ("Moving",))
    tubes = nms_tubes(build_tubes(code_predictions(table, coding, class_agnostic=True).canonical()))
    nearest = []
    for moving in (1, 0):
        truth = ground_truth_tubes(code_labels(sets, coding, moving, class_agnostic=True))
        iou = tube_iou_matrix(
            tubes.start, tubes.length, tubes.offset, tubes.boxes, truth.start, truth.length, truth.offset, truth.boxes
        )
        iou = np.where(tubes.sequence[:, None] == truth.sequence[None, :], iou, 0.0)
        nearest.append(iou.max(axis=1) if iou.shape[1] else np.zeros(len(tubes)))
    return [
        f"    {rank:2d} {coding.sequences[tubes.sequence[i]]:<20} score {tubes.score[i]:.3f} length "
        f"{tubes.length[i]:4d}  ST-IoU moving {nearest[0][i]:.2f} static {nearest[1][i]:.2f}"
        for rank, i in enumerate(np.argsort(-tubes.score, kind="stable")[:n])
    ]


def track_table(root: str, tables: dict[str, np.ndarray], k: int) -> list[str]:
    """Per ground-truth track (>= 30 frames) of each converted sequence the tables cover: what makes it easy or
    hard, and each table's share of its start frames with a tubelet at key-frame IoU >= 0.5."""
    from dsecmod.converted import ConvertedSequence
    from dsecmod.labels.canonical import read_labels_or_empty

    lines = []
    names = sorted({n for t in tables.values() for n in set(t["sequence"].tolist())})
    for name in names:
        seq = ConvertedSequence.open(f"{root}/{name}")
        window = seq.window_names[0]
        for _, rows, by_frame in moving_tracks({name: LabelSet(name, *read_labels_or_empty(seq.folder))}):
            if len(rows) < 30:
                continue
            density = []
            for r in rows[::10]:
                counts = seq.windows(seq.row_of(int(r["frame"])), (window,))[window]
                x1, y1, x2, y2 = (int(round(float(r[c]))) for c in ("x1", "y1", "x2", "y2"))
                density.append(counts[:, y1 : y2 + 1, x1 : x2 + 1].sum() / ((x2 - x1 + 1) * (y2 - y1 + 1)))
            centre = np.stack([(rows["x1"] + rows["x2"]) / 2, (rows["y1"] + rows["y2"]) / 2], 1)
            speed = float(np.median(np.hypot(*np.diff(centre, axis=0).T)))
            recall = {}
            for label, t in tables.items():
                found, pairs, _ = track_recall(t[t["sequence"] == name], by_frame, k)
                recall[label] = found / max(pairs, 1)
            lines.append(
                f"    {name:<18} track {int(rows['track_id'][0]):3d} {str(rows['class'][0]):<12} "
                f"{len(rows):4d} frames {np.median(rows['x2'] - rows['x1']):5.1f} px wide {speed:5.2f} "
                f"px/frame {np.mean(density):.3f} events/px  "
                + "  ".join(f"{label} {100 * v:5.1f} %" for label, v in recall.items())
            )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("tubelets", nargs="+")
    parser.add_argument("--gt", required=True)
    parser.add_argument("--top", type=int, default=20)
    parser.add_argument("--ranked", type=int, default=0, help="list the N best tubes of each table")
    parser.add_argument("--tracks", action="store_true", help="per-track figures (GT a converted root)")
    args = parser.parse_args()
    tables = {}
    for path in args.tubelets:
        table = read_predictions(path)
        names = sorted(set(table["sequence"].tolist()))
        sets = {n: s for n, s in load_label_sets(args.gt).items() if n in names}
        k = table["boxes"].shape[1]
        print(f"== {path}: {len(table):,} tubelets, K = {k}, {len(sets)} sequences")
        for label, t in (("as given", table), (f"top {args.top} a start frame", top_per_start(table, args.top))):
            r = evaluate(t, sets, class_agnostic=True)
            print(
                f"  {label:<24} F-mAP@0.5 {100 * r.frame_map:6.2f}  V-mAP@0.2 {100 * r.video_map['0.2']:6.2f}  "
                f"V-mAP@0.5 {100 * r.video_map['0.5']:6.2f}"
            )
        for label, t in (("all given", table), ("top 10 after soft NMS", kept_for_linking(table, sets))):
            recall, runs, pairs = recall_and_runs(t, sets, k)
            print(
                f"  tubelet recall ({label}): {100 * recall:.1f} % of {pairs} (object, start frame) pairs; runs of "
                f"consecutive start frames: {len(runs)}, median {np.median(runs) if runs else 0:.0f}, "
                f"{sum(r >= 13 for r in runs)} long enough for a 15-frame tube"
            )
        per_frame, link_rate, pairs = consistency_and_links(table, sets, k)
        print("  tubelet IoU with the ground truth on frames 1..K: " + " ".join(f"{v:.3f}" for v in per_frame))
        print(f"  linkable consecutive start frames: {100 * link_rate:.1f} % of {pairs}")
        print(
            "  tubes: "
            + ", ".join(
                f"{key} {value:.3g}" if isinstance(value, float) else f"{key} {value}"
                for key, value in tube_figures(table, sets).items()
            )
        )
        if args.ranked:
            print("\n".join(["  best tubes:", *ranked_tubes(table, sets, args.ranked)]))
        tables[path] = table
    if args.tracks:
        print(
            "\n".join(
                [
                    "per track (tubelet recall by table, in the order given):",
                    *track_table(args.gt, {f"#{i}": t for i, t in enumerate(tables.values())}, k),
                ]
            )
        )


if __name__ == "__main__":
    main()
