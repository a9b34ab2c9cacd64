"""Shared argument parsing: frame ranges, name lists, and the deprecated spellings kept for one release."""

from __future__ import annotations

import pytest

from dsecmod.commands import build_parser
from dsecmod.commands.arguments import frame_range, name_list
from dsecmod.errors import DsecmodError


@pytest.mark.parametrize(("text", "expected"), [("3:7", slice(3, 7)), (":5", slice(None, 5)), ("50:", slice(50, None)),
                                                 (None, None), ("", None)])
def test_frame_range(text: str | None, expected: slice | None) -> None:
    assert frame_range(text) == expected


@pytest.mark.parametrize("text", ["3", "a:b", "1:2:3"])
def test_frame_range_refuses_what_is_not_a_to_b(text: str) -> None:
    with pytest.raises(DsecmodError, match="is not A:B"):
        frame_range(text)


def test_name_list_drops_blanks() -> None:
    assert name_list(" a,b,, c ") == ("a", "b", "c")


@pytest.mark.parametrize(("argv", "dest", "value", "new"), [
    (["export", "shards", "c", "--out", "o", "--split", "synthetic"], "split_file", "synthetic", "--split-file"),
    (["eval", "--pred", "p", "--gt", "g", "--split", "test"], "part", "test", "--part"),
    (["convert", "s", "--out", "o", "--config", "c.yaml"], "convert_config", "c.yaml", "--convert-config"),
    (["baseline", "train", "--shards", "s", "--model", "renet", "--out", "o", "--config", "cpu-fast"],
     "train_config", "cpu-fast", "--train-config"),
    (["baseline", "train", "--shards", "s", "--model", "renet", "--out", "o", "--workers", "2"],
     "loader_workers", 2, "--loader-workers"),
    (["baseline", "eval", "r", "--data", "d", "--gt", "g", "--split", "synthetic"], "split_file", "synthetic",
     "--split-file"),
])
def test_old_spellings_still_work_and_say_the_new_one(argv: list[str], dest: str, value: object, new: str,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    assert getattr(args, dest) == value
    err = capsys.readouterr().err
    assert "deprecated" in err and new in err
    new_argv = [new if a in ("--split", "--config", "--workers") else a for a in argv]
    assert getattr(parser.parse_args(new_argv), dest) == value
    assert capsys.readouterr().err == ""
