"""What a review shows of one converted sequence: its frames, labels, predictions and the checker's findings.

`review` (rerun) and `preview` (PNG sheets, MP4) read the same inputs the same way; both draw boxes per frame with
`boxes_at`, so a box looks the same in both: moving objects solid in their class colour with a short
`class #track`, static ones dashed, dim and without text (a night street of a dozen parked cars stays legible),
predictions thin with their score, findings thick in red (errors) or amber. With a `labels motion` report, label
boxes take the colour of the track's decision (moving green, static grey, uncertain violet). The full text of a
box (track, flag, the motion decision with its score and evidence, the findings on it) is its `info`, which rerun
shows in the selection panel, not on the image.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsecmod.converted import FRAMES_FILE, ConvertedSequence
from dsecmod.errors import DsecmodError
from dsecmod.events.representations import Drawing, representation_class
from dsecmod.files import read_input_bytes
from dsecmod.labels.canonical import read_labels, read_labels_or_empty
from dsecmod.labels.check import Finding
from dsecmod.labels.taxonomy import Taxonomy, load_taxonomy
from dsecmod.review.render import DrawnBox

SEVERITY_RGB = {"error": (255, 0, 0), "warning": (255, 176, 0), "info": (160, 160, 160)}
PREDICTION_RGB = (255, 255, 255)
REPORT_FIX = "give the JSON written by `dsecmod labels check ... --json REPORT`"
MOTION_FIX = "give the JSON written by `dsecmod labels motion ... --json REPORT`"
DECISION_RGB = {"moving": (40, 220, 90), "static": (150, 150, 150), "uncertain": (190, 90, 255)}


@dataclass(frozen=True)
class ReviewInputs:
    """One sequence to review: the rows shown, its labels, predictions (may be empty) and findings."""

    seq: ConvertedSequence
    rows: np.ndarray  # converted rows to show, in order
    labels: np.ndarray  # LABEL_DTYPE
    taxonomy: Taxonomy
    predictions: np.ndarray | None  # per-frame detections of dsecmod.evaluation for this sequence, or none given
    findings: tuple[Finding, ...]
    motion: dict[int, dict[str, object]] | None = None  # track id -> its `labels motion` decision, where given

    @property
    def drawing(self) -> Drawing:
        """How the event windows are drawn: as the conversion's representation declares."""
        return representation_class(self.seq.meta.representation).drawing

    @property
    def frames(self) -> np.ndarray:
        """Original frame indices of the rows shown."""
        frames: np.ndarray = self.seq.frames.frame[self.rows]
        return frames

    def track_findings(self, frame: int) -> list[Finding]:
        """The findings on a track that concern `frame`: those at it and the track-wide ones."""
        return [f for f in self.findings if f.frame in (frame, None) and f.track_id is not None]

    def label_boxes(self, frame: int) -> list[DrawnBox]:
        return drawn_labels(
            self.labels[self.labels["frame"] == frame], self.taxonomy, self.motion, self.track_findings(frame)
        )

    def prediction_boxes(self, frame: int) -> list[DrawnBox]:
        if self.predictions is None:
            return []
        return [
            DrawnBox(
                float(p["x1"]),
                float(p["y1"]),
                float(p["x2"]),
                float(p["y2"]),
                PREDICTION_RGB,
                f"{p['class']} {p['score']:.2f}",
                dashed=True,
            )
            for p in self.predictions[self.predictions["frame"] == frame]
        ]

    def finding_boxes(self, frame: int) -> list[DrawnBox]:
        """Each finding at `frame` on its region, or on the labelled box of its track."""
        out = []
        for f in self.findings:
            if f.frame != frame:
                continue
            box = f.box
            if box is None and f.track_id is not None:
                hit = self.labels[(self.labels["frame"] == frame) & (self.labels["track_id"] == f.track_id)]
                if len(hit):
                    box = (float(hit["x1"][0]), float(hit["y1"][0]), float(hit["x2"][0]), float(hit["y2"][0]))
            if box is not None:
                x1, y1, x2, y2 = box
                out.append(
                    DrawnBox(float(x1), float(y1), float(x2), float(y2), SEVERITY_RGB[f.severity], f.code, thickness=2)
                )
        return out

    def boxes_at(self, frame: int) -> list[DrawnBox]:
        return self.label_boxes(frame) + self.prediction_boxes(frame) + self.finding_boxes(frame)


