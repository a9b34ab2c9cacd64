"""Process-level faults: what every command meets before it reads any input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import dsecmod

PACKAGE = Path(dsecmod.__file__).parent


@pytest.mark.fault("silent", "every")
def test_no_writable_numba_cache_still_imports_every_kernel(tmp_path: Path) -> None:
    """A user who can write neither the install tree nor $HOME: numba finds no cache folder (simulated by allowing
    only its user-wide locator, under a path that is a file). Every module with a kernel still imports and runs
    (compiled without a cache) instead of failing at import."""
    modules = sorted(
        ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts)
        for p in PACKAGE.rglob("*.py")
        if "from dsecmod.jit import njit" in p.read_text()
    )
    assert len(modules) >= 10
    (tmp_path / "file").write_text("")
    nowhere = str(tmp_path / "file" / "cache")
    env = {
        **os.environ,
        "NUMBA_CACHE_LOCATOR_CLASSES": "numba.core.caching.UserWideCacheLocator",
        "HOME": nowhere,
        "XDG_CACHE_HOME": nowhere,
    }
    code = (
        "import importlib, sys, numpy as np\n"
        "for name in sys.argv[1:]: importlib.import_module(name)\n"
        "from dsecmod.evaluation.iou import box_iou_inclusive\n"
        "print(box_iou_inclusive(np.array([[0., 0, 9, 9]]), np.array([[0., 0, 9, 9]])))"
    )
    run = subprocess.run([sys.executable, "-c", code, *modules], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[[1.]]"


@pytest.mark.fault("silent", "convert")
def test_a_truncated_png_is_one_line_with_libpngs_complaint(cli, user_error, workspace: Path, tree_digest) -> None:
    """libpng prints its own lines on stderr while OpenCV decodes a damaged PNG: they are caught and become part of
    dsecmod's one message instead of coming before it."""
    png = sorted((workspace / "raw" / "tiny" / "images" / "left" / "rectified").glob("*.png"))[1]
    png.write_bytes(png.read_bytes()[: png.stat().st_size // 2])
    before = tree_digest(workspace / "raw")
    outcome = cli("convert", workspace / "raw" / "tiny", "--out", workspace / "out", "--quiet")
    line = user_error(outcome, png, "cannot be decoded", "unzip the images again")
    assert "libpng" in line and outcome.stderr.strip() == line
    assert tree_digest(workspace / "raw") == before and not (workspace / "out" / "tiny").exists()


# the deprecated spellings of options reach the same checks as the new ones: a warning line, then the one error
DEPRECATED = [
    ("convert", ["convert", "{raw}", "--out", "{ws}/out", "--config", "{ws}/missing.yaml"]),
    ("export", ["export", "shards", "{ws}/converted", "--out", "{ws}/shards", "--split", "{ws}/missing.yaml"]),
    ("eval", ["eval", "--pred", "{ws}/p.csv", "--gt", "{ws}/converted", "--split", "{ws}/missing.yaml"]),
    ("labels", ["labels", "stats", "{ws}/converted", "--split", "{ws}/missing.yaml"]),
    ("labels", ["labels", "check", "{ws}/converted/tiny", "--config", "{ws}/missing.yaml"]),
    (
        "baseline",
        [
            "baseline",
            "train",
            "--shards",
            "{ws}/converted",
            "--model",
            "renet",
            "--out",
            "{ws}/run",
            "--config",
            "{ws}/missing.yaml",
        ],
    ),
]


@pytest.mark.fault("bad-value", "aliases")
@pytest.mark.parametrize(("command", "argv"), DEPRECATED, ids=[" ".join(a[:2]) for _, a in DEPRECATED])
def test_deprecated_spelling_gives_the_same_error(
    cli, user_error, workspace: Path, tree_digest, command: str, argv: list[str]
) -> None:
    (workspace / "p.csv").write_text("")
    inputs = (workspace / "raw", workspace / "converted", workspace / "p.csv")
    before = tree_digest(*inputs)
    args = [a.format(raw=workspace / "raw" / "tiny", ws=workspace) for a in argv]
    outcome = cli(*args)
    user_error(outcome, workspace / "missing.yaml")
    assert "deprecated" in outcome.stderr.splitlines()[0]
    assert tree_digest(*inputs) == before


def test_every_crash_point_is_killed_by_a_test() -> None:
    """A crash point that no fault case kills at proves nothing: each name in the package appears in tests/faults."""
    import re

    names = {m for p in PACKAGE.rglob("*.py") for m in re.findall(r'crash_point\("([a-z.]+)"\)', p.read_text())}
    assert len(names) >= 8
    cases = "".join(p.read_text() for p in Path(__file__).parent.glob("test_*.py") if p != Path(__file__))
    assert not sorted(n for n in names if f'"{n}' not in cases), "crash points no fault case kills at"


# --- output-path: a read-only folder (a read-only bind mount, which root cannot write either) --------------------

READ_ONLY = [  # command -> argv writing into {ro}, a read-only folder
    ("convert", ["convert", "{ws}/raw/tiny", "--out", "{ro}/out", "--quiet"]),
    ("export", ["export", "shards", "{ws}/converted", "--out", "{ro}/shards", "--split-file", "synthetic", "--quiet"]),
    ("export", ["export", "renet", "{ws}/converted", "--out", "{ro}/renet", "--split-file", "synthetic", "--quiet"]),
    ("labels import", ["labels", "import", "--from", "coco", "{ws}/coco.json", "--out", "{ro}/labels"]),
    ("labels export", ["labels", "export", "--to", "coco", "{ws}/converted/tiny", "--out", "{ro}/tiny.json"]),
    ("labels check", ["labels", "check", "{ws}/converted/tiny", "--json", "{ro}/check.json"]),
    ("synth", ["synth", "{ro}", "--name", "s", "--seconds", "0.2", "--quiet"]),
    ("review", ["review", "{ws}/converted/tiny", "--save", "{ro}/r.rrd", "--quiet"]),
    ("preview", ["preview", "{ws}/converted/tiny", "--out", "{ro}/preview", "--quiet"]),
]


def _read_only_mount(folder: Path) -> tuple[str, ...]:
    """A command prefix that runs the rest with `folder` made read-only (a bind mount in a private mount namespace,
    which root cannot write either)."""
    return (
        "unshare",
        "-m",
        "sh",
        "-c",
        f"mount --bind '{folder}' '{folder}' && mount -o remount,bind,ro '{folder}' && exec \"$0\" \"$@\"",
    )


@pytest.fixture
def read_only(tmp_path: Path) -> Path:
    """A folder that nobody can write; skips where the machine allows no mount namespace."""
    folder = tmp_path / "ro"
    folder.mkdir()
    probe = subprocess.run([*_read_only_mount(folder), "sh", "-c", f"! touch '{folder}/x'"], capture_output=True)
    if probe.returncode:
        pytest.skip(f"no read-only bind mount here (unshare -m: {probe.stderr.decode().strip()[:120]})")
    return folder


@pytest.mark.parametrize(
    ("command", "argv"), [pytest.param(c, a, marks=pytest.mark.fault("output-path", c)) for c, a in READ_ONLY]
)
def test_a_read_only_output_folder_is_one_clear_error(
    workspace: Path, read_only: Path, cli, cli_process, user_error, tree_digest, command: str, argv: list[str]
) -> None:
    assert (
        cli("labels", "export", "--to", "coco", workspace / "converted" / "tiny", "--out", workspace / "coco.json").code
        == 0
    )
    before = tree_digest(workspace)
    outcome = cli_process(*(a.format(ws=workspace, ro=read_only) for a in argv), prefix=_read_only_mount(read_only))
    user_error(outcome, read_only)
    assert tree_digest(workspace) == before and list(read_only.iterdir()) == []
