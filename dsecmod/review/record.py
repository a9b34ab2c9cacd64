"""`dsecmod review`: one converted sequence as a rerun recording, frame by frame.

Timelines: `frame` (the original 0-based frame index) and `time` (the image clock, seconds). Entities:
`rgb` (the aligned RGB as its own PNG bytes), `events/<window>` (each window as an ON/OFF colour image; polarity
histograms as one byte a pixel, a segmentation image whose `/events` context names and colours each level),
`events/points` (optional: the raw events of the longest window, rectified, as points), `boxes/gt/moving`,
`boxes/gt/static`, `boxes/pred`, `boxes/findings`, `findings` (text log), `scalars/...` (events per window,
boxes, predictions, findings per frame). Class colours and names come from an `AnnotationContext` of the
taxonomy. Everything is logged in columns (`send_columns`), a batch of frames per call, and nothing is encoded on
the way, so a 1,000-frame sequence takes seconds, not minutes (tools/bench/bench_review.py).
"""

from __future__ import annotations

import os
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from tqdm import tqdm

from dsecmod.dsec.events import EventStream
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.events.representations import Drawing
from dsecmod.files import output_folder, tmp_path
from dsecmod.geometry.align import EventRectifier
from dsecmod.review.inputs import SEVERITY_RGB, ReviewInputs, drawn_labels
from dsecmod.review.render import LEVEL_RGB, DrawnBox, histogram_levels, level_name, window_image

APPLICATION_ID = "dsecmod"
BATCH_FRAMES = 8
MAX_POINTS_PER_FRAME = 30_000
RGB_FORMAT = rr.components.ImageFormat(width=640, height=480, color_model="RGB", channel_datatype="U8")
LEVEL_FORMAT = rr.components.ImageFormat(width=640, height=480, channel_datatype="U8")
BOX_ENTITIES = ("boxes/gt/moving", "boxes/gt/static", "boxes/pred", "boxes/findings")


@dataclass(frozen=True)
class RecordSummary:
    """What a review logged: frames, boxes, predictions and findings, and the seconds it took."""

    frames: int
    boxes: int
    predictions: int
    findings: int
    seconds: float


def blueprint(window_names: tuple[str, ...], points: bool) -> rrb.Blueprint:
    """RGB with boxes on top, the windows with the same boxes beside each other, time series and findings below."""
    boxes = ["/boxes/**"]
    longest = window_names[-1]
    windows = [
        rrb.Spatial2DView(
            name=w,
            origin="/",
            contents=[f"/events/{w}", *boxes] + (["/events/points"] if points and w == longest else []),
        )
        for w in window_names
    ]
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Spatial2DView(name="RGB", origin="/", contents=["/rgb", *boxes]),
            rrb.Horizontal(*windows),
            rrb.Horizontal(
                rrb.TimeSeriesView(name="events per window", origin="/scalars/events"),
                rrb.TimeSeriesView(name="boxes and findings", origin="/scalars/labels"),
                rrb.TextLogView(name="findings", origin="/findings"),
            ),
            row_shares=[3, 2, 2],
        ),
        rrb.TimePanel(state="expanded"),
        collapse_panels=False,
    )


def annotation_context(inputs: ReviewInputs) -> rr.AnnotationContext:
    """The taxonomy: class id -> name and colour, for every box."""
    return rr.AnnotationContext(
        [
            rr.AnnotationInfo(id=i, label=name, color=color)
            for i, (name, color) in enumerate(zip(inputs.taxonomy.classes, inputs.taxonomy.colors))
        ]
    )


def level_context() -> rr.AnnotationContext:
    """Histogram levels -> their colour and meaning ('ON 1, OFF 0'), for the window images under /events."""
    return rr.AnnotationContext(
        [
            rr.AnnotationInfo(id=k, label=level_name(k), color=tuple(int(c) for c in rgb))
            for k, rgb in enumerate(LEVEL_RGB)
        ]
    )