def drawn_labels(
    rows: np.ndarray,
    taxonomy: Taxonomy,
    motion: dict[int, dict[str, object]] | None = None,
    findings: list[Finding] | None = None,
) -> list[DrawnBox]:
    """Label rows (LABEL_DTYPE) as boxes to draw: moving solid in the class colour (or the motion decision's) with
    `class #track`, static dashed, dim and unlabelled; the full text in `info`."""
    out = []
    for r in rows:
        track = int(r["track_id"])
        moving = bool(r["moving"])
        color = taxonomy.colors[taxonomy.class_id(str(r["class"]))]
        info = f"{r['class']} #{track}, labelled {'moving' if moving else 'static'}"
        decision = (motion or {}).get(track)
        if decision is not None:
            color = DECISION_RGB.get(str(decision["decision"]), color)
            info += (
                f"; motion: {decision['decision']}, score {float(str(decision['score'])):.2f}, confidence "
                f"{float(str(decision['confidence'])):.2f}: {decision['why']}"
            )
        info += "".join(f"; {f.code}: {f.message}" for f in findings or () if f.track_id == track)
        red, green, blue = color
        out.append(
            DrawnBox(
                float(r["x1"]),
                float(r["y1"]),
                float(r["x2"]),
                float(r["y2"]),
                (red, green, blue) if moving else (red * 2 // 5, green * 2 // 5, blue * 2 // 5),
                f"{r['class']} #{track}" if moving else "",
                dashed=not moving,
                info=info,
            )
        )
    return out


def load_review_inputs(
    folder: str | Path,
    labels: str | Path | None = None,
    predictions: str | Path | None = None,
    report: str | Path | None = None,
    frames: slice | None = None,
    min_score: float = 0.0,
    motion: str | Path | None = None,
) -> ReviewInputs:
    """Open a converted sequence with its labels (or `labels`), predictions scoring at least `min_score`, the
    check report and the `labels motion` report, for this sequence."""
    seq = ConvertedSequence.open(folder)
    table, meta = read_labels(labels) if labels else read_labels_or_empty(seq.folder)
    rows = np.arange(seq.n_frames)
    if frames is not None:
        wanted = seq.frames.frame
        lo = wanted[0] if frames.start is None else frames.start
        hi = wanted[-1] + 1 if frames.stop is None else frames.stop
        rows = rows[(wanted >= lo) & (wanted < hi)]
        if not len(rows):
            raise DsecmodError(
                f"no converted frame in {lo}:{hi}", seq.folder / FRAMES_FILE, f"use frames in {wanted[0]}..{wanted[-1]}"
            )
    detections = None
    if predictions:
        from dsecmod.evaluation.predictions import is_tubelets, read_predictions

        detections = read_predictions(predictions)
        if is_tubelets(detections):
            raise DsecmodError(
                "review shows per-frame detections; this file holds tubelets",
                predictions,
                "give the per-frame detections CSV (`baseline predict` writes it beside the tubelets)",
            )
        detections = detections[(detections["sequence"] == seq.name) & (detections["score"] >= min_score)]
    decisions = read_motion(motion, seq.name) if motion else None
    if decisions and not set(decisions) & set(np.unique(table["track_id"]).tolist()):
        raise DsecmodError(
            f"none of the motion report's {len(decisions)} track ids is a track of these labels",
            motion,
            "give the report `labels motion` wrote for these labels (--labels)",
        )
    return ReviewInputs(
        seq,
        rows,
        table,
        load_taxonomy(meta.taxonomy if meta else "dsec-mod"),
        detections,
        read_findings(report, seq.name) if report else (),
        decisions,
    )


def read_motion(path: str | Path, sequence: str) -> dict[int, dict[str, object]]:
    """Track id -> decision of a `labels motion --json` report, which must be this sequence's: every track's id an
    integer, its decision one of DECISION_RGB's, its score and confidence numbers (NaN where a track had no
    evidence); a value of another type is refused, never rounded onto a track."""
    try:
        report = json.loads(read_input_bytes(path, MOTION_FIX))
        if report.get("report") != "dsecmod labels motion":
            raise KeyError("report")
        tracks = {}
        for i, t in enumerate(report["tracks"]):
            track_id, decision = t["track_id"], t["decision"]
            numbers = [t["score"], t["confidence"]]
            if type(track_id) is not int or decision not in DECISION_RGB or not isinstance(t["why"], str):
                raise ValueError(f"tracks[{i}]: track_id {track_id!r}, decision {decision!r}")
            if not all(type(v) in (int, float) and not math.isinf(v) for v in numbers):  # NaN: no evidence
                raise ValueError(f"tracks[{i}]: score and confidence {numbers!r} must be numbers")
            tracks[track_id] = {k: t[k] for k in ("decision", "score", "confidence", "why")}
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, AttributeError, ValueError) as exc:
        raise DsecmodError(f"not a labels motion report ({exc.__class__.__name__}: {exc})", path, MOTION_FIX) from None
    except RecursionError:
        raise DsecmodError("not a labels motion report (nested too deep to read)", path, MOTION_FIX) from None
    if report.get("sequence") != sequence:
        raise DsecmodError(
            f"the motion report is of sequence {report.get('sequence')}, not {sequence}",
            path,
            "give the report of this sequence",
        )
    return tracks


def read_findings(path: str | Path, sequence: str) -> tuple[Finding, ...]:
    """The findings of `sequence` in a `labels check --json` report."""
    try:
        report = json.loads(read_input_bytes(path, REPORT_FIX))
        found = tuple(
            Finding(**{**f, "box": tuple(f["box"]) if f.get("box") else None})
            for f in report["findings"]
            if f["sequence"] == sequence
        )
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise DsecmodError(f"not a check report ({exc.__class__.__name__}: {exc})", path, REPORT_FIX) from None
    return found
