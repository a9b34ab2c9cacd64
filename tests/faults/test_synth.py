"""Fault cases of `dsecmod synth`: a valid setting that failed, and output paths."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from dsecmod.synth.generate import SynthConfig, plan_street


@pytest.mark.fault("simulator", "synth")
def test_reported_setting_plans_its_street() -> None:
    """`synth --seconds 4 --seed 13 --illumination twilight` died on an empty facade block at the street's end."""
    config = SynthConfig(seconds=4, seed=13, illumination="twilight")
    _, _, facades, _, _ = plan_street(np.random.default_rng(13), config)
    assert all(f.albedo.size for f in facades)


@pytest.mark.fault("output-path", "synth")
@pytest.mark.parametrize("where", ["file", "under-file"])
def test_out_in_the_way_of_a_file(
    tmp_path: Path, cli: Callable[..., object], user_error: Callable[..., str], where: str
) -> None:
    (tmp_path / "f").write_text("mine")
    out = tmp_path / "f" if where == "file" else tmp_path / "f" / "sub"
    user_error(cli("synth", out, "--name", "x", "--seconds", "0.2", "--quiet"), tmp_path / "f")
    assert (tmp_path / "f").read_text() == "mine"


@pytest.mark.fault("data-loss", "synth")
def test_overwrite_keeps_a_folder_synth_did_not_write(
    tmp_path: Path, cli: Callable[..., object], user_error: Callable[..., str]
) -> None:
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "thesis.tex").write_text("mine")
    user_error(
        cli("synth", tmp_path, "--name", "x", "--seconds", "0.2", "--overwrite", "--quiet"),
        tmp_path / "x",
        "synth.yaml",
    )
    assert (tmp_path / "x" / "thesis.tex").read_text() == "mine"
