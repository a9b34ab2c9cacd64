"""File I/O shared by every reader and writer.

Input: a missing or unreadable file is one `DsecmodError` naming it and the fix. Output is atomic: write `name.tmp`,
then rename over `name`, so a killed run never leaves a file that looks done. Output folders are created through
`output_folder` (a file in the way or a read-only folder is one clear error), long writes hold `output_lock` (two
runs into one output cannot interleave) and mark their `crash_point`s (where the fault tests kill them).
"""

from __future__ import annotations

import errno
import fcntl
import os
import signal
from collections import Counter
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from dsecmod.errors import DsecmodError

CRASH_ENV = "DSECMOD_CRASH_AT"
LOCK_FILE = ".dsecmod.lock"
WRITE_FIX = "check that the folder exists, is writable and has free space"
OUTPUT_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG}
_crash_hits: Counter[str] = Counter()


def tmp_path(path: Path) -> Path:
    """The `name.tmp` beside `path` that an atomic write fills before it is renamed over `path`."""
    return path.with_name(path.name + ".tmp")


def crash_point(name: str) -> None:
    """A named point of a long write. When the environment variable DSECMOD_CRASH_AT is `name` (or `name@N`: its
    N-th pass in this process) the process kills itself with SIGKILL, as `kill -9` or a power cut would, so a test
    can prove that a rerun finishes the output byte-identically. Free otherwise."""
    wanted = os.environ.get(CRASH_ENV)
    if not wanted or wanted.partition("@")[0] != name:
        return
    _crash_hits[name] += 1
    count = wanted.partition("@")[2]
    if _crash_hits[name] == (int(count) if count else 1):
        os.kill(os.getpid(), signal.SIGKILL)


