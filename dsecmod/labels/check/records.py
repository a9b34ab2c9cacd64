"""The records of a check: a rule's `Hit`, the `Finding` the registry makes of it, the registered `Rule`, and the
`rule` decorator that fills `RULES`."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from dsecmod.registry import Registry

if TYPE_CHECKING:
    from dsecmod.labels.check.subject import Subject

Severity = Literal["error", "warning"]


@dataclass(frozen=True)
class Finding:
    """One rule's verdict on one box, track, frame or sequence (frame and track_id None where not about one)."""

    code: str
    severity: Severity
    sequence: str
    frame: int | None
    track_id: int | None
    message: str
    box: tuple[float, float, float, float] | None = None  # the region concerned where no labelled box names it


@dataclass(frozen=True)
class Hit:
    """What a rule reports, before the registry adds its code, severity and sequence."""

    frame: int | np.integer | None
    track_id: int | np.integer | None
    message: str
    box: tuple[float, float, float, float] | None = None


Needs = Literal["table", "frames", "split", "events", "motion"]
RuleFunction = Callable[["Subject"], Iterator[Hit]]


@dataclass(frozen=True)
class Rule:
    """A registered rule: code, severity, the docs' one line, what it needs besides the table, and its function."""

    code: str
    severity: Severity
    text: str
    needs: Needs
    run: RuleFunction

    def findings(self, subject: Subject) -> list[Finding]:
        """The rule's findings on one sequence; numpy integers become ints."""
        return [
            Finding(
                self.code,
                self.severity,
                subject.name,
                None if h.frame is None else int(h.frame),
                None if h.track_id is None else int(h.track_id),
                h.message,
                h.box,
            )
            for h in self.run(subject)
        ]


RULES: Registry[Rule] = Registry("check rule")
"""Every rule by code, in the order of the docs table and of a report's `by_code`."""


def rule(code: str, severity: Severity, text: str, needs: Needs = "table") -> Callable[[RuleFunction], RuleFunction]:
    """Register the decorated function as the rule `code`; a code registered twice is a programming error."""

    def register(run: RuleFunction) -> RuleFunction:
        RULES.register(code, Rule(code, severity, text, needs, run))
        return run

    return register
