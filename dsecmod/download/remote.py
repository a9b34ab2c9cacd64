"""HTTP for `dsecmod download`, on requests (streaming, timeouts) and urllib3's Retry (backoff on 429/5xx and on
connections that fail before a response, Retry-After honoured): what a file is (HEAD: size, Last-Modified,
ETag, Range support), its bytes streamed into a `.part` file that a later request continues from its last byte
(`Range` with `If-Range`, so a file changed on the server is never spliced onto an old prefix), and ranged reads
of a zip's central directory (its unpacked size, before anything is fetched). Every failure is a DsecmodError
naming the URL and the fix."""

from __future__ import annotations

import hashlib
import io
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import requests
from requests.adapters import HTTPAdapter
from urllib3.util.retry import Retry

from dsecmod import __version__
from dsecmod.errors import DsecmodError
from dsecmod.files import WRITE_FIX, crash_point, write_bytes_atomic
from dsecmod.protocol import file_digest

TIMEOUT_S = (15.0, 60.0)  # connect, read (between bytes)
RETRIES = 5  # per request (urllib3), and per file for connections cut mid-body (ours, from the last byte)
BACKOFF_S = 1.0  # the first wait; doubled each try, at most MAX_BACKOFF_S
MAX_BACKOFF_S = 30.0
CHUNK = 1 << 16  # a read cut short by a dropped connection loses its bytes (urllib3): at most this much
RESUME_FIX = "rerun the same command: finished files are kept and partial ones continue from their last byte"
NETWORK_FIX = "check the network connection (or proxy), or give a reachable mirror with --base-url / $DSECMOD_DSEC_URL"


@dataclass(frozen=True)
class RemoteFile:
    """A file on the server as HEAD describes it."""

    url: str
    size: int
    last_modified: str | None
    etag: str | None
    ranges: bool  # the server says Accept-Ranges: bytes

    @property
    def validator(self) -> str | None:
        """The If-Range value: the strong ETag where there is one, else Last-Modified."""
        return self.etag if self.etag and not self.etag.startswith("W/") else self.last_modified


def make_session(workers: int) -> requests.Session:
    """A session with a connection per worker and urllib3's retries with exponential backoff."""
    retry = Retry(
        total=RETRIES,
        connect=RETRIES,
        read=RETRIES,
        status=RETRIES,
        backoff_factor=BACKOFF_S,
        backoff_max=MAX_BACKOFF_S,
        status_forcelist=(429, 500, 502, 503, 504),
        allowed_methods=frozenset({"HEAD", "GET"}),
        raise_on_status=False,
        respect_retry_after_header=True,
    )
    session = requests.Session()
    adapter = HTTPAdapter(max_retries=retry, pool_connections=max(workers, 1), pool_maxsize=max(workers, 1) * 2)
    session.mount("http://", adapter)
    session.mount("https://", adapter)
    session.headers["User-Agent"] = f"dsecmod/{__version__}"
    return session


def head(session: requests.Session, url: str) -> RemoteFile:
    """HEAD `url` (redirects followed): its size and validators; a missing Content-Length is an error."""
    response = _request(session, "HEAD", url)
    _check_status(response, url)
    length = response.headers.get("Content-Length")
    if length is None or not length.isdigit():
        raise DsecmodError(
            "the server gave no Content-Length for it, so its download could not be checked",
            None,
            f"use a server that sends sizes ({url})",
        )
    return RemoteFile(
        url=url,
        size=int(length),
        last_modified=response.headers.get("Last-Modified"),
        etag=response.headers.get("ETag"),
        ranges="bytes" in response.headers.get("Accept-Ranges", "").lower(),
    )


def _request(session: requests.Session, method: str, url: str, **kwargs: Any) -> requests.Response:
    try:
        return session.request(method, url, timeout=TIMEOUT_S, allow_redirects=True, **kwargs)
    except requests.exceptions.RetryError as exc:
        raise DsecmodError(
            f"the server kept failing for {url} after {RETRIES} tries ({_reason(exc)})",
            None,
            f"try again later; {RESUME_FIX}",
        ) from None
    except (requests.ConnectionError, requests.Timeout) as exc:
        raise DsecmodError(f"cannot reach {urlsplit(url).netloc} ({_reason(exc)})", None, NETWORK_FIX) from None


