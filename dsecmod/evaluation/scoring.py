"""`evaluate`: frame mAP and video mAP of predictions against label sets, overall and per illumination.

Ground truth is every moving box (moving = 1) of the label sets; a track's runs of consecutive frames are its
ground-truth tubes. Static boxes (moving = 0) are no ground truth: by default a detection on one is a false
positive (as in the paper, whose ground truth holds no static objects at all); with static="ignore" a detection
that matches no moving object but overlaps a static one by the threshold is left out of the curve. Classes: per
class of the labels' taxonomy, the mean over the classes that have ground truth; or class-agnostic (one class).
Ties in score are broken by a fixed order of the predictions' own fields, so the input order never matters.
NMS (per frame for frame AP, per start frame for tube building) is soft by default, as the paper's code does it
(`nms`). Predictions that cannot be meant for this ground truth (no sequence in common, frames past a sequence's
end: the 0-/1-based slip) are an error unless `allow_unmatched`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.evaluation.ap import Matched
from dsecmod.evaluation.coded import CodedBoxes, Coding, code_labels, code_predictions
from dsecmod.evaluation.frame_ap import frame_detections, match_frames
from dsecmod.evaluation.options import NMS_MODES, STATIC_POLICIES
from dsecmod.evaluation.predictions import AGNOSTIC_CLASS, PREDICTIONS_FIX, check_predictions, is_tubelets
from dsecmod.evaluation.tubes import DEFAULT_TUBE_RULES, TubeRules, build_tubes, ground_truth_tubes
from dsecmod.evaluation.video_ap import match_tubes, nms_tubes
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.protocol import ILLUMINATIONS

VIDEO_IOUS = (0.2, 0.5)
VIDEO_RANGE = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))  # 0.5:0.95, averaged as ACT's videoAP_all
RANGE_KEY = "0.5:0.95"


@dataclass(frozen=True)
class ClassScores:
    """One class's APs (None: no ground truth, so undefined) and what they were computed from."""

    frame_ap: float | None
    video_ap: dict[str, float | None]  # "0.2", "0.5", "0.5:0.95"
    ground_truth_boxes: int
    ground_truth_tubes: int
    detections: int  # per-frame boxes scored (after NMS, for tubelet inputs)
    tubes: int  # detected tubes scored (after 3D NMS)


@dataclass(frozen=True)
class Scores:
    """mAPs (fractions in [0, 1]; None where no class has ground truth) over a set of sequences."""

    sequences: tuple[str, ...]
    frame_map: float | None
    video_map: dict[str, float | None]
    per_class: dict[str, ClassScores]

    def to_json(self, frame_iou: float) -> dict[str, Any]:
        return {
            f"frame_map@{frame_iou:g}": self.frame_map,
            **{f"video_map@{k}": v for k, v in self.video_map.items()},
            "sequences": list(self.sequences),
            "per_class": {
                name: {
                    f"frame_ap@{frame_iou:g}": c.frame_ap,
                    **{f"video_ap@{k}": v for k, v in c.video_ap.items()},
                    "ground_truth_boxes": c.ground_truth_boxes,
                    "ground_truth_tubes": c.ground_truth_tubes,
                    "detections": c.detections,
                    "tubes": c.tubes,
                }
                for name, c in self.per_class.items()
            },
        }


@dataclass(frozen=True)
class EvalResult:
    """What `evaluate` found: the scores over all sequences and per illumination, the settings and warnings."""

    overall: Scores
    per_illumination: dict[str, Scores]
    frame_iou: float
    settings: dict[str, object] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def frame_map(self) -> float | None:
        return self.overall.frame_map

    @property
    def video_map(self) -> dict[str, float | None]:
        return self.overall.video_map

    @property
    def per_class(self) -> dict[str, ClassScores]:
        return self.overall.per_class

    def to_json(self) -> dict[str, Any]:
        return {
            **self.overall.to_json(self.frame_iou),
            "per_illumination": {k: s.to_json(self.frame_iou) for k, s in self.per_illumination.items()},
            "settings": self.settings,
            "warnings": list(self.warnings),
        }


