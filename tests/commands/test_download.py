"""The `download` and `mirror` commands: the dry run of `dsec-mod` against a mirror laid out like the official
server, the newcomer's errors, and serve + download through the CLI."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from dsecmod.commands import main as dsecmod
from dsecmod.download.catalog import dsec_parts, named_sets
from dsecmod.download.mirror import serving


def dsec_mod_mirror(mirror: Path, root: Path) -> Path:
    """A mirror with DSEC-MOD's 16 sequences in their DSEC folders, each holding the synthetic day sequence's five
    files (hard links, renamed)."""
    parts = dsec_parts()
    for name in named_sets()["dsec-mod"]:
        folder = root / parts[name] / name
        folder.mkdir(parents=True)
        for source in (mirror / "train" / "synth_day").iterdir():
            os.link(source, folder / source.name.replace("synth_day", name))
    return root


def test_dry_run_lists_every_file_with_its_size_and_fetches_nothing(
    mirror: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = dsec_mod_mirror(mirror, tmp_path / "mirror")
    with serving(root) as server:
        status = dsecmod(
            ["download", "dsec-mod", "--out", str(tmp_path / "dsec"), "--base-url", server.url, "--dry-run"]
        )
        served = sum(server.served.values())
    out = capsys.readouterr().out
    assert status == 0 and served == 0  # HEAD requests only
    rows = [line for line in out.splitlines() if re.match(r"(train|test)/zurich_city_\d\d_[a-f] ", line)]
    assert len(rows) == 80 and all("to fetch" in r for r in rows)
    assert sum(r.startswith("train/zurich_city_09_b ") for r in rows) == 5  # DSEC's folder, not DSEC-MOD's split
    total = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    assert f"total: 80 files of 16 sequences, {total / 1e9:.2f} GB" in out or f"{total / 1e6:.2f} MB" in out
    assert not any((tmp_path / "dsec").iterdir())


def test_a_folder_dsecmod_did_not_write_is_refused(
    mirror: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "synth_day").mkdir()
    (tmp_path / "synth_day" / "mine.txt").write_text("a user's file")
    with serving(mirror) as server:
        status = dsecmod(["download", "train/synth_day", "--out", str(tmp_path), "--base-url", server.url, "--quiet"])
    assert status == 1 and "did not write" in capsys.readouterr().err
    assert (tmp_path / "synth_day" / "mine.txt").read_text() == "a user's file"


def test_serve_and_download_through_the_cli(mirror: Path, synth_day: Path, tmp_path: Path) -> None:
    server = subprocess.Popen(
        [sys.executable, "-m", "dsecmod", "mirror", "serve", str(mirror), "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = server.stdout.readline() if server.stdout else ""
        url = re.search(r"http://127\.0\.0\.1:\d+", line)
        assert url, line
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "dsecmod",
                "download",
                "train/synth_day",
                "--out",
                str(tmp_path),
                "--base-url",
                url[0],
                "--keep-zips",
            ],
            capture_output=True,
            text=True,
        )
    finally:
        server.terminate()
        server.wait(10)
    assert result.returncode == 0, result.stderr
    assert "synth_day" in result.stdout and "5/5 files" in result.stdout and "complete" in result.stdout
    assert len(list((tmp_path / "synth_day" / "download").glob("*.zip"))) == 3  # --keep-zips
    info = subprocess.run(
        [sys.executable, "-m", "dsecmod", "info", str(tmp_path / "synth_day")], capture_output=True, text=True
    )
    assert info.returncode == 0, info.stdout
    assert f"download    complete: 5 of 5 files from {url[0]}" in info.stdout


def test_pack_writes_the_server_layout(synth_day: Path, tmp_path: Path) -> None:
    assert dsecmod(["mirror", "pack", str(synth_day), "--out", str(tmp_path), "--part", "test", "--nested"]) == 0
    names = sorted(p.name for p in (tmp_path / "test" / "synth_day").iterdir())
    assert names == [
        "synth_day_calibration.zip",
        "synth_day_events_left.zip",
        "synth_day_image_exposure_timestamps_left.txt",
        "synth_day_image_timestamps.txt",
        "synth_day_images_rectified_left.zip",
    ]
