"""Zip members placed by name, wherever they sit; foreign or hostile names never become paths."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from dsecmod.download.unpack import members, placement, unpack
from dsecmod.errors import DsecmodError


@pytest.mark.parametrize(
    "member,target",
    [
        ("events.h5", "events/left/events.h5"),
        ("zurich_city_13_a_events_left/rectify_map.h5", "events/left/rectify_map.h5"),
        ("a/b/000042.png", "images/left/rectified/000042.png"),
        ("calibration\\cam_to_cam.yaml", "calibration/cam_to_cam.yaml"),
        ("../../etc/passwd", None),
        ("../events.h5x", None),
        ("000042.png.exe", None),
        ("00042.png", None),
        ("disparity/000000.png_", None),
        ("timestamps.txt", None),
        ("x/synth.yaml", "synth.yaml"),
    ],
)
def test_placement_by_name(member: str, target: str | None) -> None:
    assert placement(member) == target


def make_zip(path: Path, entries: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return path


def test_members_under_a_folder_land_in_the_layout(tmp_path: Path) -> None:
    archive = make_zip(
        tmp_path / "x_images_rectified_left.zip",
        {"x_images/000000.png": b"a", "x_images/000001.png": b"b", "x_images/": b"", "notes.md": b"n"},
    )
    seq = tmp_path / "seq"
    recorded: list[list[str]] = []
    outputs = unpack(archive, seq, recorded.append)
    assert outputs == ["images/left/rectified"] and recorded == [outputs]
    assert sorted(p.name for p in (seq / "images/left/rectified").iterdir()) == ["000000.png", "000001.png"]
    assert not (seq / "notes.md").exists() and not list(tmp_path.glob("*.unpack"))


def test_two_members_for_one_place_are_a_damaged_zip(tmp_path: Path) -> None:
    archive = make_zip(tmp_path / "e.zip", {"a/events.h5": b"1", "b/events.h5": b"2"})
    with zipfile.ZipFile(archive) as zf, pytest.raises(zipfile.BadZipFile, match="two members"):
        members(zf)
    with pytest.raises(DsecmodError, match="damaged"):
        unpack(archive, tmp_path / "seq", lambda _: None)
    assert not (tmp_path / "seq").exists() and not archive.exists()


def test_a_zip_without_dsec_files_is_refused(tmp_path: Path) -> None:
    archive = make_zip(tmp_path / "e.zip", {"readme.txt": b"1"})
    with pytest.raises(DsecmodError, match="none of the files"):
        unpack(archive, tmp_path / "seq", lambda _: None)


def test_not_a_zip(tmp_path: Path) -> None:
    archive = tmp_path / "e.zip"
    archive.write_bytes(b"<html>503 Service Unavailable</html>")
    with pytest.raises(DsecmodError, match="damaged") as info:
        unpack(archive, tmp_path / "seq", lambda _: None)
    assert info.value.path == archive and "rerun" in str(info.value.fix)
