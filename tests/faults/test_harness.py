"""The harness itself: a refused command is seen as one error line, a traceback as a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.mark.fault("bad-value", "info")
def test_missing_sequence_is_one_error(cli, user_error, workspace: Path, tree_digest) -> None:
    before = tree_digest(workspace)
    user_error(cli("info", workspace / "raw" / "absent"), workspace / "raw" / "absent")
    assert tree_digest(workspace) == before


def test_an_escaping_exception_counts_as_a_traceback(cli, monkeypatch: pytest.MonkeyPatch) -> None:
    import dsecmod.commands.info as info

    def boom(args: object) -> int:
        raise ValueError("bug")

    monkeypatch.setattr(info, "main", boom)
    assert cli("info", "x").traceback