def evaluate(
    predictions: np.ndarray,
    ground_truth: Mapping[str, LabelSet],
    *,
    frame_iou: float = 0.5,
    video_ious: tuple[float, ...] = VIDEO_IOUS,
    class_agnostic: bool = False,
    static: str = "false-positive",
    illumination: Mapping[str, str | None] | None = None,
    rules: TubeRules = DEFAULT_TUBE_RULES,
    nms: str = "soft",
    allow_unmatched: bool = False,
) -> EvalResult:
    """Frame mAP at `frame_iou` and video mAP at `video_ious` and 0.5:0.95 of a detection or tubelet table
    (dsecmod.evaluation.predictions) against label sets by sequence name; per illumination where `illumination`
    names each sequence's (None: unknown). `nms`: soft (the paper's), hard or none (dsecmod.evaluation.nms)."""
    check_predictions(predictions)
    _check_settings(ground_truth, frame_iou, video_ious, static, nms)
    coding = Coding(tuple(sorted(ground_truth)), _classes(ground_truth, predictions, class_agnostic))
    coded, warnings = _predictions_of(predictions, coding, class_agnostic, ground_truth, allow_unmatched)
    sets = {name: ground_truth[name] for name in coding.sequences}
    truth = code_labels(sets, coding, 1, class_agnostic)
    static_boxes = code_labels(sets, coding, 0, class_agnostic)
    if static != "ignore":
        static_boxes = static_boxes.take(np.zeros(0, np.int64))
    shape = (len(coding.sequences), len(coding.classes))
    frame = match_frames(frame_detections(coded, nms), truth, static_boxes, frame_iou, shape)
    thresholds = tuple(sorted(set(video_ious) | set(VIDEO_RANGE)))
    truth_tubes = ground_truth_tubes(truth)
    short = int(np.count_nonzero(truth_tubes.length < rules.min_length))
    if short:
        warnings.append(
            f"{short} of {len(truth_tubes)} ground-truth tubes are shorter than the {rules.min_length} "
            "frames a detected tube needs: no detector can find them (the release has none)"
        )
    video = match_tubes(
        nms_tubes(build_tubes(coded, rules, nms)), truth_tubes, ground_truth_tubes(static_boxes), thresholds, shape
    )
    everything = np.ones(shape[0], np.bool_)
    groups, unknown = _illumination_groups(coding, illumination)
    if illumination is not None and unknown:
        warnings.append(f"illumination unknown, so in no illumination group: {', '.join(unknown)}")
    settings = {
        "nms": nms,
        "class_agnostic": class_agnostic,
        "static": static,
        "frame_iou": frame_iou,
        "video_ious": list(video_ious),
        "tubelets": is_tubelets(predictions),
        "tube_rules": asdict(rules),
    }
    return EvalResult(
        overall=_scores(coding, everything, frame, video, video_ious),
        per_illumination={k: _scores(coding, m, frame, video, video_ious) for k, m in groups.items()},
        frame_iou=frame_iou,
        settings=settings,
        warnings=tuple(warnings),
    )


def _check_settings(
    ground_truth: Mapping[str, LabelSet], frame_iou: float, video_ious: tuple[float, ...], static: str, nms: str
) -> None:
    if not ground_truth:
        raise DsecmodError("no ground-truth sequences to evaluate on", fix="give at least one label set")
    if not all(0 < t <= 1 for t in (frame_iou, *video_ious)):
        raise DsecmodError(f"IoU thresholds must lie in (0, 1], got {frame_iou} and {video_ious}", fix="use e.g. 0.5")
    if static not in STATIC_POLICIES:
        raise DsecmodError(f"unknown static policy '{static}'", fix=f"use one of {', '.join(STATIC_POLICIES)}")
    if nms not in NMS_MODES:
        raise DsecmodError(f"unknown NMS mode '{nms}'", fix=f"use one of {', '.join(NMS_MODES)}")


def _classes(ground_truth: Mapping[str, LabelSet], predictions: np.ndarray, class_agnostic: bool) -> tuple[str, ...]:
    """The classes scored: the ground truth's taxonomy (one for all sequences), or the one agnostic class."""
    if class_agnostic:
        return (AGNOSTIC_CLASS,)
    taxonomies = sorted({s.meta.taxonomy for s in ground_truth.values()})
    if len(taxonomies) != 1:
        raise DsecmodError(
            f"the ground truth mixes taxonomies {taxonomies}",
            fix="evaluate class-agnostic (--class-agnostic) or give labels of one taxonomy",
        )
    classes = load_taxonomy(taxonomies[0]).classes
    unknown = sorted(set(predictions["class"][Coding.codes(predictions["class"], classes) < 0].tolist()))
    if unknown:
        raise DsecmodError(
            f"predictions have classes {', '.join(unknown)}, not in the ground truth's taxonomy "
            f"{taxonomies[0]} ({', '.join(classes)})",
            fix=f"evaluate class-agnostic (--class-agnostic) or {PREDICTIONS_FIX}",
        )
    return classes


