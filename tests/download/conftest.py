"""A real local mirror (a synthetic sequence packed into the download server's layout), real HTTP servers over
it with injected faults, and the log of bytes served against the files' sizes that every fault case adds to."""

from __future__ import annotations

from pathlib import Path

import pytest

from dsecmod.download import remote
from dsecmod.download.mirror import MirrorHandler

SEQ = "synth_day"


@pytest.fixture(scope="session")
def mirror_bytes(mirror: Path) -> int:
    """The five files' bytes."""
    return sum(p.stat().st_size for p in (mirror / "train" / SEQ).iterdir())


@pytest.fixture(autouse=True)
def quick_backoff(monkeypatch: pytest.MonkeyPatch) -> None:
    """Retries wait milliseconds, not seconds."""
    monkeypatch.setattr(remote, "BACKOFF_S", 0.01)


def faulty(cut_at: float | None = None, cuts: int = 1, fail_first: int = 0, status: int = 503,
           ranges: bool = True) -> type[MirrorHandler]:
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


class ServedLog:
    """Rows of (case, bytes of the files, bytes the server sent), printed as one table at the end."""

    rows: list[tuple[str, int, int]] = []


@pytest.fixture(scope="session")
def served_log() -> type[ServedLog]:
    return ServedLog


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """The log of the fault cases that ran: bytes served against the files' bytes."""
    if not ServedLog.rows:
        return
    terminalreporter.write_line("")
    terminalreporter.write_line("download fault cases: bytes served against the files' bytes")
    terminalreporter.write_line(f"  {'case':60} {'files':>12} {'served':>12} {'ratio':>7}")
    for case, files, served in ServedLog.rows:
        terminalreporter.write_line(f"  {case:60} {files:12,d} {served:12,d} {served / files:7.3f}")
