"""docs/images/motion_compensation.png: the events of a static and of a moving object, as recorded, warped by the
flow a static object at their ground-contact depth would have (ego-motion compensation), and warped by the flow
that makes them sharpest. A static object turns sharp under ego-motion compensation; a moving one stays smeared
there and turns sharp only under its own flow. Also prints the two tracks' decisions.

    python tools/make_motion_docs.py RAW_SEQ   (a 10 s synthetic day street: dsecmod synth raw --seconds 10)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dsecmod.dsec.sequence import EVENT_WIDTH, Sequence  # noqa: E402
from dsecmod.geometry.align import EventRectifier  # noqa: E402
from dsecmod.labels.canonical import read_labels  # noqa: E402
from dsecmod.labels.motion import MotionConfig, estimate_motion  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "motion_compensation.png"


def warped_image(
    x: np.ndarray, y: np.ndarray, t: np.ndarray, flow: np.ndarray, box: np.ndarray, margin: int
) -> tuple[np.ndarray, float]:
    """Events warped to the window's centre along `flow`, counted per pixel around `box`; and the sharpness (sum
    of squares over the count, the contrast maximisation's objective)."""
    x1, y1, x2, y2 = box.astype(int)
    w, h = x2 - x1 + 2 * margin, y2 - y1 + 2 * margin
    wx = np.round(x - flow[0] * t - x1 + margin).astype(int)
    wy = np.round(y - flow[1] * t - y1 + margin).astype(int)
    keep = (wx >= 0) & (wx < w) & (wy >= 0) & (wy < h)
    image = np.zeros((h, w))
    np.add.at(image, (wy[keep], wx[keep]), 1)
    return image, float(np.sum(image**2) / max(keep.sum(), 1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sequence", type=Path)
    args = parser.parse_args()
    seq = Sequence(args.sequence)
    table, _ = read_labels(seq.path)
    result = estimate_motion(seq, table, MotionConfig())
    decisions = {t.track_id: t for t in result.tracks}
    size = (table["x2"] - table["x1"]) * (table["y2"] - table["y1"])
    measured = np.isfinite(result.flow[:, 0]) & (size > 250) & (table["x1"] > 8) & (table["x2"] < EVENT_WIDTH - 8)
    # a static object while the ego drives (a lead car standing with the ego shows no compensation at all)
    never_moving = ~np.isin(table["track_id"], table["track_id"][table["moving"] == 1])
    static = measured & never_moving & (result.speed_per_height[table["frame"]] > 1.0)
    moving = measured & (table["moving"] == 1) & (np.linalg.norm(result.flow - result.predicted, axis=1) > 60)
    speed = np.linalg.norm(result.predicted, axis=1)  # the static one whose events move most under ego-motion
    picks = [
        int(np.flatnonzero(static)[np.argmax(np.nan_to_num(speed[static]))]),
        int(np.flatnonzero(moving)[np.argmax(size[moving])]),
    ]
    rectifier = EventRectifier.create(seq.rectify_map, "rectified")
    half_us = int(MotionConfig().window_ms * 500)
    fig, axes = plt.subplots(2, 3, figsize=(11, 6.4))
    with seq.events() as stream:
        for row, i in zip(axes, picks, strict=True):
            box = np.array([table[c][i] for c in ("x1", "y1", "x2", "y2")], np.float64)
            t_f = int(seq.frame_timing.timestamps_us[table["frame"][i]])
            events, _ = rectifier.rectify(stream.window(t_f - half_us, t_f + half_us))
            margin = 12
            near = (
                (events.x >= box[0] - margin)
                & (events.x < box[2] + margin)
                & (events.y >= box[1] - margin)
                & (events.y < box[3] + margin)
            )
            x, y = events.x[near].astype(np.float64), events.y[near].astype(np.float64)
            t = (events.t[near] - t_f) / 1e6
            track = decisions[int(table["track_id"][i])]
            label = f"{table['class'][i]} #{table['track_id'][i]} ({'moving' if table['moving'][i] else 'static'})"
            for ax, (title, flow) in zip(
                row,
                (
                    ("as recorded", np.zeros(2)),
                    ("ego-motion compensated", result.predicted[i]),
                    ("its own best flow", result.flow[i]),
                ),
                strict=True,
            ):
                image, sharpness = warped_image(x, y, t, flow, box, margin)
                ax.imshow(np.sqrt(image), cmap="magma", interpolation="nearest")
                ax.set_title(
                    f"{title}\nflow ({flow[0]:.0f}, {flow[1]:.0f}) px/s, sharpness {sharpness:.1f}", fontsize=9
                )
                ax.set_xticks([])
                ax.set_yticks([])
            row[0].set_ylabel(f"{label}\ndecided {track.decision}, score {track.score:.2f}", fontsize=9)
            print(f"{label} frame {table['frame'][i]}: {track.decision} ({track.score:.2f}): {track.why}")
    fig.suptitle(f"{seq.path.name}: 50 ms of events around a frame, warped to its time", fontsize=10)
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