def _reason(exc: BaseException) -> str:
    """The innermost cause of a requests error, in one line."""
    while exc.__context__ is not None and exc.args and not isinstance(exc.args[0], str):
        exc = exc.__context__
    text = str(exc.args[0] if exc.args else exc)
    return text.split(": ", 1)[-1][:160] if len(text) > 160 else text


def _check_status(response: requests.Response, url: str) -> None:
    status = response.status_code
    if status < 400:
        return
    if status == 404:
        raise DsecmodError(
            f"HTTP 404 Not Found: the server has no {url}",
            None,
            "check the sequence name and --base-url: a mirror is laid out "
            "<base>/{train|test}/<seq>/<seq>_<file>, as the official server",
        )
    if status in (401, 403):
        raise DsecmodError(
            f"HTTP {status} {response.reason}: the server refuses {url}",
            None,
            "check --base-url and your access to that server or mirror",
        )
    if status >= 500 or status == 429:
        raise DsecmodError(
            f"HTTP {status} {response.reason} for {url}, still after {RETRIES} tries",
            None,
            f"the server is failing: try again later; {RESUME_FIX}",
        )
    raise DsecmodError(f"HTTP {status} {response.reason} for {url}", None, "check --base-url")


# --- a file's bytes, resumed ------------------------------------------------------------------------------------


def part_path(target: Path) -> Path:
    """The `.part` file beside `target` that its transfer streams into until the file is complete."""
    return target.with_name(target.name + ".part")


def _state_path(part: Path) -> Path:
    """Beside a .part file: the RemoteFile it was started from (its validator makes a later resume safe)."""
    return part.with_name(part.name + ".json")


def fetch(
    session: requests.Session,
    remote: RemoteFile,
    target: Path,
    progress: Callable[[int], None],
    allow_restart: bool = False,
) -> str:
    """Stream `remote` into `target` (through `target.part`, renamed when whole) and return its sha256. A part left
    by an earlier run or a cut connection continues from its last byte; its bytes are never fetched twice unless
    the server's file changed (then it restarts, as it must) or the server ignores Range requests and
    `allow_restart` consents. `progress(n)` gets each new chunk's byte count (negative when bytes are dropped; the
    `resume_point` bytes already there are not counted)."""
    part = part_path(target)
    have = resume_point(target, remote)
    if not have:
        part.unlink(missing_ok=True)
        write_bytes_atomic(_state_path(part), json.dumps(asdict(remote)).encode())
    digest = file_digest(part) if have else hashlib.sha256()
    stalled = 0  # tries in a row that brought no byte
    while have < remote.size or not part.exists():
        headers = (
            {"Range": f"bytes={have}-", **({"If-Range": remote.validator} if remote.validator else {})} if have else {}
        )
        before, reason = have, "the server ended the file early"
        try:
            with _request(session, "GET", remote.url, headers=headers, stream=True) as response:
                _check_status(response, remote.url)
                if have and response.status_code != 206:
                    have = _restart(part, remote, have, allow_restart, progress)
                    digest, before = hashlib.sha256(), 0
                elif have:
                    _check_range(response, remote, have)
                with part.open("ab") as file:
                    for chunk in response.iter_content(CHUNK):
                        file.write(chunk)
                        digest.update(chunk)
                        have += len(chunk)
                        progress(len(chunk))
                        crash_point("download.fetch")
                        if have > remote.size:
                            raise DsecmodError(
                                f"the server sent more than the {remote.size} bytes it announced for {remote.url}",
                                part,
                                "rerun; if it happens again, the server's file changed while it was being fetched",
                            )
        except (requests.exceptions.ChunkedEncodingError, requests.ConnectionError, requests.Timeout) as exc:
            reason = _reason(exc)  # a cut connection: the next try continues from the last byte
        except OSError as exc:
            raise DsecmodError(
                f"cannot write the download ({exc.strerror or exc})", part, f"{WRITE_FIX}; then {RESUME_FIX}"
            ) from None
        if have >= remote.size and part.exists():
            break
        stalled = 0 if have > before else stalled + 1
        if stalled > RETRIES:
            raise DsecmodError(
                f"the download of {remote.url} stopped at {have} of {remote.size} bytes, {RETRIES + 1}"
                f" tries in a row ({reason})",
                part,
                f"{RESUME_FIX}; {NETWORK_FIX}",
            )
        time.sleep(min(BACKOFF_S * 2 ** max(stalled - 1, 0), MAX_BACKOFF_S) if stalled else 0.0)
    part.replace(target)
    _state_path(part).unlink(missing_ok=True)
    return digest.hexdigest()


