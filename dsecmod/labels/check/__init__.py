"""Rule-based checks of label sets, with events where a raw sequence or a converted folder is given.

`check(sets, config, sequences, converted)` returns `Finding`s. Every rule is one function registered in `RULES`
by `@rule(code, severity, text, needs)`: its stable code, its severity, the one line docs/labels.md shows (the table
there is generated from `RULES` by tools/make_rules_table.py; a test fails when it is stale) and what it needs
besides the table (the sequence's frames, the split, the events). The function's docstring says the details.
A rule reads its sequence through a `Subject`, which computes what several rules share once.

Track rules skip boxes of a duplicated (frame, track) (which one continues the track is unknown); jump, resize and
near-duplicate also skip degenerate boxes. Event rules count the events of `event_window` (a window of the dsec-mod
preset; a raw sequence's events are rectified when the labels are) in every frame of the sequence. They are
heuristics, hence warnings. Thresholds are data: annotations/checks.yaml, overlaid by `load_check_config(path)`.

One job per module: `records` (Finding, Hit, Rule, the registry), `config` (CheckConfig), `sources` (event
sources), `scan` (the event rules' shared pass), `subject` (Subject), the rules by what they read (`rules_table`,
`rules_tracks`, `rules_sequence`, `rules_events`, `rules_motion`), `runner` (check, pair, converted_folders) and
`report` (summary, text and JSON report). Importing the package registers every rule.
"""

from __future__ import annotations

from dsecmod.geometry.targets import FRAME_SPACES
from dsecmod.labels.check.config import CheckConfig, load_check_config
from dsecmod.labels.check.records import RULES, Finding, Hit, Needs, Rule, RuleFunction, Severity, rule
from dsecmod.labels.check.report import Summary, format_findings, report_document, summary
from dsecmod.labels.check.runner import check, converted_folders, pair
from dsecmod.labels.check.scan import EventScan, scan_events
from dsecmod.labels.check.sources import (
    EventSource,
    converted_event_source,
    raw_event_source,
    raw_source_of,
    raw_source_problem,
)
from dsecmod.labels.check.subject import Subject, TrackKeys

# isort: off
# The rules register on import, in this order: the order of RULES, of the docs table and of a report's by_code.
from dsecmod.labels.check import rules_table, rules_tracks, rules_sequence, rules_events, rules_motion

# isort: on

__all__ = [
    "FRAME_SPACES",
    "RULES",
    "CheckConfig",
    "EventScan",
    "EventSource",
    "Finding",
    "Hit",
    "Needs",
    "Rule",
    "RuleFunction",
    "Severity",
    "Subject",
    "Summary",
    "TrackKeys",
    "check",
    "converted_event_source",
    "converted_folders",
    "format_findings",
    "load_check_config",
    "pair",
    "raw_event_source",
    "raw_source_of",
    "raw_source_problem",
    "report_document",
    "rule",
    "rules_events",
    "rules_motion",
    "rules_sequence",
    "rules_table",
    "rules_tracks",
    "scan_events",
    "summary",
]
