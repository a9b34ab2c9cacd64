"""The fault-injection harness: run a command on damaged inputs and check what the user sees and what is left.

Every case is a test marked `@pytest.mark.fault(damage, command)`: `damage` is one of `DAMAGE` (the classes of
docs/reliability.md), `command` the dsecmod command it runs. A case runs the command in-process (`cli`, stderr
captured at the file-descriptor level, so libpng/OpenCV lines are seen too) or in a subprocess (`cli_process`, for
kills, crash points and concurrent runs), and asserts with `user_error` (exit status, one message line naming what
is asked, no traceback), `tree_digest` (every input byte unchanged) and the case's own checks. At the end of a run
the terminal summary prints the table damage x command: cases, held.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.fault_report import DAMAGE


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        marker = item.get_closest_marker("fault")
        if marker is not None and marker.args[0] not in DAMAGE:
            raise pytest.UsageError(f"{item.nodeid}: unknown damage class {marker.args[0]!r}; known: {list(DAMAGE)}")


@dataclass(frozen=True)
class Outcome:
    """What a user saw: exit status and the two streams."""

    code: int
    stdout: str
    stderr: str

    @property
    def traceback(self) -> bool:
        return "Traceback (most recent call last)" in self.stderr


@pytest.fixture
def cli(capfd: pytest.CaptureFixture[str]) -> Callable[..., Outcome]:
    """Run `dsecmod ARGS...` in this process; an exception that escapes the command becomes a traceback outcome."""
    from dsecmod.commands import main

    def run(*argv: str | Path) -> Outcome:
        capfd.readouterr()
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse: usage errors
            code = int(exc.code or 0)
        except Exception as exc:  # a bug: what the user would see is a traceback
            out, err = capfd.readouterr()
            return Outcome(code=1, stdout=out, stderr=f"{err}Traceback (most recent call last)\n{exc!r}\n")
        out, err = capfd.readouterr()
        return Outcome(code=code, stdout=out, stderr=err)

    return run


@pytest.fixture
def cli_process() -> Callable[..., Outcome]:
    """Run `python -m dsecmod ARGS...` in a subprocess (`env` added to the environment, `timeout` in seconds,
    `prefix` a command that runs it, e.g. in a private mount namespace)."""

    def run(
        *argv: str | Path, env: dict[str, str] | None = None, timeout: float = 300, prefix: tuple[str, ...] = ()
    ) -> Outcome:
        done = subprocess.run(
            [*prefix, sys.executable, "-m", "dsecmod", *map(str, argv)],
            capture_output=True,
            text=True,
            env={**os.environ, **(env or {})},
            timeout=timeout,
        )
        return Outcome(code=done.returncode, stdout=done.stdout, stderr=done.stderr)

    return run


def _check_user_error(outcome: Outcome, *mentions: str | Path, code: int = 1) -> str:
    """The one error line of a refused command, after checking exit status, no traceback and that it names
    every one of `mentions` (a file, the fix)."""
    assert not outcome.traceback, outcome.stderr
    assert outcome.code == code, (outcome.code, outcome.stderr)
    errors = [line for line in outcome.stderr.splitlines() if "error" in line.lower()]
    assert len(errors) == 1, outcome.stderr
    assert outcome.stderr.strip().splitlines()[-1] == errors[0], f"the error must be the last line:\n{outcome.stderr}"
    for mention in mentions:
        assert str(mention) in errors[0], (mention, errors[0])
    return errors[0]


@pytest.fixture
def user_error() -> Callable[..., str]:
    return _check_user_error


def _tree_digest(*roots: Path) -> dict[str, str]:
    """sha256 of every file under `roots` (a file root counts itself), and every folder, by path."""
    digest: dict[str, str] = {}
    for root in roots:
        paths = [root] if root.is_file() else sorted(root.rglob("*"))
        for path in paths:
            digest[str(path)] = "dir" if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
    return digest


@pytest.fixture
def tree_digest() -> Callable[..., dict[str, str]]:
    return _tree_digest


def _relative_digest(root: Path, skip: tuple[str, ...] = ()) -> dict[str, str]:
    """`tree_digest(root)` keyed by path under `root` (to compare two outputs made in different places), leaving
    out files named in `skip` (e.g. a lock file, which holds the pid of the last run)."""
    return {str(Path(k).relative_to(root)): v for k, v in _tree_digest(root).items() if Path(k).name not in skip}


@pytest.fixture
def relative_digest() -> Callable[..., dict[str, str]]:
    return _relative_digest


def labels_as_detections(sequence_folder: Path, out: Path, score: float = 0.9) -> Path:
    """The labels of a (converted) sequence written as its detections, `evaluation.predictions`' CSV: eval then
    has work to do."""
    from dsecmod.evaluation.predictions import empty_detections, write_detections_csv
    from dsecmod.labels.canonical import read_labels

    table, _ = read_labels(sequence_folder)
    detections = empty_detections(len(table))
    detections["sequence"] = sequence_folder.name
    for name in ("frame", "x1", "y1", "x2", "y2", "class"):
        detections[name] = table[name]
    detections["score"] = score
    return write_detections_csv(out, detections)


@pytest.fixture
def detections_of() -> Callable[..., Path]:
    return labels_as_detections


@pytest.fixture(scope="session")
def fault_sources(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Pristine inputs made once: SRC/raw/tiny (a 0.3 s synthetic day sequence with labels) and SRC/converted/tiny
    (it converted); cases damage copies of them (`workspace`)."""
    from dsecmod.convert import ConvertConfig, convert
    from dsecmod.synth.generate import SynthConfig, synthesize

    root = tmp_path_factory.mktemp("fault_sources")
    synthesize(root / "raw", "tiny", SynthConfig(seconds=0.3, seed=7, illumination="day"), progress=False)
    convert([root / "raw" / "tiny"], root / "converted", ConvertConfig.load(None), progress=False)
    return root


@pytest.fixture
def workspace(fault_sources: Path, tmp_path: Path) -> Path:
    """A private copy of `fault_sources` to damage: WS/raw/tiny, WS/converted/tiny."""
    for part in ("raw", "converted"):
        shutil.copytree(fault_sources / part, tmp_path / part, symlinks=True)
    return tmp_path
