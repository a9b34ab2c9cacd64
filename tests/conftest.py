"""Shared fixtures: the real files beside the project, small synthetic sequences, event factories."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from dsecmod.download.mirror import pack_sequence
from dsecmod.events.record import Events
from dsecmod.synth.generate import SynthConfig, synthesize
from tests.fault_report import (  # noqa: F401 - hooks: the fault-injection table, counted where it is printed
    pytest_configure,
    pytest_runtest_logreport,
    pytest_runtest_makereport,
    pytest_terminal_summary,
)

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"

# CI runs the property tests with a fixed seed, so a submission's CI cannot fail by chance; locally they explore.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="session")
def realdata() -> Path:
    return real_file("")


def real_file(path: str | Path) -> Path:
    """A file or folder of ../shared/realdata (relative to it, or absolute), or the test skips, saying why: the
    real files are never copied into the repo."""
    path = REALDATA / path
    if not path.exists():
        pytest.skip(f"real data {path} is absent; it lives in ../shared/realdata beside the project")
    return path


@pytest.fixture(scope="session")
def synth_day(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1.2 s synthetic day sequence (seed 7), written once per test session."""
    root = tmp_path_factory.mktemp("synth")
    return synthesize(root, "synth_day", SynthConfig(seconds=1.2, seed=7, illumination="day"), progress=False).path


@pytest.fixture(scope="session")
def synth_night(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 0.8 s synthetic night sequence (seed 8)."""
    root = tmp_path_factory.mktemp("synth")
    return synthesize(root, "synth_night", SynthConfig(seconds=0.8, seed=8, illumination="night"), progress=False).path


@pytest.fixture(scope="session")
def converted_root(synth_day: Path, synth_night: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Both synthetic sequences converted with the default config: ROOT/synth_day/, ROOT/synth_night/."""
    from dsecmod.convert import ConvertConfig, convert

    root = tmp_path_factory.mktemp("converted")
    convert([synth_day, synth_night], root, ConvertConfig.load(None), progress=False)
    return root


@pytest.fixture
def make_events():
    """Factory: n random, time-sorted events over `span_us` starting at `t0` (absolute us)."""

    def make(n: int, span_us: int = 50_000, t0: int = 1_000_000, seed: int = 0) -> Events:
        rng = np.random.default_rng(seed)
        return Events(
            x=rng.integers(0, 640, n).astype(np.uint16),
            y=rng.integers(0, 480, n).astype(np.uint16),
            p=rng.integers(0, 2, n).astype(np.uint8),
            t=np.sort(rng.integers(t0, t0 + span_us, n)).astype(np.int64),
        )

    return make


@pytest.fixture(scope="session")
def mirror(synth_day: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A local DSEC mirror, MIRROR/train/synth_day/synth_day_<file>: the five files of the 1.2 s synthetic day
    sequence (read-only use)."""
    root = tmp_path_factory.mktemp("mirror")
    pack_sequence(synth_day, root, "train")
    return root


@pytest.fixture(scope="session")
def mirror_bytes(mirror: Path) -> int:
    """The bytes of the mirror's five files."""
    return sum(p.stat().st_size for p in (mirror / "train" / "synth_day").iterdir())
