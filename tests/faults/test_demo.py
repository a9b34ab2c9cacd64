"""Fault cases of `dsecmod demo`: it never writes into what it did not make."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.mark.fault("output-path", "demo")
def test_out_is_a_file(tmp_path: Path, cli: Callable[..., object], user_error: Callable[..., str]) -> None:
    (tmp_path / "f").write_text("mine")
    user_error(cli("demo", tmp_path / "f", "--quick"), tmp_path / "f")
    assert (tmp_path / "f").read_text() == "mine"


@pytest.mark.fault("data-loss", "demo")
def test_out_with_user_files_is_refused(
    tmp_path: Path, cli: Callable[..., object], user_error: Callable[..., str]
) -> None:
    (tmp_path / "thesis.tex").write_text("mine")
    user_error(cli("demo", tmp_path, "--quick"), tmp_path, "thesis.tex")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]
