"""A downloaded zip into DSEC's layout: each member placed by its name wherever it sits in the zip (events.h5 and
rectify_map.h5 -> events/left/, the 6-digit PNGs -> images/left/rectified/, cam_to_cam.yaml and
cam_to_lidar.yaml -> calibration/, a synthetic sequence's synth.yaml -> the sequence folder), other members skipped. Member names never become paths: a name is looked up
in this table (or matched as a frame PNG) and only the table's folder and the member's checked base name are used.

Unpacking is atomic: every member is extracted (its CRC checked as it is read) into a staging folder beside the
zip, and only a zip whose members all check out is moved into place, an images folder in one rename. A damaged zip
leaves nothing unpacked."""

from __future__ import annotations

import os
import re
import shutil
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

from dsecmod.errors import DsecmodError
from dsecmod.files import crash_point

FRAME_PNG = re.compile(r"\d{6}\.png")
BY_NAME = {
    "events.h5": "events/left",
    "rectify_map.h5": "events/left",
    "cam_to_cam.yaml": "calibration",
    "cam_to_lidar.yaml": "calibration",
    "synth.yaml": "",
}  # a synthetic sequence's metadata (illumination ...): `mirror pack` adds it to calibration.zip
IMAGES = "images/left/rectified"
DAMAGED_FIX = "rerun to fetch it again; if it is damaged again, the server's copy is: try another --base-url"


def placement(member: str) -> str | None:
    """The relative path in the sequence folder of a zip member, by its base name; None for one DSEC-MOD does not
    use (right camera, disparity, a folder entry)."""
    name = member.replace("\\", "/").rsplit("/", 1)[-1]
    if name in BY_NAME:
        return f"{BY_NAME[name]}/{name}".lstrip("/")
    return f"{IMAGES}/{name}" if FRAME_PNG.fullmatch(name) else None


def members(archive: zipfile.ZipFile) -> dict[str, zipfile.ZipInfo]:
    """Placement -> the member that goes there; two members for one place is a damaged or foreign zip."""
    placed: dict[str, zipfile.ZipInfo] = {}
    for info in archive.infolist():
        target = None if info.is_dir() else placement(info.filename)
        if target is None:
            continue
        if target in placed:
            raise zipfile.BadZipFile(f"two members are named {target.rsplit('/', 1)[-1]}")
        placed[target] = info
    return placed


def unpacked_size(archive: zipfile.ZipFile) -> int:
    """Bytes the placed members take unpacked."""
    return sum(info.file_size for info in members(archive).values())


def staging_folder(zip_path: Path) -> Path:
    """The `.unpack` folder beside `zip_path` that its members are extracted into before they are moved into place."""
    return zip_path.with_name(zip_path.name + ".unpack")


def unpack(zip_path: Path, sequence: Path, before_placing: Callable[[list[str]], None]) -> list[str]:
    """Unpack `zip_path` into the sequence folder; returns the placed paths (relative, a folder for the images).
    `before_placing(outputs)` runs between a whole, checked extraction and the first move (the manifest records
    them then, so a kill while moving leaves outputs the rerun knows are its own). A damaged zip is removed (it
    is fetched again by the next run) and is a DsecmodError naming it."""
    staging = staging_folder(zip_path)
    shutil.rmtree(staging, ignore_errors=True)  # a killed run's
    try:
        with zipfile.ZipFile(zip_path) as archive:
            placed = members(archive)
            if not placed:
                raise zipfile.BadZipFile("it holds none of the files DSEC-MOD needs")
            for target, info in placed.items():
                out = staging / target
                out.parent.mkdir(parents=True, exist_ok=True)
                with archive.open(info) as source, out.open("wb") as sink:
                    shutil.copyfileobj(source, sink, 1 << 20)  # the CRC is checked when the member ends
                crash_point("download.unpack")
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, ValueError) as exc:
        shutil.rmtree(staging, ignore_errors=True)
        zip_path.unlink(missing_ok=True)
        raise DsecmodError(
            f"the zip is damaged ({exc}); nothing of it was unpacked and it was removed", zip_path, DAMAGED_FIX
        ) from None
    outputs = sorted({IMAGES if t.startswith(IMAGES + "/") else t for t in placed})
    before_placing(outputs)
    for output in outputs:
        destination = sequence / output
        destination.parent.mkdir(parents=True, exist_ok=True)
        if destination.is_dir():  # the images folder of a run killed while placing: ours (the manifest says so)
            shutil.rmtree(destination)
        os.replace(staging / output, destination)
        crash_point("download.place")
    shutil.rmtree(staging, ignore_errors=True)
    return outputs
