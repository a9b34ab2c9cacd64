"""`dsecmod download`: the five files DSEC-MOD needs of each sequence, fetched in parallel into `OUT/<seq>/`,
resumed, checked and unpacked into DSEC's layout.

Per sequence folder: `download/` holds the transfers (`<file>.part` while incomplete, with the server state it
began from), `download.json` what is done (`manifest`). Planning asks the server (HEAD) only for files not yet
done, and reads each zip's central directory (a few kB, Range requests) for its unpacked size, so that the disk is
checked before any byte is fetched. A zip is unpacked as soon as it is whole (`unpack`), and removed unless
`keep_zips`."""

from __future__ import annotations

import shutil
import threading
import time
import zipfile
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import requests
from tqdm import tqdm

from dsecmod.download.catalog import FILES, SequenceFile, SequenceRequest
from dsecmod.download.remote import RangeReader, RangeUnsupported, RemoteFile, fetch, head, make_session, resume_point
from dsecmod.download.unpack import unpack, unpacked_size
from dsecmod.dsec.download_record import COMPLETE, MANIFEST, PLACING, FetchedFile, SequenceManifest, load_manifest
from dsecmod.errors import DsecmodError
from dsecmod.files import output_folder, output_lock
from dsecmod.protocol import file_sha256

TRANSFERS = "download"  # the folder of a sequence's transfers
SPACE_MARGIN = 1.02  # free space asked for beyond the estimate (file system overhead)


@dataclass(frozen=True)
class DownloadOptions:
    """How `download` fetches: the server folder holding train/ and test/, parallel transfers, whether zips are kept
    after unpacking, and consent to restart a transfer the server cannot resume."""

    base_url: str
    workers: int = 4
    keep_zips: bool = False
    allow_restart: bool = False  # consent to fetch a partial file again where the server cannot resume it


@dataclass(frozen=True)
class Job:
    """One file of one sequence: done already (from the manifest), or its remote state and what is on disk."""

    request: SequenceRequest
    file: SequenceFile
    folder: Path  # the sequence folder
    done: FetchedFile | None
    remote: RemoteFile | None = None
    have: int = 0  # bytes of its part already on disk
    unpacked: int | None = None  # bytes its members take unpacked (None: not known, estimated as the zip's size)

    @property
    def name(self) -> str:
        return f"{self.request.name}_{self.file.suffix}"

    @property
    def size(self) -> int:
        return self.done.size if self.done else self.remote.size if self.remote else 0

    @property
    def target(self) -> Path:
        return self.folder / TRANSFERS / self.name


@dataclass
class SequenceResult:
    """One sequence's download: files complete, bytes fetched in this run, its total size in bytes, the seconds, and the
    files that failed."""

    files: int = 0
    fetched: int = 0  # bytes transferred in this run
    size: int = 0
    seconds: float = 0.0
    failed: list[str] = field(default_factory=list)


def plan(
    requests_: list[SequenceRequest],
    out: Path,
    options: DownloadOptions,
    session: requests.Session,
    read_sizes: bool = True,
) -> list[Job]:
    """Every file of every sequence, each with its state: done ones from the manifests, the others from the
    server (HEAD in parallel; with `read_sizes` also each zip's central directory)."""
    jobs = []
    for request in requests_:
        folder = out / request.name
        manifest = _own_folder(folder)
        for file in FILES:
            entry = manifest.files.get(f"{request.name}_{file.suffix}") if manifest else None
            done = (
                entry
                if entry and entry.state == COMPLETE and all((folder / o).exists() for o in entry.outputs)
                else None
            )
            jobs.append(Job(request, file, folder, done))
    pending = [j for j in jobs if j.done is None]
    with ThreadPoolExecutor(max(1, options.workers)) as pool:
        described = dict(zip(map(id, pending), pool.map(lambda j: _describe(j, options, session, read_sizes), pending)))
    return [described.get(id(j), j) for j in jobs]


def _own_folder(folder: Path) -> SequenceManifest | None:
    """The folder's manifest; a folder that holds files but no manifest is not the download's to write into."""
    manifest = load_manifest(folder)
    if manifest is None and folder.is_dir() and any(p.name != ".dsecmod.lock" for p in folder.iterdir()):
        raise DsecmodError(
            "the folder holds files that dsecmod download did not write (no download.json)",
            folder,
            "choose another --out, or move the folder away (to use a sequence you already have, "
            "give it to dsecmod info / convert directly)",
        )
    return manifest


