"""The rules table of docs/labels.md is the one tools/make_rules_table.py generates from the registered rules."""

from __future__ import annotations

import importlib.util
from pathlib import Path

TOOL = Path(__file__).resolve().parents[2] / "tools/make_rules_table.py"


def test_rules_table_is_current() -> None:
    spec = importlib.util.spec_from_file_location("make_rules_table", TOOL)
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    text = tool.DOC.read_text()
    assert tool.rendered(text) == text, "docs/labels.md is stale: run python tools/make_rules_table.py"
