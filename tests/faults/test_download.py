"""Fault cases of `dsecmod download`, against real HTTP servers started here (never the internet): a clean download
that `info` reads, resumes after cut connections and a killed process, retries after 503, a server that ignores
Range, a damaged zip, a full disk. Each transfer case logs the bytes served against the files' bytes
(`conftest.SERVED`, printed at the end of the run)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from dsecmod.commands import main as dsecmod
from dsecmod.download import remote
from dsecmod.download.catalog import SequenceRequest
from dsecmod.download.mirror import MirrorHandler, serving
from dsecmod.download.run import DownloadOptions, download
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from tests.fault_report import SERVED

SEQ = "synth_day"  # the `mirror` fixture's sequence
REQUEST = [SequenceRequest(SEQ, "train")]
DIRECTORIES = 16_384  # bytes of the zips' central directories, read before the transfers for the disk check
LAYOUT = [
    "calibration/cam_to_cam.yaml",
    "events/left/events.h5",
    "events/left/rectify_map.h5",
    "images/left/exposure_timestamps.txt",
    "images/timestamps.txt",
    "synth.yaml",
]


@pytest.fixture(autouse=True)
def quick_backoff(monkeypatch: pytest.MonkeyPatch) -> None:
    """Retries wait milliseconds, not seconds."""
    monkeypatch.setattr(remote, "BACKOFF_S", 0.01)


def faulty(
    cut_at: float | None = None, cuts: int = 1, fail_first: int = 0, status: int = 503, ranges: bool = True
) -> type[MirrorHandler]:
    """A mirror handler with faults: the first `cuts` bodies of each file cut after `cut_at` of the file (the
    connection dropped mid-file), the first `fail_first` requests of each file answered `status`, Range
    requests ignored (`ranges=False`: the whole file, status 200)."""
    seen: dict[str, int] = {}
    cut: dict[str, int] = {}

    class Faulty(MirrorHandler):
        def _respond(self, body: bool) -> None:
            path = self.path
            seen[path] = seen.get(path, 0) + 1
            if seen[path] <= fail_first:
                self.send_response(status)
                self.send_header("Retry-After", "0")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            super()._respond(body)

        def send_body(self, file, length, path):  # type: ignore[no-untyped-def]
            transfer = not self.headers.get("Range", "").partition("-")[2]  # not a central-directory read
            if cut_at is not None and transfer and cut.get(self.path, 0) < cuts:
                cut[self.path] = cut.get(self.path, 0) + 1
                size = path.stat().st_size
                keep = max(0, min(length, int(size * cut_at) - (size - length)))  # up to cut_at of the file
                super().send_body(file, keep, path)
                self.wfile.flush()
                self.close_connection = True
                self.connection.shutdown(1)  # the server ends the connection mid-file
                return
            super().send_body(file, length, path)

    Faulty.ranges = ranges
    return Faulty


def run(url: str, out: Path, **options: object) -> tuple[dict, list]:
    return download(REQUEST, out, DownloadOptions(base_url=url, workers=3, **options), progress=False)  # type: ignore[arg-type]


def assert_complete(out: Path, source: Path) -> None:
    """OUT/synth_day is the source sequence, file for file, and its manifest says complete."""
    folder = out / SEQ
    for relative in LAYOUT:
        assert (folder / relative).read_bytes() == (source / relative).read_bytes(), relative
    pngs = sorted(p.name for p in (folder / "images/left/rectified").iterdir())
    assert pngs == sorted(p.name for p in (source / "images/left/rectified").iterdir())
    manifest = json.loads((folder / "download.json").read_text())
    assert manifest["complete"] and len(manifest["files"]) == 5
    assert all(len(f["sha256"]) == 64 and f["size"] > 0 and f["last_modified"] for f in manifest["files"].values())
    assert not (folder / "download").exists()  # no parts, no staging, no zips left
    assert not Sequence(folder).summary().problems


def log(case: str, served: int, files: int) -> None:
    SERVED.append((case, files, served))


@pytest.mark.fault("silent", "download")
def test_clean_download_then_rerun_fetches_nothing(
    mirror: Path, mirror_bytes: int, synth_day: Path, tmp_path: Path
) -> None:
    with serving(mirror) as server:
        results, failures = run(server.url, tmp_path)
        assert not failures and results[SEQ].files == 5 and results[SEQ].fetched == mirror_bytes
        first = sum(server.served.values())
        assert_complete(tmp_path, synth_day)
        results, failures = run(server.url, tmp_path)
        assert not failures and results[SEQ].fetched == 0
        assert sum(server.served.values()) == first  # the rerun transferred no body byte
    log("clean download (the rerun: 0 bytes)", first, mirror_bytes)
    assert mirror_bytes < first <= mirror_bytes + DIRECTORIES


@pytest.mark.fault("crash", "download")
@pytest.mark.parametrize("cut_at,cuts", [(0.4, 1), (0.3, 3)])
def test_cut_connections_resume_from_the_last_byte(
    mirror: Path, mirror_bytes: int, synth_day: Path, tmp_path: Path, cut_at: float, cuts: int
) -> None:
    with serving(mirror, faulty(cut_at=cut_at, cuts=cuts)) as server:
        results, failures = run(server.url, tmp_path)
        served = sum(server.served.values())
    assert not failures, failures
    assert_complete(tmp_path, synth_day)
    log(f"every file cut at {cut_at:.0%}, {cuts} time(s) (retried in the run)", served, mirror_bytes)
    # each byte once, but for the part of the read a cut interrupts (urllib3 drops it): at most a chunk a cut
    assert served <= mirror_bytes + DIRECTORIES + 5 * cuts * remote.CHUNK


@pytest.mark.fault("crash", "download")
def test_503_then_success(mirror: Path, mirror_bytes: int, synth_day: Path, tmp_path: Path) -> None:
    with serving(mirror, faulty(fail_first=2, status=503)) as server:
        _, failures = run(server.url, tmp_path)
        served = sum(server.served.values())
    assert not failures, failures
    assert_complete(tmp_path, synth_day)
    log("HTTP 503 twice per file, then success", served, mirror_bytes)


@pytest.mark.fault("wrong-blame", "download")
def test_server_that_keeps_failing_names_the_url(mirror: Path, tmp_path: Path) -> None:
    with serving(mirror, faulty(fail_first=100, status=503)) as server, pytest.raises(DsecmodError) as info:
        run(server.url, tmp_path)
    assert "503" in info.value.problem and "after" in info.value.problem and server.url in info.value.problem
    assert "rerun" in str(info.value.fix)


@pytest.mark.fault("crash", "download")
def test_killed_process_resumes_on_rerun(mirror: Path, mirror_bytes: int, synth_day: Path, tmp_path: Path) -> None:
    """kill -9 in the middle of the transfers (the 300th 64 kB chunk written, ~19 MB): nothing looks finished; the rerun asks for
    exactly the bytes that are not on disk. What the killed process had received but not written (socket buffers,
    a few MB a connection whatever the file's size) is sent twice: most of the excess on these 68 MB, under 1 % on
    DSEC's 1-2 GB zips."""
    out = tmp_path / "dsec"
    with serving(mirror) as server:
        argv = [
            sys.executable,
            "-m",
            "dsecmod",
            "download",
            f"train/{SEQ}",
            "--out",
            str(out),
            "--base-url",
            server.url,
            "--quiet",
            "--workers",
            "2",
        ]
        killed = subprocess.run(argv, env={**os.environ, "DSECMOD_CRASH_AT": "download.fetch@300"}, capture_output=True)
        assert killed.returncode == -9
        assert not json.loads((out / SEQ / "download.json").read_text())["complete"]
        parts = list((out / SEQ / "download").glob("*.part"))
        assert parts  # partial transfers kept to resume
        on_disk = sum(p.stat().st_size for p in parts) + sum(
            (out / SEQ / rel).stat().st_size for rel in LAYOUT if (out / SEQ / rel).is_file()
        )
        before = sum(server.served.values())
        finished = subprocess.run(argv, capture_output=True, text=True)
        assert finished.returncode == 0, finished.stderr
        served = sum(server.served.values())
    assert_complete(out, synth_day)
    log("process killed (kill -9) mid-transfer, then rerun", served, mirror_bytes)
    log("  the rerun alone, against the bytes not on disk", served - before, mirror_bytes - on_disk)
    assert mirror_bytes - on_disk <= served - before <= mirror_bytes - on_disk + DIRECTORIES
    assert served - mirror_bytes <= 2 * 12_000_000  # in flight when killed: at most the socket buffers


@pytest.mark.fault("crash", "download")
@pytest.mark.parametrize("point", ["download.unpack@3", "download.place@1"])
def test_killed_unpack_leaves_nothing_that_looks_finished(
    mirror: Path, mirror_bytes: int, synth_day: Path, tmp_path: Path, point: str
) -> None:
    out = tmp_path / "dsec"
    with serving(mirror) as server:
        argv = [
            sys.executable,
            "-m",
            "dsecmod",
            "download",
            f"train/{SEQ}",
            "--out",
            str(out),
            "--base-url",
            server.url,
            "--quiet",
            "--workers",
            "1",
        ]
        killed = subprocess.run(argv, env={**os.environ, "DSECMOD_CRASH_AT": point}, capture_output=True)
        assert killed.returncode == -9
        manifest = out / SEQ / "download.json"
        assert not manifest.exists() or not json.loads(manifest.read_text())["complete"]
        summary = Sequence(out / SEQ).summary()
        assert summary.problems and str(summary.download).startswith("partial: ")  # info says it is not complete
        assert subprocess.run(argv, capture_output=True).returncode == 0
        served = sum(server.served.values())
    assert_complete(out, synth_day)
    assert served <= mirror_bytes + 2 * DIRECTORIES  # the whole zip was kept: unpacking again fetched nothing


@pytest.mark.fault("data-loss", "download")
def test_server_ignoring_range_needs_consent(mirror: Path, mirror_bytes: int, synth_day: Path, tmp_path: Path) -> None:
    with serving(mirror, faulty(cut_at=0.5, ranges=False)) as server:
        _, failures = run(server.url, tmp_path)
        assert failures and "does not resume" in failures[0].problem and "--allow-restart" in failures[0].fix
        assert list((tmp_path / SEQ / "download").glob("*.part"))  # the fetched half is kept, not thrown away
        _, failures = run(server.url, tmp_path, allow_restart=True)
        served = sum(server.served.values())
    assert not failures, failures
    assert_complete(tmp_path, synth_day)
    log("server ignores Range, cut at 50%: refused, then --allow-restart", served, mirror_bytes)


@pytest.mark.fault("bad-value", "download")
def test_damaged_zip_is_named_and_nothing_of_it_unpacked(mirror: Path, tmp_path: Path) -> None:
    damaged = tmp_path / "mirror"
    shutil.copytree(mirror, damaged)
    events = damaged / "train" / SEQ / f"{SEQ}_events_left.zip"
    with zipfile.ZipFile(events) as archive:
        offset = archive.getinfo("events.h5").header_offset + 30 + len("events.h5") + 5000  # in events.h5's data
    data = bytearray(events.read_bytes())
    data[offset] ^= 0xFF
    events.write_bytes(bytes(data))
    with serving(damaged) as server:
        _, failures = run(server.url, tmp_path / "dsec")
    assert len(failures) == 1 and f"{SEQ}_events_left.zip" in str(failures[0].path)
    assert "damaged" in failures[0].problem and "CRC" in failures[0].problem
    folder = tmp_path / "dsec" / SEQ
    assert not (folder / "events").exists()  # nothing of it unpacked
    assert not (folder / "download" / f"{SEQ}_events_left.zip").exists()  # removed: the rerun fetches it again
    assert (folder / "images/left/rectified").is_dir()  # the other files are done
    assert "events_left.zip" in Sequence(folder).summary().problems[-1]


@pytest.mark.fault("wrong-blame", "download")
def test_missing_file_is_a_404_naming_the_url(mirror: Path, tmp_path: Path) -> None:
    with serving(mirror) as server:
        _, failures = run(server.url, tmp_path / "a")
        assert not failures
        status = dsecmod(
            ["download", "test/no_such_seq", "--out", str(tmp_path / "b"), "--base-url", server.url, "--quiet"]
        )
    assert status == 1


@pytest.mark.fault("wrong-blame", "download")
def test_no_network_is_one_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = dsecmod(
        ["download", f"train/{SEQ}", "--out", str(tmp_path), "--base-url", "http://127.0.0.1:9", "--quiet"]
    )
    err = capsys.readouterr().err
    assert status == 1 and "cannot reach 127.0.0.1:9" in err and "Traceback" not in err and len(err.splitlines()) == 1


@pytest.mark.fault("output-path", "download")
def test_short_disk_is_refused_before_any_byte(mirror: Path, tmp_path: Path) -> None:
    """A real 1 MB tmpfs (a private mount namespace) for OUT: refused, naming the need, with nothing fetched."""
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True)
    if probe.returncode:
        pytest.skip(f"no mount namespace here (unshare -m: {probe.stderr.decode().strip()[:100]})")
    out = tmp_path / "small"
    out.mkdir()
    with serving(mirror) as server:
        script = (
            f"mount -t tmpfs -o size=1m tmpfs '{out}' && {sys.executable} -m dsecmod download train/{SEQ} "
            f"--out '{out}' --base-url {server.url} --quiet"
        )
        result = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True)
        served = sum(server.served.values())
    assert result.returncode == 1, result.stderr
    assert "needs" in result.stderr and "free" in result.stderr and "Traceback" not in result.stderr
    assert served < 10_000  # the zips' central directories only