def _describe(job: Job, options: DownloadOptions, session: requests.Session, read_sizes: bool) -> Job:
    remote = head(session, job.request.url(options.base_url, job.file))
    unpacked = None
    if job.file.zip and read_sizes and remote.ranges:
        try:
            with zipfile.ZipFile(RangeReader(session, remote)) as archive:
                unpacked = unpacked_size(archive)
        except (RangeUnsupported, zipfile.BadZipFile, ValueError, OSError):
            unpacked = None  # found when it is fetched; the estimate stands meanwhile
    return replace(job, remote=remote, have=resume_point(job.target, remote), unpacked=unpacked)


def space_needed(jobs: list[Job]) -> tuple[int, bool]:
    """(bytes the pending files need: what is left to fetch plus the zips' unpacked members, whether every size
    is exact); an unknown unpacked size counts as the zip's (DSEC's members are compressed already)."""
    pending = [j for j in jobs if j.done is None]
    unpacked = sum(j.unpacked if j.unpacked is not None else j.size for j in pending if j.file.zip)
    exact = all(j.unpacked is not None for j in pending if j.file.zip)
    return sum(j.size - j.have for j in pending) + unpacked, exact


def check_space(out: Path, jobs: list[Job]) -> None:
    """Refuse a download the disk cannot hold: a DsecmodError when the pending files and their unpacked members, with a
    2% margin, need more than the free space of `out`."""
    need, _ = space_needed(jobs)
    free = shutil.disk_usage(out).free
    if need * SPACE_MARGIN > free:
        raise DsecmodError(
            f"the download needs {human(need)} free (the zips and their unpacked files), {human(free)} are free",
            out,
            "free space, choose another --out, or fetch fewer sequences at a time (it resumes)",
        )


def human(size: float) -> str:
    """`size` bytes for a person, in decimal units: B, kB, MB or GB, e.g. '1.23 GB'."""
    for unit in ("B", "kB", "MB", "GB"):
        if abs(size) < 1000 or unit == "GB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.2f} {unit}"
        size /= 1000
    return f"{size:.2f} GB"


def listing(jobs: list[Job], out: Path) -> str:
    """The dry run's table: every file with its size and state, and the totals."""
    width = max(len(j.request.part) + 1 + len(j.request.name) for j in jobs)
    lines = [f"{'server folder':{width}}  {'file':36} {'size':>10}  state"]
    for j in jobs:
        state = "done" if j.done else f"partial, {human(j.have)} here" if j.have else "to fetch"
        lines.append(
            f"{j.request.part + '/' + j.request.name:{width}}  {j.file.suffix:36} {human(j.size):>10}  {state}"
        )
    need, exact = space_needed(jobs)
    pending = [j for j in jobs if j.done is None]
    lines.append(
        f"total: {len(jobs)} files of {len({j.request.name for j in jobs})} sequences, "
        f"{human(sum(j.size for j in jobs))}; to fetch: {human(sum(j.size - j.have for j in pending))} in "
        f"{len(pending)} files; needs {'' if exact else '~'}{human(need)} free at {out}, "
        f"{human(shutil.disk_usage(out).free)} free"
    )
    return "\n".join(lines)


