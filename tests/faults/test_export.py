"""Fault cases of `dsecmod export shards | renet | verify`, of the converted sequences they read and of the shard
reader `baseline train` uses: damaged inputs and outputs, held locks and kills at the crash points."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import pytest

from dsecmod.files import CRASH_ENV, LOCK_FILE, output_lock

SEQ = "tiny"
SHARD_ARGS = ("--shard-size", "1", "--quiet")  # ~0.5-0.7 MB a frame: a clip or two a shard


@pytest.fixture
def ws(workspace: Path) -> Path:
    """The workspace with WS/split.yaml putting the tiny sequence in train."""
    (workspace / "split.yaml").write_text(f"train: [{SEQ}]\n")
    return workspace


def shards_args(ws: Path, out: Path, *extra: str) -> list[str | Path]:
    return ["export", "shards", ws / "converted", "--out", out, "--split-file", ws / "split.yaml", *SHARD_ARGS, *extra]


def renet_args(ws: Path, out: Path) -> list[str | Path]:
    return ["export", "renet", ws / "converted", "--out", out, "--split-file", ws / "split.yaml", "--quiet"]


def shard(out: Path, i: int) -> Path:
    return out / f"train-{i:06d}.tar"


# --- false-fix: verify names the shard and `export again`; exporting again repairs it -----------------------------


@pytest.mark.fault("false-fix", "export")
def test_flipped_byte_is_found_by_verify_and_rewritten_by_export(cli, user_error, ws: Path, relative_digest) -> None:
    out = ws / "shards"
    assert cli(*shards_args(ws, out)).code == 0
    good = relative_digest(out, skip=(LOCK_FILE,))
    data = bytearray(shard(out, 1).read_bytes())
    data[len(data) // 2] ^= 1
    shard(out, 1).write_bytes(bytes(data))
    user_error(cli("export", "verify", out), shard(out, 1), "sha256", "export again")
    again = cli(*shards_args(ws, out))
    kept = len(list(out.glob("train-*.tar"))) - 1
    assert again.code == 0 and f"resumed: 1 shards written, {kept} kept" in again.stdout, again.stdout
    assert cli("export", "verify", out).code == 0
    assert relative_digest(out, skip=(LOCK_FILE,)) == good


@pytest.mark.fault("bad-value", "baseline")
def test_truncated_shard_stops_training_with_one_line(cli, user_error, ws: Path) -> None:
    out = ws / "shards"
    assert cli(*shards_args(ws, out)).code == 0
    shard(out, 2).write_bytes(shard(out, 2).read_bytes()[:5000])
    run = ws / "run"
    user_error(
        cli(
            "baseline",
            "train",
            "--shards",
            out,
            "--model",
            "renet",
            "--train-config",
            "cpu-fast",
            "--out",
            run,
            "--max-steps",
            "1",
            "--loader-workers",
            "1",
            "--quiet",
        ),
        shard(out, 2),
        "export again",
    )
    assert not (run / "checkpoint.pt").exists()


@pytest.mark.fault("bad-value", "baseline")
@pytest.mark.parametrize("workers", ["0", "1"])
def test_flipped_bytes_in_a_shard_stop_training_with_one_line(cli, user_error, ws: Path, workers: str) -> None:
    """Same size, tar headers intact, a window's compressed bytes changed: Blosc2 has no checksum, so the shard's
    sha256 is checked as it is read; in a DataLoader worker too, the error is the worker's one line."""
    out = ws / "shards"
    assert cli(*shards_args(ws, out)).code == 0
    data = bytearray(shard(out, 0).read_bytes())
    for i in range(len(data) // 2, len(data) // 2 + 64):
        data[i] ^= 0xFF
    shard(out, 0).write_bytes(bytes(data))
    run = ws / "run"
    user_error(
        cli(
            "baseline",
            "train",
            "--shards",
            out,
            "--model",
            "renet",
            "--train-config",
            "cpu-fast",
            "--out",
            run,
            "--max-steps",
            "1",
            "--loader-workers",
            workers,
            "--quiet",
        ),
        shard(out, 0),
        "sha256",
        "export again",
    )
    assert not (run / "checkpoint.pt").exists()


# --- bad-value: a damaged converted sequence is one line naming its file and `convert the sequence again` --------


def _cut_png(seq: Path) -> Path:
    png = sorted((seq / "rgb").iterdir())[2]
    png.write_bytes(png.read_bytes()[:-100])
    return png


def _missing_png(seq: Path) -> Path:
    png = sorted((seq / "rgb").iterdir())[1]
    png.unlink()
    return png


def _binary_frames(seq: Path) -> Path:
    (seq / "frames.csv").write_bytes(b"\xff\xfe\x00garbage")
    return seq / "frames.csv"


def _short_row(seq: Path) -> Path:
    lines = (seq / "frames.csv").read_text().splitlines()
    (seq / "frames.csv").write_text("\n".join(lines[:-1] + [lines[-1].rsplit(",", 3)[0]]) + "\n")
    return seq / "frames.csv"


def _fewer_frames(seq: Path) -> Path:
    lines = (seq / "frames.csv").read_text().splitlines()
    (seq / "frames.csv").write_text("\n".join(lines[:-2]) + "\n")
    (seq / "meta.yaml").write_text(
        (seq / "meta.yaml").read_text().replace(f"frames: {len(lines) - 1}\n", f"frames: {len(lines) - 3}\n")
    )
    return seq / "events.h5"


def _no_frame(seq: Path) -> Path:
    (seq / "frames.csv").write_text((seq / "frames.csv").read_text().splitlines()[0] + "\n")
    return seq / "frames.csv"


def _corrupt_meta(seq: Path) -> Path:
    (seq / "meta.yaml").write_text("sequence: [unclosed\n")
    return seq / "meta.yaml"


def _missing_meta(seq: Path) -> Path:
    (seq / "meta.yaml").unlink()
    return seq / "meta.yaml"


def _damaged_events_chunk(seq: Path) -> Path:
    """Bytes in the middle of one stored chunk of events.h5 overwritten: the file opens, that chunk fails to decode."""
    path = seq / "events.h5"
    with h5py.File(path, "r") as f:
        dataset = f[sorted(f)[0]]
        info = dataset.id.get_chunk_info(dataset.id.get_num_chunks() // 2)
    with path.open("r+b") as file:
        file.seek(info.byte_offset + info.size // 2)
        file.write(bytes(range(256))[: max(1, min(64, info.size // 4))])
    return path


DAMAGED_SEQUENCE = [
    _damaged_events_chunk,
    _cut_png,
    _missing_png,
    _binary_frames,
    _short_row,
    _fewer_frames,
    _no_frame,
    _corrupt_meta,
    _missing_meta,
]


@pytest.mark.fault("bad-value", "export")
@pytest.mark.parametrize("damage", DAMAGED_SEQUENCE, ids=lambda f: f.__name__.strip("_"))
def test_damaged_converted_sequence_is_one_line(
    cli, user_error, ws: Path, tree_digest, damage: Callable[[Path], Path]
) -> None:
    blamed = damage(ws / "converted" / SEQ)
    before = tree_digest(ws / "converted")
    out = ws / "shards"
    user_error(cli(*shards_args(ws, out)), blamed, "convert the sequence again")
    assert tree_digest(ws / "converted") == before
    assert not (out / "index.json").exists() and not list(out.glob("*.tar"))


READERS_OF_CONVERTED_EVENTS = {
    "export renet": lambda ws, seq: renet_args(ws, ws / "renet"),
    "review": lambda ws, seq: ["review", seq, "--save", ws / "r.rrd", "--quiet"],
    "preview": lambda ws, seq: ["preview", seq, "--out", ws / "preview", "--every", "1", "--quiet"],
}


@pytest.mark.parametrize(
    "command",
    [pytest.param(c, marks=pytest.mark.fault("bad-value", c)) for c in READERS_OF_CONVERTED_EVENTS],
)
def test_damaged_converted_events_are_one_line_in_every_reader(cli, user_error, ws: Path, command: str) -> None:
    """Every command that reads a converted events.h5 names it when a chunk fails to decode (h5py's own error is
    "filter returned failure during read": not a missing filter), and says to convert again."""
    seq = ws / "converted" / SEQ
    blamed = _damaged_events_chunk(seq)
    line = user_error(cli(*READERS_OF_CONVERTED_EVENTS[command](ws, seq)), blamed, "convert the sequence again")
    assert "filter" not in line.split("could not be read")[0]


@pytest.mark.fault("bad-value", "export")
def test_cut_png_is_not_copied_into_the_renet_layout(cli, user_error, ws: Path) -> None:
    blamed = _cut_png(ws / "converted" / SEQ)
    user_error(cli(*renet_args(ws, ws / "renet")), blamed, "convert the sequence again")
    assert not (ws / "renet" / "RGB-images").exists()


# --- silent: nothing to export --------------------------------------------------------------------------------------


@pytest.mark.fault("silent", "export")
def test_clip_longer_than_every_sequence_is_an_error(cli, user_error, ws: Path) -> None:
    out = ws / "shards"
    frames = len((ws / "converted" / SEQ / "frames.csv").read_text().splitlines()) - 1
    user_error(
        cli(*shards_args(ws, out, "--clip", "50")),
        "--clip 50",
        f"the longest, {SEQ}, has {frames} frames",
        f"--clip {frames} or less",
    )
    assert not (out / "index.json").exists()


# --- output-path ----------------------------------------------------------------------------------------------------


@pytest.mark.fault("output-path", "export")
@pytest.mark.parametrize("where", ["out", "parent"])
def test_out_that_is_or_lies_under_a_file(cli, user_error, ws: Path, where: str) -> None:
    blocker = ws / "a_file"
    blocker.write_text("the user's")
    out = blocker if where == "out" else blocker / "shards"
    user_error(cli(*shards_args(ws, out)), blocker, "choose another output path")
    user_error(cli(*renet_args(ws, out)), blocker, "choose another output path")
    assert blocker.read_text() == "the user's"


@pytest.mark.fault("output-path", "export")
def test_corrupt_index_of_an_export_is_written_again(cli, user_error, ws: Path, relative_digest) -> None:
    out = ws / "shards"
    assert cli(*shards_args(ws, out)).code == 0
    good = relative_digest(out, skip=(LOCK_FILE,))
    (out / "index.json").write_text('{"format": "dsecmod-shards", "trunc')
    user_error(cli("export", "verify", out), out / "index.json", "export again")
    assert cli(*shards_args(ws, out)).code == 0  # the named fix works
    assert relative_digest(out, skip=(LOCK_FILE,)) == good


@pytest.mark.fault("output-path", "export")
def test_corrupt_index_beside_other_files_is_left_alone(cli, user_error, ws: Path, relative_digest) -> None:
    out = ws / "theirs"
    out.mkdir()
    (out / "index.json").write_text("[1, 2]")
    (out / "train-000000.tar").write_bytes(b"their tar")
    (out / "notes.txt").write_text("their notes")
    before = relative_digest(out, skip=(LOCK_FILE,))
    user_error(cli(*shards_args(ws, out)), out / "index.json", "notes.txt", "choose another --out")
    assert relative_digest(out, skip=(LOCK_FILE,)) == before


@pytest.mark.fault("output-path", "export")
def test_files_no_export_wrote_are_never_removed(cli, user_error, ws: Path, relative_digest) -> None:
    out = ws / "mixed"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    (out / "train-000000.tar").write_bytes(b"a tar of the user's")
    before = relative_digest(out, skip=(LOCK_FILE,))
    user_error(cli(*shards_args(ws, out)), out / "train-000000.tar", "move those files away")
    assert relative_digest(out, skip=(LOCK_FILE,)) == before
    (out / "train-000000.tar").unlink()
    assert cli(*shards_args(ws, out)).code == 0
    assert cli(*shards_args(ws, out, "--clip", "2")).code == 0  # another config replaces the shards, not the notes
    assert (out / "notes.txt").read_text() == "keep me"


# --- concurrency ----------------------------------------------------------------------------------------------------


@pytest.mark.fault("concurrency", "export")
@pytest.mark.parametrize("layout", ["shards", "renet"])
def test_second_export_into_a_locked_folder(cli, user_error, ws: Path, layout: str) -> None:
    out = ws / "out"
    args = shards_args(ws, out) if layout == "shards" else renet_args(ws, out)
    with output_lock(out):
        user_error(cli(*args), out, f"pid {os.getpid()}", "wait until it finishes")
    assert sorted(p.name for p in out.iterdir()) == [LOCK_FILE]
    assert cli(*args).code == 0


# --- crash: a kill at each crash point, then the rerun -------------------------------------------------------------


@pytest.mark.fault("crash", "export")
@pytest.mark.parametrize("point", ["export.shard@2", "export.index@1", "export.index@2"])
def test_killed_shard_export_reruns_byte_identically(cli, cli_process, ws: Path, relative_digest, point: str) -> None:
    assert cli(*shards_args(ws, ws / "whole")).code == 0
    whole = relative_digest(ws / "whole", skip=(LOCK_FILE,))
    out = ws / "shards"
    killed = cli_process(*shards_args(ws, out), env={CRASH_ENV: point})
    assert killed.code == -9, killed.stderr
    if point == "export.index@2":  # killed after index.json: finished, only the run key is left to remove
        assert cli("export", "verify", out).code == 0
    else:
        assert not (out / "index.json").exists() and (out / ".export_run_key").exists()
    assert cli(*shards_args(ws, out)).code == 0
    assert relative_digest(out, skip=(LOCK_FILE,)) == whole


@pytest.mark.fault("crash", "export")
def test_killed_renet_export_reruns_byte_identically(cli, cli_process, ws: Path, relative_digest) -> None:
    assert cli(*renet_args(ws, ws / "whole")).code == 0
    whole = relative_digest(ws / "whole", skip=(LOCK_FILE,))
    out = ws / "renet"
    killed = cli_process(*renet_args(ws, out), env={CRASH_ENV: "export.renet@3"})
    assert killed.code == -9, killed.stderr
    assert not (out / "DSEC-GT.pkl").exists() and len(list((out / "RGB-images" / SEQ).iterdir())) == 3
    assert cli(*renet_args(ws, out)).code == 0
    assert relative_digest(out, skip=(LOCK_FILE,)) == whole


@pytest.mark.fault("crash", "export")
def test_pickle_of_an_earlier_run_is_gone_while_the_layout_is_rewritten(cli, cli_process, ws: Path) -> None:
    out = ws / "renet"
    assert cli(*renet_args(ws, out)).code == 0
    shutil.rmtree(out / "Event-images")
    assert cli_process(*renet_args(ws, out), env={CRASH_ENV: "export.renet"}).code == -9
    assert not (out / "DSEC-GT.pkl").exists()