def _is_output_error(exc: OSError, *paths: Path) -> bool:
    """Whether `exc` is about writing one of `paths` (their names, or a full disk / read-only folder), not about
    an input read inside the same block."""
    names = {str(p) for p in paths}
    return exc.filename is not None and str(exc.filename) in names or exc.errno in OUTPUT_ERRNOS


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it is renamed to `path`, on error removed. An OSError about
    the output (its folder missing or read-only, the disk full) names `path`; any other error raised in the block
    (an input that cannot be read) passes through unchanged, so the right file is blamed."""
    path = Path(path)
    tmp = tmp_path(path)
    try:
        tmp.open("wb").close()  # the folder exists and is writable, before any work is done
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        _discard(tmp)
        if _is_output_error(exc, path, tmp):
            raise DsecmodError(f"cannot write file ({exc.strerror or exc})", path, WRITE_FIX) from None
        raise
    except BaseException:
        _discard(tmp)
        raise


def _discard(tmp: Path) -> None:
    """Remove a temporary file if there is one; where none could be made (a read-only folder), there is nothing to
    remove and the error that brought us here is the one to report."""
    with suppress(OSError):
        tmp.unlink(missing_ok=True)


def output_folder(path: str | Path, what: str = "output folder") -> Path:
    """Create the folder `path` (and its parents) for writing: a file in its place or in its parents, or a folder
    that cannot be written, is one `DsecmodError` naming it."""
    path = Path(path)
    for part in (path, *path.parents):
        if part.exists() and not part.is_dir():
            raise DsecmodError(
                f"the {what} is in the way of a file", part, "choose another output path, or move the file away"
            )
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DsecmodError(f"cannot create the {what} ({exc.strerror or exc})", path, WRITE_FIX) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise DsecmodError(f"the {what} is not writable", path, "choose a writable output path or fix its permissions")
    return path


def refuse_overlap(output: Path, inputs: Iterable[Path], what: str = "output") -> None:
    """An output that is, holds or lies inside one of the `inputs` would replace them: a `DsecmodError` instead."""
    out = Path(output).resolve()
    for source in inputs:
        src = Path(source).resolve()
        if out == src or src.is_relative_to(out) or out.is_relative_to(src):
            raise DsecmodError(
                f"the {what} {output} would overlap the input {source}",
                output,
                "write the output to a folder outside the input's",
            )


@contextmanager
def output_lock(folder: str | Path) -> Iterator[None]:
    """Hold `folder/.dsecmod.lock` for the block, so that two runs into one output cannot interleave: a second run
    fails at once naming the holder's pid. The kernel releases the lock when its process dies (kill -9 included),
    so a stale lock never blocks a rerun. The file stays (removing it would let a run that opened it before the
    removal lock a file nobody else sees), empty between runs: the pid is written while the lock is held and cleared
    when the block ends, so two identical runs leave identical bytes."""
    folder = output_folder(folder)
    lock = folder / LOCK_FILE
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise DsecmodError(f"cannot create the lock file ({exc.strerror or exc})", lock, WRITE_FIX) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise DsecmodError(
                f"another dsecmod run (pid {holder}) is writing into this folder",
                folder,
                "wait until it finishes (or stop it), then run again",
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(fd, 0)  # still held: no other run can be writing its pid
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` atomically (a `.tmp` file renamed over it), so a killed run leaves the old file or the new
    one."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def output_file(path: str | Path, what: str) -> Path:
    """An output file's path, checked before any work is done: not an existing folder, and its folder created
    through `output_folder` (a file in the way, or a folder that cannot be written, is one `DsecmodError`)."""
    out = Path(path)
    if out.is_dir():
        raise DsecmodError(f"the {what} is an existing folder", out, "name a file to write, e.g. one inside it")
    output_folder(out.parent, f"folder of the {what}")
    return out


def replaceable_report(path: str | Path, kind: str) -> Path:
    """`path` for a JSON report of `kind` (e.g. 'dsecmod eval'): a file already there is replaced only when it is a
    report of that kind (its `report` key, which `write_json_report` writes), never a file dsecmod did not write."""
    import json

    path = output_file(path, "report")
    if path.exists():
        try:
            found = json.loads(path.read_bytes()).get("report")
        except (OSError, ValueError, AttributeError):
            found = None
        if found != kind:
            raise DsecmodError(
                f"a file that is not a report of {kind} is in the way, and is not replaced",
                path,
                "give another path for the report, or move that file away",
            )
    return path


def write_json_report(path: str | Path, kind: str, document: dict[str, Any]) -> None:
    """`document` as the JSON report `path` (atomic), marked with its kind so a rerun may replace it."""
    import json

    write_bytes_atomic(
        replaceable_report(path, kind), (json.dumps({"report": kind, **document}, indent=2) + "\n").encode()
    )


def read_input_bytes(path: str | Path, fix: str) -> bytes:
    """The bytes of an input file; missing or unreadable -> `DsecmodError` with `fix`."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise DsecmodError("file not found", path, fix) from None
    except OSError as exc:
        raise DsecmodError(f"cannot read file ({exc.strerror or exc})", path, fix) from None


def read_yaml_mapping(path: str | Path, what: str, fix: str) -> dict[str, Any]:
    """The YAML mapping in the user's file `path` (an empty file is an empty mapping). Every config, split, threshold
    and metadata file is read here, so a missing or unreadable file, invalid YAML or a YAML that is not a mapping is
    one `DsecmodError` wording naming the file, `what` it is and `fix`; each caller then checks its own keys."""
    import yaml

    data = read_input_bytes(path, fix)
    try:
        value = yaml.safe_load(data)
    except yaml.YAMLError as exc:
        raise DsecmodError(f"{what} is not valid YAML ({str(exc).splitlines()[0]})", path, fix) from None
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise DsecmodError(f"{what} must be a mapping of keys to values, not a {type(value).__name__}", path, fix)
    return value


def load_annotation(kind: str, name: str, what: str) -> dict[str, Any]:
    """annotations/<kind>/<name>.yaml (installed as the `dsecmod.annotations` package); an unknown name is a
    `DsecmodError` naming `what` it is and listing the known ones."""
    from importlib import resources

    import yaml

    folder = resources.files("dsecmod.annotations") / kind
    path = folder / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml"))
        raise DsecmodError(f"unknown {what} '{name}'", fix=f"use one of: {', '.join(known)}")
    return dict(yaml.safe_load(path.read_text()))