def download(
    requests_: list[SequenceRequest], out: str | Path, options: DownloadOptions, progress: bool = True
) -> tuple[dict[str, SequenceResult], list[DsecmodError]]:
    """Fetch, check and unpack every sequence into `out/<seq>/`: per sequence what happened, and the failures (a
    file that fails does not stop the others)."""
    out = output_folder(out)
    session = make_session(options.workers)
    with output_lock(out):
        jobs = plan(requests_, out, options, session)
        check_space(out, jobs)
        results = {r.name: SequenceResult() for r in requests_}
        for job in jobs:
            results[job.request.name].size += job.size
            results[job.request.name].files += job.done is not None
        pending = [j for j in jobs if j.done is None]
        manifests = {
            r.name: load_manifest(out / r.name)
            or SequenceManifest(r.name, r.part, options.base_url, tuple(f"{r.name}_{f.suffix}" for f in FILES))
            for r in requests_
        }
        for name, manifest in manifests.items():  # first: a folder the download writes into is marked its own
            if not (out / name / MANIFEST).is_file():
                manifest.save(output_folder(out / name, "sequence folder"))
        lock, stop = threading.Lock(), threading.Event()
        failures: list[DsecmodError] = []
        total = sum(j.size for j in pending)
        with (
            tqdm(
                total=total,
                initial=sum(j.have for j in pending),
                unit="B",
                unit_scale=True,
                unit_divisor=1000,
                desc="download",
                disable=not progress,
                dynamic_ncols=True,
            ) as bar,
            ThreadPoolExecutor(max(1, options.workers)) as pool,
            _stopping(stop, pool),
        ):

            def counted(job: Job) -> Callable[[int], None]:
                def count(n: int) -> None:
                    if stop.is_set():
                        raise KeyboardInterrupt
                    with lock:
                        bar.update(n)
                        results[job.request.name].fetched += n

                return count

            futures = {
                pool.submit(_run_job, job, manifests[job.request.name], options, session, counted(job), lock): job
                for job in pending
            }
            for future in as_completed(futures):
                job = futures[future]
                result = results[job.request.name]
                try:
                    result.seconds = max(result.seconds, future.result())
                    result.files += 1
                except DsecmodError as exc:
                    result.failed.append(job.file.suffix)
                    failures.append(exc)
        for request in requests_:
            _tidy(out / request.name)
    return results, failures


@contextmanager
def _stopping(stop: threading.Event, pool: ThreadPoolExecutor) -> Iterator[None]:
    """On Ctrl-C: running transfers stop at their next chunk (their parts stay to resume), queued ones never start."""
    try:
        yield
    except BaseException:
        stop.set()
        pool.shutdown(wait=True, cancel_futures=True)
        raise


def _run_job(
    job: Job,
    manifest: SequenceManifest,
    options: DownloadOptions,
    session: requests.Session,
    progress: Callable[[int], None],
    lock: threading.Lock,
) -> float:
    """Fetch one file, check and place it, record it; its seconds."""
    assert job.remote is not None  # planned
    started = time.perf_counter()
    output_folder(job.target.parent, "download folder")
    if not job.target.is_file():  # a zip kept from a run killed while it was unpacked is whole already
        sha256 = fetch(session, job.remote, job.target, progress, options.allow_restart)
    else:
        sha256 = file_sha256(job.target)
        progress(job.remote.size - job.have)
    if job.target.stat().st_size != job.remote.size:
        size = job.target.stat().st_size
        job.target.unlink()
        raise DsecmodError(
            f"the download has {size} bytes, the server announced {job.remote.size}",
            job.target,
            "rerun to fetch it again",
        )
    entry = FetchedFile(
        url=job.remote.url,
        size=job.remote.size,
        sha256=sha256,
        last_modified=job.remote.last_modified,
        state=PLACING,
        outputs=(),
    )

    def record(state: str, outputs: list[str]) -> None:
        with lock:
            manifest.files[job.name] = replace(entry, state=state, outputs=tuple(outputs))
            manifest.save(job.folder)

    if job.file.zip:
        outputs = unpack(job.target, job.folder, lambda placed: record(PLACING, placed))
        if not options.keep_zips:
            job.target.unlink()
    else:
        destination = job.folder / job.file.target
        destination.parent.mkdir(parents=True, exist_ok=True)
        job.target.replace(destination)
        outputs = [job.file.target]
    record(COMPLETE, outputs)
    return time.perf_counter() - started


def _tidy(folder: Path) -> None:
    """Remove the transfers folder once it holds nothing (nothing partial, no zip kept) and any staging left."""
    transfers = folder / TRANSFERS
    if not transfers.is_dir():
        return
    for entry in transfers.iterdir():
        if entry.is_dir() and entry.name.endswith(".unpack") and not (transfers / entry.name[:-7]).exists():  # ours
            shutil.rmtree(entry, ignore_errors=True)
    if not any(transfers.iterdir()):
        transfers.rmdir()
