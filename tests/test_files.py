"""files.py: atomic writes blame the right file, output folders, the output lock and crash points."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from dsecmod.errors import DsecmodError
from dsecmod.files import LOCK_FILE, atomic_path, output_folder, output_lock, refuse_overlap, write_bytes_atomic


def test_atomic_path_names_the_output_when_its_folder_is_missing(tmp_path: Path) -> None:
    target = tmp_path / "missing" / "out.bin"
    with pytest.raises(DsecmodError, match="cannot write file") as info:
        write_bytes_atomic(target, b"x")
    assert info.value.path == target


def test_atomic_path_passes_an_input_error_through(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    with pytest.raises(FileNotFoundError), atomic_path(target):
        (tmp_path / "input-that-is-not-there").read_bytes()
    assert not target.exists() and not list(tmp_path.iterdir())


def test_atomic_path_writes_only_on_success(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    write_bytes_atomic(target, b"old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_output_folder_refuses_a_file_in_the_way(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    for path in (tmp_path / "f", tmp_path / "f" / "sub"):
        with pytest.raises(DsecmodError, match="in the way of a file") as info:
            output_folder(path)
        assert info.value.path == tmp_path / "f"
    assert output_folder(tmp_path / "a" / "b").is_dir()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_output_folder_refuses_a_read_only_folder(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    with pytest.raises(DsecmodError, match="not writable"):
        output_folder(ro)


@pytest.mark.parametrize(("output", "source"), [("seq", "seq"), ("data", "data/seq"), ("data/seq/out", "data/seq")])
def test_refuse_overlap(tmp_path: Path, output: str, source: str) -> None:
    with pytest.raises(DsecmodError, match="would overlap the input"):
        refuse_overlap(tmp_path / output, [tmp_path / source])


def test_refuse_overlap_allows_siblings(tmp_path: Path) -> None:
    refuse_overlap(tmp_path / "out" / "seq", [tmp_path / "data" / "seq"])


def test_output_lock_refuses_a_second_holder_and_is_released(tmp_path: Path) -> None:
    with output_lock(tmp_path):
        assert (tmp_path / LOCK_FILE).read_text().strip() == str(os.getpid())
        with pytest.raises(DsecmodError, match=f"pid {os.getpid()}"), output_lock(tmp_path):
            pass
    assert (tmp_path / LOCK_FILE).read_bytes() == b""  # after the run: empty, so identical runs leave identical bytes
    with output_lock(tmp_path):  # released at the end of the block
        pass


def test_output_lock_dies_with_its_process(tmp_path: Path) -> None:
    code = (
        "import os, signal, sys; from dsecmod.files import output_lock\n"
        f"with output_lock({str(tmp_path)!r}): os.kill(os.getpid(), signal.SIGKILL)"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == -9
    with output_lock(tmp_path):
        pass


@pytest.mark.parametrize(("wanted", "dies_at"), [("p", 1), ("p@3", 3), ("other", None)])
def test_crash_point_kills_at_its_pass(wanted: str, dies_at: int | None) -> None:
    code = "from dsecmod.files import crash_point\nfor i in range(1, 5):\n    print(i, flush=True); crash_point('p')"
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**os.environ, "DSECMOD_CRASH_AT": wanted}
    )
    assert run.returncode == (-9 if dies_at else 0)
    assert run.stdout.split() == [str(i) for i in range(1, (dies_at or 4) + 1)]
