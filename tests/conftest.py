"""Shared fixtures: the real files beside the project, small synthetic sequences, event factories."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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

# The longest modules (`--durations` on 2 cores, session 14: the memory cases ~160 s, the baseline ~100 s, the ray
# executor ~60-95 s, the demo ~55 s, the shard export ~50 s) go first, so that pytest-xdist's workers start on them
# and the short tests fill in around them (and, with --dist worksteal, are taken from a busy worker by an idle one).
LONGEST_FIRST = (
    "tests/faults/test_memory.py",
    "tests/baseline/test_baseline.py",
    "tests/test_executor.py",
    "tests/commands/test_demo.py",
    "tests/export/test_shards.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Order the items longest module first (a stable sort: within a module, and for the rest, as collected)."""
    rank = {path: i for i, path in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))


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


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    with path.open("w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def built_once(factory: pytest.TempPathFactory, name: str, build: Callable[[Path], Path]) -> Path:
    """`build(ROOT)`'s result, made once per test run: under pytest-xdist the first worker to ask builds it into the
    run's shared temporary folder while the others wait for it, then all of them read the same files (read-only
    use). `build` gets a new empty folder and returns the path it made in it."""
    base = factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the folder every worker's basetemp lies in
    root, done = base / f"shared-{name}", base / f"shared-{name}.done"
    with _locked(base / f"shared-{name}.lock"):
        if not done.exists():
            root.mkdir(exist_ok=True)
            done.write_text(str(build(root).relative_to(root)))
    return root / done.read_text()


@pytest.fixture(scope="session")
def synth_day(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1.2 s synthetic day sequence (seed 7), written once per test run."""
    config = SynthConfig(seconds=1.2, seed=7, illumination="day")
    return built_once(
        tmp_path_factory, "synth_day", lambda root: synthesize(root, "synth_day", config, progress=False).path
    )


@pytest.fixture(scope="session")
def synth_night(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 0.8 s synthetic night sequence (seed 8), written once per test run."""
    config = SynthConfig(seconds=0.8, seed=8, illumination="night")
    return built_once(
        tmp_path_factory, "synth_night", lambda root: synthesize(root, "synth_night", config, progress=False).path
    )


@pytest.fixture(scope="session")
def converted_root(synth_day: Path, synth_night: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Both synthetic sequences converted with the default config: ROOT/synth_day/, ROOT/synth_night/ (once per
    test run)."""
    from dsecmod.convert import ConvertConfig, convert

    def build(root: Path) -> Path:
        convert([synth_day, synth_night], root, ConvertConfig.load(None), progress=False)
        return root

    return built_once(tmp_path_factory, "converted", build)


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
    sequence (read-only use; once per test run)."""

    def build(root: Path) -> Path:
        pack_sequence(synth_day, root, "train")
        return root

    return built_once(tmp_path_factory, "mirror", build)


@pytest.fixture(scope="session")
def mirror_bytes(mirror: Path) -> int:
    """The bytes of the mirror's five files."""
    return sum(p.stat().st_size for p in (mirror / "train" / "synth_day").iterdir())
