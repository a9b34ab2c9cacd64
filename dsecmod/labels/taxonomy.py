"""Taxonomies are data (annotations/taxonomies/*.yaml); this module loads them, one function for all."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources

import yaml

from dsecmod.errors import DsecmodError


@dataclass(frozen=True)
class Taxonomy:
    """An ordered list of class names (index = class id) with display colours (RGB)."""

    name: str
    classes: tuple[str, ...]
    colors: tuple[tuple[int, int, int], ...]

    def class_id(self, name: str) -> int:
        return self.classes.index(name)


@cache
def load_taxonomy(name: str = "dsec-mod") -> Taxonomy:
    files = resources.files("dsecmod.annotations") / "taxonomies"
    path = files / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.name.removesuffix(".yaml") for p in files.iterdir() if p.name.endswith(".yaml"))
        raise DsecmodError(f"unknown taxonomy '{name}'", fix=f"use one of: {', '.join(known)}")
    data = yaml.safe_load(path.read_text())
    entries = sorted(data["classes"], key=lambda c: c["id"])
    return Taxonomy(
        name=data["name"],
        classes=tuple(c["name"] for c in entries),
        colors=tuple(tuple(c["color"]) for c in entries),  # type: ignore[misc]
    )
