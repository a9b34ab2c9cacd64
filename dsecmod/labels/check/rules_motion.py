"""The rules on motion (the raw event stream at hand): tracks whose moving flag `dsecmod.labels.motion`
contradicts. Their thresholds are the `motion_*` keys of annotations/checks.yaml (the same values as labels motion's
defaults)."""

from __future__ import annotations

from collections.abc import Iterator

from dsecmod.labels.check.records import Hit, rule
from dsecmod.labels.check.subject import Subject


@rule(
    "moving-looks-static",
    "warning",
    "a track labelled moving whose events say it stands still (labels motion)",
    "motion",
)
def _moving_looks_static(s: Subject) -> Iterator[Hit]:
    """Tracks with at least `motion_labelled_fraction` of their boxes labelled moving that `dsecmod.labels.motion`
    decides static (score below `motion_threshold`, not within `motion_uncertain_band` of it: uncertain)."""
    for track, labelled in s.motion:
        if labelled >= s.config.motion_labelled_fraction and track.decision == "static":
            yield Hit(
                None,
                track.track_id,
                f"{track.cls} labelled moving, events say static (score "
                f"{track.score:.2f} below {s.config.motion_threshold:g}): {track.why}",
            )


@rule("static-looks-moving", "warning", "a track labelled static whose events say it moves (labels motion)", "motion")
def _static_looks_moving(s: Subject) -> Iterator[Hit]:
    """Tracks with less than `motion_labelled_fraction` of their boxes labelled moving that `dsecmod.labels.motion`
    decides moving (score above `motion_threshold`, not within `motion_uncertain_band` of it)."""
    for track, labelled in s.motion:
        if labelled < s.config.motion_labelled_fraction and track.decision == "moving":
            yield Hit(
                None,
                track.track_id,
                f"{track.cls} labelled static, events say moving (score "
                f"{track.score:.2f} above {s.config.motion_threshold:g}): {track.why}",
            )
