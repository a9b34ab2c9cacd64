"""What a check reports: the count per severity and code (`Summary`), the findings as text (`format_findings`,
what `labels check` prints) and the document of its JSON report (`report_document`)."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from typing import Any

from dsecmod.labels.check.config import CheckConfig
from dsecmod.labels.check.records import RULES, Finding


@dataclass(frozen=True)
class Summary:
    """The count of a check: the JSON report's `summary`."""

    sequences: list[str]
    errors: int
    warnings: int
    by_code: dict[str, int]  # in the order of RULES, codes that fired only


def summary(findings: list[Finding], sequences: list[str]) -> Summary:
    """The errors, warnings and findings per code (in the order of `RULES`) of a check of `sequences`."""
    by_code = Counter(f.code for f in findings)
    return Summary(
        sequences=sequences,
        errors=sum(1 for f in findings if f.severity == "error"),
        warnings=sum(1 for f in findings if f.severity == "warning"),
        by_code={code: by_code[code] for code in RULES if by_code[code]},
    )


def format_findings(findings: list[Finding], sequences: list[str]) -> str:
    """Findings grouped per sequence (code, severity, frame, track, message), then the count per code."""
    lines = []
    for name in sequences:
        mine = [f for f in findings if f.sequence == name]
        lines.append(f"{name}: {_count(len(mine), 'finding')}")
        for f in mine:
            frame = "-" if f.frame is None else str(f.frame)
            track = "-" if f.track_id is None else str(f.track_id)
            lines.append(f"  {f.code:<18} {f.severity:<7} frame {frame:>5} track {track:>5}  {f.message}")
    s = summary(findings, sequences)
    lines.append(
        f"summary: {_count(s.errors, 'error')}, {_count(s.warnings, 'warning')} in {_count(len(sequences), 'sequence')}"
    )
    lines += [f"  {code:<18} {RULES[code].severity:<7} {n}" for code, n in s.by_code.items()]
    return "\n".join(lines)


def report_document(findings: list[Finding], sequences: list[str], config: CheckConfig) -> dict[str, Any]:
    """The JSON report of a check (less its `report` kind): every finding, the summary and the thresholds used."""
    return {
        "findings": [asdict(f) for f in findings],
        "summary": asdict(summary(findings, sequences)),
        "config": asdict(config),
    }


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"
