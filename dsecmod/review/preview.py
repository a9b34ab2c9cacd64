"""`dsecmod preview`: a quick look without rerun. PNG contact sheets (one row per shown frame: RGB | each window,
boxes and findings drawn) and an MP4 of every frame (RGB | longest window), for people and for docs/."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from dsecmod.dsec.images import write_rgb_png
from dsecmod.errors import DsecmodError
from dsecmod.files import output_folder
from dsecmod.review.inputs import ReviewInputs
from dsecmod.review.render import caption, draw_boxes, window_image

ROWS_PER_SHEET = 6
TILE_SCALE = 0.5


@dataclass(frozen=True)
class PreviewSummary:
    """What `preview` wrote: the contact sheets, the MP4 (None without video) and the frames in it."""

    sheets: tuple[Path, ...]
    video: Path | None
    frames_in_video: int


def frame_row(inputs: ReviewInputs, row: int, tensors: dict[str, np.ndarray], scale: float = TILE_SCALE) -> np.ndarray:
    """One frame as a strip: RGB | window 1 | ... (each scaled by `scale`), the same boxes on every tile."""
    seq = inputs.seq
    frame = int(seq.frames.frame[row])
    boxes = inputs.boxes_at(frame)
    size = (int(640 * scale), int(480 * scale))
    rgb = draw_boxes(cv2.resize(seq.rgb(row), size, interpolation=cv2.INTER_AREA), boxes, scale)
    tiles = [caption(rgb, f"frame {frame}  t {seq.frames.t_us[row] * 1e-6:.3f} s  {seq.illumination or ''}")]
    for w, tensor in tensors.items():
        image = cv2.resize(window_image(tensor, inputs.drawing), size, interpolation=cv2.INTER_AREA)
        tiles.append(caption(draw_boxes(image, boxes, scale), f"{w}: {seq.frames.window_events[w][row]:,} events"))
    return np.concatenate(tiles, axis=1)


def contact_sheets(inputs: ReviewInputs, out: Path, every: int, progress: bool = True) -> tuple[Path, ...]:
    """sheet_000.png, ...: every `every`-th shown frame, ROWS_PER_SHEET frames a sheet."""
    shown = inputs.rows[::every]
    paths = []
    with inputs.seq.events() as f:
        strips = [
            frame_row(inputs, int(r), {w: f[w][r] for w in inputs.seq.window_names})
            for r in tqdm(shown, desc="sheets", unit="frame", disable=not progress)
        ]
    for k in range(0, len(strips), ROWS_PER_SHEET):
        path = out / f"sheet_{k // ROWS_PER_SHEET:03d}.png"
        write_rgb_png(path, np.concatenate(strips[k : k + ROWS_PER_SHEET], axis=0))
        paths.append(path)
    return tuple(paths)


def video(inputs: ReviewInputs, path: Path, progress: bool = True) -> int:
    """An MP4 (mp4v) of every shown frame, RGB | longest window at full size, at the sequence's frame rate."""
    seq = inputs.seq
    intervals = np.diff(seq.frames.t_us)
    fps = float(1e6 / np.median(intervals)) if len(intervals) else 20.0
    longest = seq.window_names[-1]
    partial = path.with_name(path.stem + ".partial.mp4")  # OpenCV picks the container from the extension
    writer = cv2.VideoWriter(str(partial), cv2.VideoWriter.fourcc(*"mp4v"), fps, (2 * 640, 480))
    if not writer.isOpened():
        raise DsecmodError(
            "OpenCV cannot write MP4 here", path, "install opencv-python-headless with FFmpeg, or use --no-video"
        )
    try:
        with seq.events() as f:
            for r in tqdm(inputs.rows, desc="video", unit="frame", disable=not progress, mininterval=0.5):
                strip = frame_row(inputs, int(r), {longest: f[longest][r]}, scale=1.0)
                writer.write(np.ascontiguousarray(strip[..., ::-1]))
        writer.release()
        os.replace(partial, path)
    finally:
        writer.release()
        partial.unlink(missing_ok=True)
    return len(inputs.rows)


def preview(
    inputs: ReviewInputs, out: str | Path, every: int = 10, with_video: bool = True, progress: bool = True
) -> PreviewSummary:
    """Write contact sheets of `inputs` (a row every `every` frames) and, `with_video`, an MP4 into `out`; an `every`
    below 1 is a DsecmodError."""
    if every < 1:
        raise DsecmodError(f"--every {every} must be at least 1", fix="e.g. --every 10")
    out = output_folder(out, "preview folder")
    sheets = contact_sheets(inputs, out, every, progress)
    mp4 = out / f"{inputs.seq.name}.mp4" if with_video else None
    n = video(inputs, mp4, progress) if mp4 is not None else 0
    return PreviewSummary(sheets, mp4, n)