def resume_point(target: Path, remote: RemoteFile) -> int:
    """Bytes of `target`'s part that a fetch continues from: 0 without one, or when the server's file changed since
    the part began (its size or validator differ: the part's bytes are then of another file)."""
    part = part_path(target)
    have = part.stat().st_size if part.is_file() else 0
    try:
        started = RemoteFile(**json.loads(_state_path(part).read_text())) if have else None
    except (OSError, ValueError, TypeError):
        started = None
    unchanged = started is not None and (started.size, started.validator) == (remote.size, remote.validator)
    return have if unchanged and have <= remote.size else 0


def _restart(part: Path, remote: RemoteFile, have: int, allow_restart: bool, progress: Callable[[int], None]) -> int:
    """The server answered a ranged request with the whole file: it ignores Range (or the file changed since
    `validator`). Start over only with consent."""
    if not allow_restart:
        raise DsecmodError(
            f"the server does not resume downloads (it ignored a Range request for {remote.url}): "
            f"the {have / 1e6:.1f} MB already fetched of {remote.size / 1e6:.1f} MB would be fetched "
            "again",
            part,
            "rerun with --allow-restart to fetch it again from the start, or use a mirror that supports Range requests",
        )
    part.unlink(missing_ok=True)
    progress(-have)
    return 0


def _check_range(response: requests.Response, remote: RemoteFile, have: int) -> None:
    """A 206 must continue at `have` and belong to a file of the announced size."""
    content_range = response.headers.get("Content-Range", "")
    unit, _, spec = content_range.partition(" ")
    span, _, total = spec.partition("/")
    if unit != "bytes" or span.partition("-")[0] != str(have) or total not in (str(remote.size), "*"):
        raise DsecmodError(
            f"the server answered a request for bytes {have}- of {remote.url} with '{content_range}'",
            None,
            "rerun; if it happens again, the mirror is inconsistent",
        )


# --- ranged reads -------------------------------------------------------------------------------------------------


class RangeReader(io.RawIOBase):
    """A remote file as a seekable binary file, each read one Range request: `zipfile` reads a zip's central
    directory through it (three requests of a few kB) without fetching the zip."""

    def __init__(self, session: requests.Session, remote: RemoteFile) -> None:
        super().__init__()
        self.session, self.remote, self.position = session, remote, 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self.position

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self.position, io.SEEK_END: self.remote.size}[whence]
        self.position = max(0, base + offset)
        return self.position

    def readinto(self, buffer: Any) -> int:
        view = memoryview(buffer).cast("B")
        end = min(self.position + len(view), self.remote.size)
        if end <= self.position:
            return 0
        response = _request(self.session, "GET", self.remote.url, headers={"Range": f"bytes={self.position}-{end - 1}"})
        _check_status(response, self.remote.url)
        if response.status_code != 206:
            raise RangeUnsupported(self.remote.url)
        data = response.content[: end - self.position]
        view[: len(data)] = data
        self.position += len(data)
        return len(data)


class RangeUnsupported(Exception):
    """The server answered a Range request with the whole file."""
