"""Shared argument parsing: frame ranges, name lists, and the deprecated spellings kept for one release."""

from __future__ import annotations

import pytest

from dsecmod.commands import build_parser
from dsecmod.commands.arguments import frame_range, name_list
from dsecmod.errors import DsecmodError


@pytest.mark.parametrize(
    ("text", "expected"),
    [("3:7", slice(3, 7)), (":5", slice(None, 5)), ("50:", slice(50, None)), (None, None), ("", None)],
)
def test_frame_range(text: str | None, expected: slice | None) -> None:
    assert frame_range(text) == expected


@pytest.mark.parametrize("text", ["3", "a:b", "1:2:3"])
def test_frame_range_refuses_what_is_not_a_to_b(text: str) -> None:
    with pytest.raises(DsecmodError, match="is not A:B"):
        frame_range(text)


def test_name_list_drops_blanks() -> None:
    assert name_list(" a,b,, c ") == ("a", "b", "c")


@pytest.mark.parametrize(
    ("argv", "dest", "value", "new"),
    [
        (["export", "shards", "c", "--out", "o", "--split", "synthetic"], "split_file", "synthetic", "--split-file"),
        (["eval", "--pred", "p", "--gt", "g", "--split", "test"], "part", "test", "--part"),
        (["convert", "s", "--out", "o", "--config", "c.yaml"], "convert_config", "c.yaml", "--convert-config"),
        (
            ["baseline", "train", "--shards", "s", "--model", "renet", "--out", "o", "--config", "cpu-fast"],
            "train_config",
            "cpu-fast",
            "--train-config",
        ),
        (
            ["baseline", "train", "--shards", "s", "--model", "renet", "--out", "o", "--workers", "2"],
            "loader_workers",
            2,
            "--loader-workers",
        ),
        (
            ["baseline", "eval", "r", "--data", "d", "--gt", "g", "--split", "synthetic"],
            "split_file",
            "synthetic",
            "--split-file",
        ),
    ],
)
def test_old_spellings_still_work_and_say_the_new_one(
    argv: list[str], dest: str, value: object, new: str, capsys: pytest.CaptureFixture[str]
) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    assert getattr(args, dest) == value
    err = capsys.readouterr().err
    assert "deprecated" in err and new in err
    new_argv = [new if a in ("--split", "--config", "--workers") else a for a in argv]
    assert getattr(parser.parse_args(new_argv), dest) == value
    assert capsys.readouterr().err == ""


def _current_options() -> set[str]:
    """Every --option a user can see in some command's --help (deprecated spellings are hidden)."""
    import argparse

    known: set[str] = set()

    def walk(parser: argparse.ArgumentParser) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    walk(sub)
            elif action.help is not argparse.SUPPRESS:
                known.update(o for o in action.option_strings if o.startswith("--"))

    walk(build_parser())
    return known


def test_every_option_a_message_names_exists() -> None:
    """A fix that names an option must name one the user can type: no removed, renamed or deprecated spelling in
    any message, help text or docstring of the package (deprecated aliases are declared, not named)."""
    import re
    from pathlib import Path

    import dsecmod

    known = _current_options()
    stale = []
    for path in sorted(Path(dsecmod.__file__).parent.rglob("*.py")):
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if "deprecated_alias(" in line:
                continue
            stale += [
                f"{path.name}:{number}: {m}" for m in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", line) if m not in known
            ]
    assert stale == []