def _predictions_of(
    predictions: np.ndarray,
    coding: Coding,
    class_agnostic: bool,
    ground_truth: Mapping[str, LabelSet],
    allow_unmatched: bool,
) -> tuple[CodedBoxes, list[str]]:
    """The coded predictions of sequences with ground truth, and warnings about the rest. Predictions of no known
    sequence at all, or on frames past a sequence's end, are an error (a warning with `allow_unmatched`)."""
    coded = code_predictions(predictions, coding, class_agnostic)
    warnings: list[str] = []
    outside = coded.sequence < 0
    if outside.any():
        names = sorted(set(predictions["sequence"][outside].tolist()))
        message = (
            f"{int(outside.sum())} predictions of {len(names)} sequences without ground truth are left out: "
            f"{', '.join(names[:5])}{' ...' if len(names) > 5 else ''}"
        )
        if outside.all() and not allow_unmatched:
            raise DsecmodError(
                f"no prediction is for a ground-truth sequence: {message}; the ground truth has "
                f"{', '.join(coding.sequences[:5])}{' ...' if len(coding.sequences) > 5 else ''}",
                fix="check the predictions' sequence names (or pass --allow-unmatched)",
            )
        warnings.append(message)
    coded = coded.take(np.flatnonzero(~outside))
    beyond = _beyond_the_end(coded, coding, ground_truth)
    if beyond:
        if not allow_unmatched:
            raise DsecmodError(
                f"predictions for frames past the sequence's end: {'; '.join(beyond)}",
                fix="frames are 0-based like labels.csv (a 1-based source needs frame - 1), or pass --allow-unmatched",
            )
        warnings.append(
            f"predictions for frames past the sequence's end are scored as false positives: {'; '.join(beyond)}"
        )
    coded = coded.canonical()
    silent = [n for i, n in enumerate(coding.sequences) if not np.any(coded.sequence == i)]
    if silent:
        warnings.append(f"no predictions at all for {', '.join(silent)} (every object there is missed)")
    return coded, warnings


def _beyond_the_end(coded: CodedBoxes, coding: Coding, ground_truth: Mapping[str, LabelSet]) -> list[str]:
    """For each sequence of known length with predictions on frames past its last one: what and where."""
    out = []
    last_covered = coded.frame + coded.k - 1
    for code, name in enumerate(coding.sequences):
        n_frames = ground_truth[name].meta.n_frames
        mine = coded.sequence == code
        if n_frames is None or not mine.any():
            continue
        late = mine & (last_covered >= n_frames)
        if late.any():
            out.append(
                f"{int(late.sum())} predictions of {name} reach frame {int(last_covered[late].max())} but it "
                f"has frames 0..{n_frames - 1}"
            )
    return out


def _illumination_groups(
    coding: Coding,
    illumination: Mapping[str, str | None] | None,
) -> tuple[dict[str, np.ndarray], list[str]]:
    """Sequence flags per illumination (day, twilight, night order; only those present), and the unknown ones."""
    if illumination is None:
        return {}, []
    of = [illumination.get(n) for n in coding.sequences]
    groups = {k: np.array([v == k for v in of], np.bool_) for k in ILLUMINATIONS if k in of}
    return groups, [n for n, v in zip(coding.sequences, of) if v not in ILLUMINATIONS]


def _mean(values: np.ndarray) -> float | None:
    """Mean over the defined (non-NaN) values; None when none is."""
    defined = values[~np.isnan(values)]
    return float(defined.mean()) if len(defined) else None


def _defined(value: float) -> float | None:
    return None if np.isnan(value) else float(value)


def _scores(
    coding: Coding, sequences: np.ndarray, frame: Matched, video: dict[float, Matched], video_ious: tuple[float, ...]
) -> Scores:
    """The Scores over the sequences flagged in `sequences`."""
    frame_aps = frame.class_aps(sequences)
    video_aps = {f"{t:g}": video[t].class_aps(sequences) for t in video_ious}
    video_aps[RANGE_KEY] = np.mean([video[t].class_aps(sequences) for t in VIDEO_RANGE], axis=0)
    any_video = next(iter(video.values()))
    boxes = frame.ground_truth[sequences].sum(axis=0)
    tubes = any_video.ground_truth[sequences].sum(axis=0)
    detections, detected_tubes = frame.predictions(sequences), any_video.predictions(sequences)
    per_class = {
        name: ClassScores(
            _defined(frame_aps[c]),
            {k: _defined(v[c]) for k, v in video_aps.items()},
            int(boxes[c]),
            int(tubes[c]),
            int(detections[c]),
            int(detected_tubes[c]),
        )
        for c, name in enumerate(coding.classes)
    }
    return Scores(
        tuple(n for n, chosen in zip(coding.sequences, sequences) if chosen),
        _mean(frame_aps),
        {k: _mean(v) for k, v in video_aps.items()},
        per_class,
    )
