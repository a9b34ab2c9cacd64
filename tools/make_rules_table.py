"""Regenerate the rules table in docs/labels.md (between its rules-table markers) from the registered check rules,
`dsecmod.labels.check.RULES`: code, severity and the one line each rule registers. tests/labels/test_rules_doc.py
fails when the doc is stale.

    python tools/make_rules_table.py
"""

from __future__ import annotations

import re
from pathlib import Path

from dsecmod.labels.check import RULES

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs/labels.md"
BEGIN, END = "<!-- rules-table:begin -->", "<!-- rules-table:end -->"
SECTION = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)


def table() -> str:
    """The markdown table of every rule, in registry order."""
    rows = ["| code | severity | what it means |", "|---|---|---|"]
    rows += [f"| `{r.code}` | {r.severity} | {r.text} |" for r in RULES.values()]
    return "\n".join(rows)


def rendered(text: str) -> str:
    """`text` (the doc) with its rules section replaced by the current table."""
    if not SECTION.search(text):
        raise SystemExit(f"{DOC} has no {BEGIN} ... {END} section")
    return SECTION.sub(lambda _: f"{BEGIN}\n{table()}\n{END}", text)


def main() -> None:
    DOC.write_text(rendered(DOC.read_text()))
    print(f"wrote the rules table of {DOC}")


if __name__ == "__main__":
    main()