def record(inputs: ReviewInputs, rec: rr.RecordingStream, points: bool = False, progress: bool = True) -> RecordSummary:
    """Log the whole review of `inputs` into `rec` (any sink: file, viewer, server)."""
    started = time.perf_counter()
    seq = inputs.seq
    rec.log("/", annotation_context(inputs), static=True)
    rec.log("/events", level_context(), static=True)
    frames = inputs.frames
    times = seq.frames.t_us[inputs.rows] * 1e-6

    def index(select: np.ndarray | slice = slice(None)) -> list[rr.TimeColumn]:
        return [rr.TimeColumn("frame", sequence=frames[select]), rr.TimeColumn("time", duration=times[select])]

    shown = frame_boxes(inputs)
    _send_boxes(shown, rec, index())
    n_findings = _send_findings(inputs, rec)
    _send_scalars(inputs, shown, rec, index())
    stream = rectifier = None
    if points:
        stream, rectifier = _raw_events(inputs)
    bar = tqdm(total=len(frames), desc=f"review {seq.name}", unit="frame", disable=not progress, mininterval=0.5)
    with seq.events() as f:
        for a in range(0, len(frames), BATCH_FRAMES):
            rows = inputs.rows[a : a + BATCH_FRAMES]
            select = slice(a, a + len(rows))
            blobs = [seq.rgb_path(r).read_bytes() for r in rows]
            rec.send_columns(
                "rgb",
                indexes=index(select),
                columns=rr.EncodedImage.columns(blob=blobs, media_type=["image/png"] * len(rows)),
            )
            for w in seq.window_names:
                slab = f[w][rows[0] : rows[-1] + 1]
                tensors = [slab[r - rows[0]] for r in rows]
                rec.send_columns(f"events/{w}", indexes=index(select), columns=_window_columns(tensors, inputs.drawing))
            if stream is not None and rectifier is not None:
                _send_points(inputs, rec, rows, stream, rectifier, index(select))
            rec.flush()  # hand the batch to the sink now: memory stays flat whatever the sequence length
            bar.update(len(rows))
    bar.close()
    if stream is not None:
        stream.close()
    n_boxes = int(np.isin(inputs.labels["frame"], frames).sum())
    n_predictions = 0 if inputs.predictions is None else int(np.isin(inputs.predictions["frame"], frames).sum())
    return RecordSummary(len(frames), n_boxes, n_predictions, n_findings, time.perf_counter() - started)


def _window_columns(tensors: list[np.ndarray], drawing: Drawing) -> rr.ComponentColumnList:
    """Event counts drawn as levels: one byte a pixel (a segmentation image coloured by the /events context);
    anything else as RGB; raw either way (the recording's LZ4 chunk compression shrinks sparse event images ~6x)."""
    if drawing == "levels":
        levels = np.stack([histogram_levels(t) for t in tensors]).reshape(len(tensors), -1)
        return rr.SegmentationImage.columns(buffer=levels, format=[LEVEL_FORMAT] * len(tensors))
    images = np.stack([window_image(t, drawing) for t in tensors]).reshape(len(tensors), -1)
    return rr.Image.columns(buffer=images, format=[RGB_FORMAT] * len(tensors))


@dataclass(frozen=True)
class FrameBoxes:
    """Per box entity, each shown frame's boxes (in frame order), and the class ids of the ground-truth ones."""

    boxes: dict[str, list[list[DrawnBox]]]
    class_ids: dict[str, list[int]]
    decision_coloured: bool = False  # label boxes take the colour of their track's motion decision


