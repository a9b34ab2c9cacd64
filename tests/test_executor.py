"""dsecmod.executor: inline, process pool and Ray give the same results; user errors cross processes intact; a Ray
task that crashes or raises is retried and its atomic output ends up whole. Convert and export on a local Ray
instance with two workers write the bytes the local executor writes."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from dsecmod.convert import ConvertConfig, convert
from dsecmod.converted import ConvertedSequence
from dsecmod.errors import DsecmodError
from dsecmod.executor import run_tasks
from dsecmod.export.renet_layout import export_renet
from dsecmod.export.shards import ShardOptions, export_shards
from dsecmod.files import write_bytes_atomic

ray = pytest.importorskip("ray")


def tree_digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def frame_count(folder: str) -> int:
    return ConvertedSequence.open(folder).n_frames


def test_local_inline_and_pool_agree(converted_root: Path) -> None:
    tasks = [(str(converted_root / name),) for name in ("synth_day", "synth_night")]
    inline = dict(run_tasks(frame_count, tasks))
    pooled = dict(run_tasks(frame_count, tasks, workers=2))
    assert inline == pooled and sorted(inline.values()) == sorted(ConvertedSequence.open(t[0]).n_frames for t in tasks)


def test_user_error_crosses_the_pool_whole(tmp_path: Path) -> None:
    tasks = [(str(tmp_path / "a"),), (str(tmp_path / "b"),)]
    with pytest.raises(DsecmodError) as info:
        list(run_tasks(ConvertedSequence.open, tasks, workers=2))
    assert info.value.path in {tmp_path / "a", tmp_path / "b"} and info.value.fix and str(info.value).count("..") == 0
    with pytest.raises(DsecmodError, match="unknown executor 'spark'"):
        list(run_tasks(frame_count, tasks, executor="spark"))


def flaky_write(out: str, marker: str, mode: str) -> int:
    """Fails on its first attempt (the worker process dies, or it raises) after leaving a half-written temp file;
    the retry writes `out` whole, atomically."""
    if not Path(marker).exists():
        Path(marker).write_text("tried")
        Path(out + ".tmp").write_bytes(b"half")
        if mode == "crash":
            os._exit(1)
        raise RuntimeError("transient failure")
    write_bytes_atomic(out, b"whole output")
    return 1


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import the tests
    yield
    ray.shutdown()


def test_ray_retries_failed_tasks(local_ray: None, tmp_path: Path) -> None:
    tasks = [(str(tmp_path / f"{mode}.bin"), str(tmp_path / f"{mode}.marker"), mode) for mode in ("crash", "raise")]
    results = dict(run_tasks(flaky_write, tasks, executor="ray", workers=2))
    assert sorted(results.values()) == [1, 1]
    for mode in ("crash", "raise"):
        assert (tmp_path / f"{mode}.bin").read_bytes() == b"whole output"
        assert not (tmp_path / f"{mode}.bin.tmp").exists()


def test_ray_user_error_is_not_retried(local_ray: None, tmp_path: Path) -> None:
    with pytest.raises(DsecmodError, match="not a converted sequence") as info:
        list(run_tasks(ConvertedSequence.open, [(str(tmp_path),)], executor="ray"))
    assert info.value.path == tmp_path


def test_convert_and_export_on_ray_match_local(
    local_ray: None, synth_night: Path, converted_root: Path, tmp_path: Path
) -> None:
    config = replace(ConvertConfig.load(None), segment_frames=3)  # two segments: two tasks
    for executor in ("local", "ray"):
        convert(
            [synth_night],
            tmp_path / f"convert_{executor}",
            config,
            frames=slice(0, 6),
            progress=False,
            executor=executor,
            workers=2 if executor == "ray" else 1,
        )
    assert tree_digest(tmp_path / "convert_local") == tree_digest(tmp_path / "convert_ray")
    options = ShardOptions(split="synthetic", shard_bytes=2_000_000, windows=("exposure",))
    for executor in ("local", "ray"):
        export_shards(converted_root, tmp_path / f"shards_{executor}", options, executor, workers=2, progress=False)
        export_renet(
            converted_root / "synth_night",
            tmp_path / f"renet_{executor}",
            "synthetic",
            executor=executor,
            workers=2,
            progress=False,
        )
    shards = tree_digest(tmp_path / "shards_local")
    assert len([n for n in shards if n.endswith(".tar")]) > 2 and shards == tree_digest(tmp_path / "shards_ray")
    assert tree_digest(tmp_path / "renet_local") == tree_digest(tmp_path / "renet_ray")


FORK_AFTER_OPENCV = """
import numpy as np, cv2
from dsecmod.executor import run_tasks
from forkcv_task import work
cv2.setNumThreads(2)
for _ in range(5):
    cv2.resize(np.ones((1080, 1440, 3), np.uint8), (640, 480))  # OpenCV's thread pool is alive in this process
print(sorted(r for _, r in run_tasks(work, [(i,) for i in range(4)], workers=2)))
"""
FORK_TASK = """
import numpy as np, cv2
def work(i):
    cv2.setNumThreads(1)  # what convert's segments do first
    return float(cv2.resize(np.full((1080, 1440, 3), i, np.uint8), (640, 480)).sum())
"""


def test_pool_survives_a_live_opencv_thread_pool(tmp_path: Path) -> None:
    """A process that used OpenCV's threads before forking the pool (synth then convert in one process) used to
    deadlock its workers; the pool now starts only after OpenCV is down to one thread."""
    (tmp_path / "forkcv_task.py").write_text(FORK_TASK)
    (tmp_path / "main.py").write_text(FORK_AFTER_OPENCV)
    done = subprocess.run(
        [sys.executable, str(tmp_path / "main.py")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(tmp_path)},
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str([float(i * 640 * 480 * 3) for i in range(4)])
