"""The rules on a whole sequence: too few moving classes, and a sequence in more than one part of the split."""

from __future__ import annotations

from collections.abc import Iterator

from dsecmod.labels.check.records import Hit, rule
from dsecmod.labels.check.subject import Subject


@rule("few-moving-classes", "warning", "fewer than min_moving_classes classes among the moving boxes")
def _few_moving_classes(s: Subject) -> Iterator[Hit]:
    """Skipped for taxonomies with fewer classes than `min_moving_classes`."""
    t, wanted = s.table, s.config.min_moving_classes
    moving_classes = sorted(set(t["class"][(t["moving"] == 1) & s.known].tolist()))
    if len(s.taxonomy.classes) >= wanted > len(moving_classes):
        yield Hit(
            None,
            None,
            f"{len(moving_classes)} moving classes ({', '.join(moving_classes) or 'none'}), fewer than {wanted}",
        )


@rule("split-overlap", "error", "the sequence is in more than one part of the split", "split")
def _split_overlap(s: Subject) -> Iterator[Hit]:
    """The split is the config's `split` unless `check` is given one."""
    assert s.split is not None  # needs="split"
    parts = [part for part, names in s.split.sequences.items() if s.name in names]
    if len(parts) > 1:
        yield Hit(None, None, f"in {' and '.join(parts)} of split {s.split.name}")
