"""registry.py: one name -> object table for every extension point; registration order, no duplicate names, and an
unknown name is one user error listing the known ones."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from dsecmod.errors import DsecmodError
from dsecmod.registry import Registry


def test_register_by_call_and_by_decorator_in_order() -> None:
    reg: Registry[Callable[[], int]] = Registry("widget")

    def one() -> int:
        return 1

    assert reg.register("one", one) is one

    @reg.register("two")
    def two() -> int:
        return 2

    assert two() == 2 and reg["two"] is two  # the decorator gives the function back unchanged
    assert list(reg) == ["one", "two"] and len(reg) == 2 and "one" in reg and "three" not in reg
    assert [k for k, _ in reg.items()] == ["one", "two"] and list(reg.values()) == [one, two]
    assert reg.get("three") is None and dict(reg) == {"one": one, "two": two}


def test_a_name_registers_once() -> None:
    reg: Registry[int] = Registry("widget")
    reg.register("a", 1)
    with pytest.raises(ValueError, match="widget 'a' is registered twice"):
        reg.register("a", 2)
    assert reg["a"] == 1


def test_an_unknown_name_lists_the_known_ones() -> None:
    reg: Registry[int] = Registry("widget")
    reg.register("a", 1)
    reg.register("b", 2)
    with pytest.raises(DsecmodError, match="^unknown widget 'c'. Fix: use one of: a, b$"):
        reg["c"]
    with pytest.raises(KeyError):  # and a mapping's KeyError
        reg["c"]


def test_a_decorator_that_builds_its_entry() -> None:
    """What labels/check.py's `rule(code, ...)` does: the decorator registers a record made from the function."""
    reg: Registry[tuple[str, Callable[[], int]]] = Registry("rule")

    def rule(code: str) -> Callable[[Callable[[], int]], Callable[[], int]]:
        def register(run: Callable[[], int]) -> Callable[[], int]:
            reg.register(code, (code.upper(), run))
            return run

        return register

    @rule("x")
    def x() -> int:
        return 0

    assert reg["x"] == ("X", x)
