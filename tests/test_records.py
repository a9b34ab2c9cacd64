"""records.py's config loader: defaults, parsers and overrides, and every bad file one error naming it and the fix."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from dsecmod.errors import DsecmodError
from dsecmod.records import load_config


@dataclass(frozen=True)
class Toy:
    sizes: tuple[int, ...]
    mode: Literal["a", "b"] | Literal["auto"] = "auto"
    scale: float = 1.0
    tags: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.scale <= 0:
            raise DsecmodError("toy scale must be positive", fix="use e.g. scale: 2")


def load(path: Path | None, **kw: object) -> Toy:
    return load_config(Toy, path, "toy config", **kw)  # type: ignore[arg-type]


def test_defaults_parsers_overrides(tmp_path: Path) -> None:
    path = tmp_path / "toy.yaml"
    path.write_text("scale: 2\nmode: b\n")
    toy = load(path, defaults={"sizes": "two"}, parsers={"sizes": lambda v: [1, 2] if v == "two" else v})
    assert toy == Toy(sizes=(1, 2), mode="b", scale=2)
    assert load(None, defaults={"sizes": [3]}, overrides={"mode": "a"}) == Toy(sizes=(3,), mode="a")
    path.write_text("toy: {sizes: [4]}\nother: {}\n")
    assert load(path, section="toy") == Toy(sizes=(4,))


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "sizes: [1]\ncolour: red\n",
            "unknown toy config keys \\['colour'\\]. Fix: use only: mode, scale, sizes, tags",
        ),
        ("sizes: [1]\nmode: c\n", "toy config mode is 'c', expected"),
        ("sizes: [one]\n", "toy config sizes\\[0\\] is 'one', expected int"),
        ("sizes: [1]\nscale: 0\n", "toy scale must be positive. Fix: use e.g. scale: 2"),
        ("scale: 1\n", "toy config lacks sizes"),
        ("[1, 2]\n", "toy config must be a mapping"),
        ("sizes: [\n", "toy config is not valid YAML"),
    ],
)
def test_bad_files_name_the_file(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "toy.yaml"
    path.write_text(text)
    with pytest.raises(DsecmodError, match=message) as info:
        load(path)
    assert info.value.path == path


def test_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DsecmodError, match="file not found"):
        load(tmp_path / "nope.yaml")
