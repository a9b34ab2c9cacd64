"""A local DSEC mirror: sequence folders in DSEC's layout packed into the download server's layout
(`<root>/<part>/<seq>/<seq>_<file>`: the two zips and the calibration zip, the two timestamp files), and an HTTP
server for such a folder with what `dsecmod download` relies on (HEAD, Content-Length, Last-Modified, ETag,
single Range requests with If-Range). Python's `http.server` answers Range requests with the whole file, so a
download from it could never resume. For a lab serving its copy of the official zips, for the demo, and for the
tests (which subclass `MirrorHandler` to inject faults)."""

from __future__ import annotations

import email.utils
import re
import threading
import zipfile
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, BinaryIO
from urllib.parse import unquote, urlsplit

from dsecmod.download.catalog import PARTS
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.files import atomic_path, output_folder, refuse_overlap

RANGE = re.compile(r"bytes=(\d+)-(\d*)")
CHUNK = 1 << 16


def pack_sequence(folder: str | Path, root: str | Path, part: str = "train", nested: bool = False) -> list[Path]:
    """Write one DSEC sequence folder's five DSEC-MOD files into the mirror `root`; members at each zip's root, or
    under a folder named as the zip when `nested` (the server's inner layout is not documented: both must work).
    Stored, not deflated: events.h5 and the PNGs are compressed already."""
    if part not in PARTS:
        raise DsecmodError(f"unknown server folder '{part}'", None, f"use one of: {', '.join(PARTS)}")
    sequence = Sequence(folder)
    name = sequence.name
    refuse_overlap(Path(root), [sequence.path], "mirror folder")  # packing into the sequence would grow it
    out = output_folder(Path(root) / part / name, "mirror folder")
    zips = {
        "events_left.zip": [sequence.require("events"), sequence.require("rectify_map")],
        "images_rectified_left.zip": sequence.image_paths,
        "calibration.zip": [
            sequence.require("calibration"),  # and a synthetic sequence's metadata
            *[p for p in [sequence.path / "synth.yaml"] if p.is_file()],
        ],
    }
    written = []
    for suffix, files in zips.items():
        target = out / f"{name}_{suffix}"
        inner = f"{name}_{suffix.removesuffix('.zip')}/" if nested else ""
        with atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
            for file in files:
                archive.write(file, inner + file.name)
        written.append(target)
    for suffix, what in (("image_timestamps.txt", "timestamps"), ("image_exposure_timestamps_left.txt", "exposure")):
        target = out / f"{name}_{suffix}"
        with atomic_path(target) as tmp:
            tmp.write_bytes(sequence.require(what).read_bytes())
        written.append(target)
    return written


class MirrorHandler(BaseHTTPRequestHandler):
    """GET and HEAD of the files under the server's `root`, with single byte ranges; counts the body bytes it
    sends per path (`server.served`)."""

    server: MirrorServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # quiet: the download's own bar is the output
        pass

    def do_HEAD(self) -> None:
        self._respond(body=False)

    def do_GET(self) -> None:
        self._respond(body=True)

    def file_for(self) -> Path | None:
        """The file under root that the request names; None outside root or missing."""
        relative = unquote(urlsplit(self.path).path).lstrip("/")
        path = (self.server.root / relative).resolve()
        return path if path.is_relative_to(self.server.root) and path.is_file() else None

    def _respond(self, body: bool) -> None:
        path = self.file_for()
        if path is None:
            self.send_error(404)
            return
        stat = path.stat()
        size = stat.st_size
        modified = email.utils.formatdate(stat.st_mtime, usegmt=True)
        etag = f'"{stat.st_mtime_ns:x}-{size:x}"'
        start, end, status = 0, size, 200
        wanted = RANGE.fullmatch(self.headers.get("Range", "").strip())
        if_range = self.headers.get("If-Range")
        if wanted and self.ranges and (if_range is None or if_range in (etag, modified)):
            start = int(wanted[1])
            end = min(int(wanted[2]) + 1, size) if wanted[2] else size
            if start >= size or start >= end:
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{size}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            status = 206
        self.send_response(status)
        self.send_header("Content-Length", str(end - start))
        self.send_header("Last-Modified", modified)
        self.send_header("ETag", etag)
        if self.ranges:
            self.send_header("Accept-Ranges", "bytes")
        if status == 206:
            self.send_header("Content-Range", f"bytes {start}-{end - 1}/{size}")
        self.end_headers()
        if body:
            with path.open("rb") as file:
                file.seek(start)
                self.send_body(file, end - start, path)

    ranges = True  # whether Range requests are honoured (a test's server that ignores them sets False)

    def send_body(self, file: BinaryIO, length: int, path: Path) -> None:
        """Stream `length` bytes of `file` (a test's server may cut it short)."""
        while length > 0:
            block = file.read(min(CHUNK, length))
            if not block:
                break
            self.wfile.write(block)
            self.server.count(path, len(block))
            length -= len(block)


class MirrorServer(ThreadingHTTPServer):
    """`MirrorHandler` over `root` on host:port (port 0: a free one, `url` says which)."""

    daemon_threads = True

    def __init__(
        self, root: str | Path, host: str = "127.0.0.1", port: int = 0, handler: type[MirrorHandler] = MirrorHandler
    ) -> None:
        self.root = Path(root).resolve()
        if not self.root.is_dir():
            problem = "is a file, not a mirror folder" if self.root.exists() else "the mirror folder does not exist"
            raise DsecmodError(problem, root, "give the folder that holds train/ and test/")
        self.served: Counter[str] = Counter()
        self._lock = threading.Lock()
        super().__init__((host, port), handler)

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A client that went away mid-file (a cut or stopped download) is routine; anything else is printed."""
        import sys

        if not isinstance(sys.exc_info()[1], ConnectionError):
            super().handle_error(request, client_address)

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host!s}:{port}"

    def count(self, path: Path, n: int) -> None:
        with self._lock:
            self.served[str(path.relative_to(self.root))] += n


@contextmanager
def serving(root: str | Path, handler: type[MirrorHandler] = MirrorHandler) -> Iterator[MirrorServer]:
    """A mirror server on a free local port, in a thread, for the block."""
    server = MirrorServer(root, handler=handler)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        server.server_close()
        thread.join()