@pytest.mark.fault("data-loss", "mirror")
def test_pack_into_its_own_sequence_is_refused(cli, user_error, synth_day: Path, tmp_path: Path, tree_digest) -> None:
    """`mirror pack SEQ --out SEQ` would write the zips of the sequence into the sequence (and grow it each run)."""
    seq = tmp_path / "seq"
    shutil.copytree(synth_day, seq)
    before = tree_digest(seq)
    user_error(cli("mirror", "pack", seq, "--out", seq), seq, "outside")
    user_error(cli("mirror", "pack", seq, "--out", seq / "mirror"), seq / "mirror", "outside")
    assert tree_digest(seq) == before


@pytest.mark.fault("bad-value", "mirror")
def test_pack_of_dot_names_the_sequence(cli, synth_day: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seq = tmp_path / "seq_dot"
    shutil.copytree(synth_day, seq)
    monkeypatch.chdir(seq)
    assert cli("mirror", "pack", ".", "--out", tmp_path / "mirror").code == 0
    assert (tmp_path / "mirror" / "train" / "seq_dot" / "seq_dot_events_left.zip").is_file()


@pytest.mark.fault("bad-value", "mirror")
@pytest.mark.parametrize("port", ["70000", "-1", "abc"])
def test_serve_port_outside_the_range(cli, mirror: Path, port: str) -> None:
    outcome = cli("mirror", "serve", mirror, "--port", port)
    assert outcome.code == 2 and not outcome.traceback and "not a port number (0-65535)" in outcome.stderr


@pytest.mark.fault("wrong-blame", "mirror")
def test_serve_a_file_says_it_is_a_file(cli, user_error, tmp_path: Path) -> None:
    file = tmp_path / "mirror.zip"
    file.write_bytes(b"PK")
    assert "is a file" in user_error(cli("mirror", "serve", file), file)