def frame_boxes(inputs: ReviewInputs) -> FrameBoxes:
    """Every shown frame's boxes, built once for the box columns and the per-frame counts."""
    boxes: dict[str, list[list[DrawnBox]]] = {e: [] for e in BOX_ENTITIES}
    class_ids: dict[str, list[int]] = {e: [] for e in BOX_ENTITIES}
    for frame in inputs.frames:
        rows = inputs.labels[inputs.labels["frame"] == frame]
        moving = rows["moving"].astype(bool)
        found = inputs.track_findings(int(frame))
        for entity, chosen in (("boxes/gt/moving", moving), ("boxes/gt/static", ~moving)):
            boxes[entity].append(drawn_labels(rows[chosen], inputs.taxonomy, inputs.motion, found))
            class_ids[entity] += [inputs.taxonomy.class_id(str(c)) for c in rows["class"][chosen]]
        boxes["boxes/pred"].append(inputs.prediction_boxes(int(frame)))
        boxes["boxes/findings"].append(inputs.finding_boxes(int(frame)))
    return FrameBoxes(boxes, class_ids, inputs.motion is not None)


def _send_boxes(shown: FrameBoxes, rec: rr.RecordingStream, index: list[rr.TimeColumn]) -> None:
    """One column per box entity: every frame gets its (possibly empty) list, so stale boxes never linger."""
    radii = {"boxes/findings": 1.5, "boxes/pred": 0.5}
    for entity, lists in shown.boxes.items():
        flat = [b for frame_boxes in lists for b in frame_boxes]
        corners = np.array([(b.x1, b.y1, b.x2, b.y2) for b in flat], np.float32).reshape(-1, 4)
        class_ids = shown.class_ids[entity]
        class_coloured = entity == "boxes/gt/moving" and not shown.decision_coloured
        columns = rr.Boxes2D.columns(
            centers=(corners[:, :2] + corners[:, 2:]) / 2,
            half_sizes=(corners[:, 2:] - corners[:, :2]) / 2,
            labels=[b.label for b in flat],
            radii=np.full(len(flat), radii.get(entity, 1.0), np.float32),
            colors=None if class_coloured else np.array([b.color for b in flat], np.uint8).reshape(-1, 3),
            class_ids=class_ids if class_ids else None,
        )
        sizes = [len(x) for x in lists]
        info = rr.AnyValues.columns(info=[b.info for b in flat]) if any(b.info for b in flat) else []
        rec.send_columns(
            entity, indexes=index, columns=[*columns.partition(sizes), *(c.partition(sizes) for c in info)]
        )


def _send_findings(inputs: ReviewInputs, rec: rr.RecordingStream) -> int:
    """The checker's findings as a text log at their frame (sequence-level ones at the first frame shown)."""
    first = int(inputs.frames[0])
    frames = set(inputs.frames.tolist())
    shown = [f for f in inputs.findings if f.frame is None or int(f.frame) in frames]
    if not shown:
        return 0
    level = {"error": rr.TextLogLevel.ERROR, "warning": rr.TextLogLevel.WARN}
    rec.send_columns(
        "findings",
        indexes=[rr.TimeColumn("frame", sequence=[first if f.frame is None else f.frame for f in shown])],
        columns=rr.TextLog.columns(
            text=[
                f"{f.code}" + (f" track {f.track_id}" if f.track_id is not None else "") + f": {f.message}"
                for f in shown
            ],
            level=[level.get(f.severity, rr.TextLogLevel.INFO) for f in shown],
            color=np.array([SEVERITY_RGB[f.severity] for f in shown], np.uint8),
        ),
    )
    return len(shown)


def _send_scalars(inputs: ReviewInputs, shown: FrameBoxes, rec: rr.RecordingStream, index: list[rr.TimeColumn]) -> None:
    seq = inputs.seq
    for w in seq.window_names:
        rec.send_columns(
            f"scalars/events/{w}",
            indexes=index,
            columns=rr.Scalars.columns(scalars=seq.frames.window_events[w][inputs.rows]),
        )
    findings = Counter(f.frame for f in inputs.findings)
    series = {
        "moving_boxes": [len(b) for b in shown.boxes["boxes/gt/moving"]],
        "static_boxes": [len(b) for b in shown.boxes["boxes/gt/static"]],
        "predictions": [len(b) for b in shown.boxes["boxes/pred"]],
        "findings": [findings[int(f)] for f in inputs.frames],
    }
    for name, counts in series.items():
        rec.send_columns(
            f"scalars/labels/{name}", indexes=index, columns=rr.Scalars.columns(scalars=np.array(counts, np.float64))
        )


