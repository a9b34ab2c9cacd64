"""The rules on motion (the raw event stream at hand): tracks whose moving flag `dsecmod.labels.motion`
contradicts."""

from __future__ import annotations

from collections.abc import Iterator

from dsecmod.labels.check.records import Hit, rule
from dsecmod.labels.check.subject import Subject
from dsecmod.labels.motion import MotionConfig


@rule(
    "moving-looks-static",
    "warning",
    "a track labelled moving whose events say it stands still (labels motion)",
    "motion",
)
def _moving_looks_static(s: Subject) -> Iterator[Hit]:
    """Tracks with most boxes labelled moving that `dsecmod.labels.motion` decides static (not uncertain ones)."""
    for track, labelled in s.motion:
        if labelled >= 0.5 and track.decision == "static":
            yield Hit(
                None,
                track.track_id,
                f"{track.cls} labelled moving, events say static (score "
                f"{track.score:.2f} below {MotionConfig().threshold:g}): {track.why}",
            )


@rule("static-looks-moving", "warning", "a track labelled static whose events say it moves (labels motion)", "motion")
def _static_looks_moving(s: Subject) -> Iterator[Hit]:
    """Tracks with most boxes labelled static that `dsecmod.labels.motion` decides moving."""
    for track, labelled in s.motion:
        if labelled < 0.5 and track.decision == "moving":
            yield Hit(
                None,
                track.track_id,
                f"{track.cls} labelled static, events say moving (score "
                f"{track.score:.2f} above {MotionConfig().threshold:g}): {track.why}",
            )
