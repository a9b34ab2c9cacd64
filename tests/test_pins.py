"""pyproject.toml and constraints.txt agree, so the README's installs get what CI checked (tools/pins.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pins() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pins", ROOT / "tools" / "pins.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_pyproject_and_the_lock_agree(pins: ModuleType) -> None:
    assert pins.lock_disagreements(ROOT / "pyproject.toml", ROOT / "constraints.txt") == []


def test_the_tools_whose_verdict_moves_with_their_version_are_pinned_exactly(pins: ModuleType) -> None:
    exact = {r.name.lower(): str(r.specifier) for r in pins.direct_requirements(ROOT / "pyproject.toml")}
    for tool in ("mypy", "ruff", "types-pyyaml", "types-tqdm", "types-requests"):
        assert exact[tool].startswith("==") and "," not in exact[tool], (tool, exact[tool])


def _mismatched(tmp_path: Path, drop: str = "", add: str = "", change: tuple[str, str] = ("", "")) -> Path:
    text = (ROOT / "constraints.txt").read_text()
    lines = text.splitlines()
    if drop:  # a pin and its via line
        i = next(i for i, line in enumerate(lines) if line.startswith(f"{drop}=="))
        del lines[i : i + 2]
    lines += add.splitlines()
    path = tmp_path / "constraints.txt"
    path.write_text("\n".join(lines).replace(*change) + "\n")
    return path


@pytest.mark.parametrize(
    ("case", "expected"),
    [
        ({"drop": "h5py"}, "h5py: in pyproject.toml"),
        ({"add": "leftpad==1.0\n    # via dsecmod"}, "leftpad==1.0: constraints.txt says pyproject.toml asks for it"),
        ({"add": "orphan==2.0\n    # via nobody"}, "orphan==2.0: in constraints.txt, needed by nobody"),
        ({"change": ("rerun-sdk==0.41.0", "rerun-sdk==0.42.0")}, "rerun-sdk: constraints.txt pins 0.42.0"),
        ({"change": ("mypy==2.5.0", "mypy==2.6.0")}, "mypy: constraints.txt pins 2.6.0"),
    ],
)
def test_a_mismatched_lock_is_named(pins: ModuleType, tmp_path: Path, case: dict, expected: str) -> None:
    problems = pins.lock_disagreements(ROOT / "pyproject.toml", _mismatched(tmp_path, **case))
    assert any(p.startswith(expected) for p in problems), problems


def test_a_line_that_is_no_pin_is_refused(pins: ModuleType, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a `name==version` pin"):
        pins.read_lock(_mismatched(tmp_path, add="numpy>=2"))
