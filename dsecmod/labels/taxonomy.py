"""Taxonomies are data (annotations/taxonomies/*.yaml); this module loads them, one function for all."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from dsecmod.files import load_annotation


@dataclass(frozen=True)
class Taxonomy:
    """An ordered list of class names (index = class id) with display colours (RGB)."""

    name: str
    classes: tuple[str, ...]
    colors: tuple[tuple[int, int, int], ...]
    maps_to: str | None = None  # the taxonomy `mapping` leads into
    mapping: tuple[tuple[str, str], ...] = ()  # (this class, class of `maps_to`)

    def class_id(self, name: str) -> int:
        return self.classes.index(name)

    def mapped(self, name: str) -> str:
        """The class of `maps_to` that `name` becomes."""
        return dict(self.mapping)[name]


@cache
def taxonomy_names() -> tuple[str, ...]:
    """The names of annotations/taxonomies/*.yaml, sorted."""
    from importlib import resources

    folder = resources.files("dsecmod.annotations") / "taxonomies"
    return tuple(sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")))


def taxonomy_of(classes: list[str]) -> Taxonomy | None:
    """The taxonomy whose classes are exactly `classes` (in order), None when no known one is."""
    return next((t for t in map(load_taxonomy, taxonomy_names()) if list(t.classes) == classes), None)


@cache
def load_taxonomy(name: str = "dsec-mod") -> Taxonomy:
    """Taxonomy `name` (annotations/taxonomies/<name>.yaml): its classes in id order, their colours and their mapping
    into a coarser taxonomy; an unknown name is a DsecmodError listing the known ones."""
    data = load_annotation("taxonomies", name, "taxonomy")
    entries = sorted(data["classes"], key=lambda c: c["id"])
    return Taxonomy(
        name=data["name"],
        classes=tuple(c["name"] for c in entries),
        colors=tuple(tuple(c["color"]) for c in entries),
        maps_to=data.get("maps_to"),
        mapping=tuple((c["name"], c["maps_to"]) for c in entries if "maps_to" in c),
    )
