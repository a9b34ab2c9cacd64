"""Where the work of `convert` and `export` runs: inline, on a local process pool, or as Ray tasks on a cluster.

`run_tasks(fn, tasks, executor, workers)` calls `fn(*task)` for every task and yields `(task, result)` as they
finish. Every task writes its outputs atomically (temp + rename) and returns something small (counts, hashes),
never big arrays, so a task that is retried after a failure cannot leave a half-written file, and results cross
process and machine boundaries cheaply.

- `local` (default): `workers` <= 1 runs inline; more run on a fork process pool (workers start in milliseconds
  with numba and OpenCV loaded).
- `ray`: every task is a Ray task with retries on whatever cluster `ray.init` reaches (`RAY_ADDRESS`, or a local
  instance when none is set, or the one this process already started). Outputs must be on a filesystem every
  node sees (docs/export.md).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from tqdm import tqdm

from dsecmod.errors import DsecmodError

if TYPE_CHECKING:
    from concurrent.futures import Future

EXECUTORS = ("local", "ray")
RAY_RETRIES = 3

# a thread holding a lock at fork time could deadlock a forked worker: no tqdm monitor thread, before any bar exists
# (every module that draws bars imports this one first)
tqdm.monitor_interval = 0

T = TypeVar("T", bound=tuple[Any, ...])
R = TypeVar("R")


def run_tasks(
    fn: Callable[..., R], tasks: Iterable[T], executor: str = "local", workers: int = 1
) -> Iterator[tuple[T, R]]:
    """`fn(*task)` for every task, yielded as `(task, result)` in the order they finish (inline: in order).
    At most 2 x `workers` tasks are in flight (`ray` with `workers` < 1: twice the cluster's CPUs)."""
    if executor not in EXECUTORS:
        raise DsecmodError(f"unknown executor '{executor}'", fix=f"use one of {', '.join(EXECUTORS)}")
    tasks = list(tasks)
    if executor == "ray":
        yield from _run_ray(fn, tasks, workers)
    elif workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            yield task, fn(*task)
    else:
        yield from _run_pool(fn, tasks, workers)


def _run_pool(fn: Callable[..., R], tasks: list[T], workers: int) -> Iterator[tuple[T, R]]:
    # fork: no HDF5 file may be open in this process while the pool starts (callers open none across run_tasks),
    # and no OpenCV thread pool may be alive: a forked copy of one deadlocks the child at its first OpenCV call
    # that touches it (seen when synth ran in the same process before convert). One OpenCV thread here stops it.
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from multiprocessing import get_context

    import cv2

    cv2.setNumThreads(1)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork")) as pool:
        futures: dict[Future[R], T] = {}
        queue = list(reversed(tasks))
        while queue or futures:
            while queue and len(futures) < 2 * workers:
                task = queue.pop()
                futures[pool.submit(fn, *task)] = task
            done, _ = wait(futures, return_when=FIRST_COMPLETED)
            for future in done:
                yield futures.pop(future), future.result()


@dataclass(frozen=True)
class _UserError:
    """A `DsecmodError` raised inside a Ray task, returned as a value: bad input is not retried."""

    error: DsecmodError


def _user_errors_as_values(fn: Callable[..., R], *args: Any) -> R | _UserError:
    try:
        return fn(*args)
    except DsecmodError as exc:
        return _UserError(exc)


def _run_ray(fn: Callable[..., R], tasks: list[T], workers: int) -> Iterator[tuple[T, R]]:
    try:
        import ray
    except ImportError:
        raise DsecmodError(
            "--executor ray needs the ray package", fix="pip install 'ray>=2.9' (or use --executor local)"
        ) from None
    if not ray.is_initialized():
        ray.init()  # RAY_ADDRESS (or `ray start`'s cluster) if there is one, else a local instance
    limit = 2 * workers if workers >= 1 else max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    remote = ray.remote(max_retries=RAY_RETRIES, retry_exceptions=True)(_user_errors_as_values)
    pending: dict[Any, T] = {}
    queue = list(reversed(tasks))
    while queue or pending:
        while queue and len(pending) < limit:
            task = queue.pop()
            pending[remote.remote(fn, *task)] = task
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            result = ray.get(ref)
            if isinstance(result, _UserError):
                raise result.error
            yield pending.pop(ref), result