def _raw_events(inputs: ReviewInputs) -> tuple[EventStream, EventRectifier]:
    """The raw sequence the conversion read (meta.yaml `source`) and its event rectifier into the target frame."""
    source = Path(inputs.seq.meta.source)
    if not (source / "events").exists() and not any(source.glob("*events*")):
        raise DsecmodError(
            "--points needs the raw sequence this was converted from, which is not there",
            source,
            "run review where the raw sequence is, or leave out --points",
        )
    raw = Sequence(source)
    return raw.events(), EventRectifier.create(raw.rectify_map, inputs.seq.target)


def _send_points(
    inputs: ReviewInputs,
    rec: rr.RecordingStream,
    rows: np.ndarray,
    stream: EventStream,
    rectifier: EventRectifier,
    index: list[rr.TimeColumn],
) -> None:
    """The raw events of the longest window at each frame, rectified, at most MAX_POINTS_PER_FRAME (evenly)."""
    w = inputs.seq.window_names[-1]
    positions, colors, lengths = [], [], []
    for r in rows:
        events, _ = rectifier.rectify(
            stream.window(int(inputs.seq.frames.window_t0_us[w][r]), int(inputs.seq.frames.window_t1_us[w][r]))
        )
        keep = np.linspace(0, len(events.x) - 1, min(len(events.x), MAX_POINTS_PER_FRAME)).astype(np.int64)
        positions.append(np.stack([events.x[keep], events.y[keep]], axis=1).astype(np.float32) + 0.5)
        colors.append(np.where(events.p[keep, None] == 1, (255, 64, 32), (32, 128, 255)).astype(np.uint8))
        lengths.append(len(keep))
    rec.send_columns(
        "events/points",
        indexes=index,
        columns=rr.Points2D.columns(
            positions=np.concatenate(positions),
            colors=np.concatenate(colors),
            radii=np.full(sum(lengths), 0.5, np.float32),
        ).partition(lengths),
    )


def save(inputs: ReviewInputs, out: str | Path, points: bool = False, progress: bool = True) -> RecordSummary:
    """Write the review as an .rrd file (no viewer needed), atomically."""
    out = Path(out)
    output_folder(out.parent, "folder of the recording")
    tmp = tmp_path(out)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{inputs.seq.name}")
    try:
        rec.save(tmp, default_blueprint=blueprint(inputs.seq.window_names, points))
        summary = record(inputs, rec, points, progress)
        rec.flush()
        rec.disconnect()
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return summary


def spawn(inputs: ReviewInputs, points: bool = False, progress: bool = True) -> RecordSummary:
    """Start the rerun viewer and stream the review into it."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=inputs.seq.name)
    try:
        rec.spawn(default_blueprint=blueprint(inputs.seq.window_names, points))
    except Exception as exc:  # the viewer binary could not start (no display, not installed)
        raise DsecmodError(
            f"cannot start the rerun viewer ({exc})",
            fix="save a file instead: --save review.rrd, then open it where a display is",
        ) from None
    summary = record(inputs, rec, points, progress)
    rec.flush()
    return summary


def serve(
    inputs: ReviewInputs, web_port: int, points: bool = False, progress: bool = True
) -> tuple[RecordSummary, str]:
    """Serve the review to a web viewer on `web_port` (this process must stay alive while it is watched); the
    summary and the recording's gRPC URL, which the viewer connects to."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=inputs.seq.name)
    url = rec.serve_grpc(default_blueprint=blueprint(inputs.seq.window_names, points), server_memory_limit="25%")
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=url)
    summary = record(inputs, rec, points, progress)
    rec.flush()
    return summary, url
