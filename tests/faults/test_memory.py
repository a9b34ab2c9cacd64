"""Memory that grows with the sequence: every command that walks a sequence runs on a 30-frame and a 90-frame
synthetic night sequence, each in a fresh process, and its peak resident memory (the process's high-water mark and
its children's) must not grow with the length by more than `GROWTH_MIB`.

Both lengths already fill the bounded buffers (HDF5 chunk caches of 8 MiB a dataset, `dsec.h5`; review's 8-frame
batches), so what is left is what a leak would add: the ones this suite was written for held 0.6 MiB a frame
(`review --save`, whole recording in memory: 36 MiB over these 60 frames) and 1.4 MiB a frame (`labels check
--sequence` with a 64 MiB chunk cache a dataset: 84 MiB). `dsecmod synth` is the one exception (its street textures
are as long as the drive): its rate per simulated second is bounded instead, as docs/reliability.md says.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from dsecmod.commands import main
from tests.faults.conftest import labels_as_detections

SECONDS = {"short": 1.5, "long": 4.5}  # 30 and 90 frames at 20 Hz
GROWTH_MIB = 24.0
SYNTH_MIB_PER_SECOND = 30.0  # measured 8.6 and 18.2 on two runs


# Run in the measured process: at exit, its own high-water mark (VmHWM: the memory map made by exec, so not the
# forking test process's, which the kernel's max RSS would carry over exec) and its children's max RSS, in KiB.
_MEASURED = """
import atexit, resource, runpy, sys
report_path = sys.argv.pop(1)
def report():
    own = next(int(line.split()[1]) for line in open('/proc/self/status') if line.startswith('VmHWM:'))
    print(max(own, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss), file=open(report_path, 'w'))
atexit.register(report)
runpy.run_module('dsecmod', run_name='__main__')
"""


def peak_mib(report: Path, *argv: str | Path) -> float:
    """Peak resident memory (MiB) of `dsecmod ARGV...` run in a fresh process, its children included; the command
    must succeed."""
    done = subprocess.run(
        [sys.executable, "-c", _MEASURED, str(report), *map(str, argv)], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    return int(report.read_text()) / 1024


SYNTH_PEAKS: dict[str, float] = {}  # length -> peak MiB of the synth that made it


@pytest.fixture(scope="module")
def lengths(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """ROOT/<length>/: raw/n_<length> (synthetic night, seed 3), converted/n_<length>, split.yaml, pred.csv."""
    folders = {}
    for length, seconds in SECONDS.items():
        root = tmp_path_factory.mktemp(f"memory_{length}")
        name = f"n_{length}"
        SYNTH_PEAKS[length] = peak_mib(
            root / "synth.peak",
            "synth",
            root / "raw",
            "--name",
            name,
            "--seconds",
            seconds,
            "--seed",
            3,
            "--illumination",
            "night",
            "--quiet",
        )
        assert main(["convert", str(root / "raw" / name), "--out", str(root / "converted"), "--quiet"]) == 0
        (root / "split.yaml").write_text(f"name: memory\ntrain: [{name}]\ntest: []\n")
        labels_as_detections(root / "converted" / name, root / "pred.csv")
        folders[length] = root
    return folders


# command -> its argv, given ROOT (one length's folder) and OUT (a fresh output folder)
COMMANDS: dict[str, Callable[[Path, Path, str], list[str | Path]]] = {
    "convert": lambda r, o, n: ["convert", r / "raw" / n, "--out", o, "--quiet"],
    "info": lambda r, o, n: ["info", r / "raw" / n],
    "labels check --sequence": lambda r, o, n: [
        "labels",
        "check",
        r / "raw" / n / "labels.csv",
        "--sequence",
        r / "raw" / n,
        "--json",
        o / "check.json",
    ],
    "labels check --converted": lambda r, o, n: [
        "labels",
        "check",
        r / "converted" / n / "labels.csv",
        "--converted",
        r / "converted" / n,
        "--json",
        o / "check.json",
    ],
    "review --save --points": lambda r, o, n: [
        "review",
        r / "converted" / n,
        "--save",
        o / "r.rrd",
        "--points",
        "--quiet",
    ],
    "preview": lambda r, o, n: ["preview", r / "converted" / n, "--out", o, "--quiet"],
    "export shards": lambda r, o, n: [
        "export",
        "shards",
        r / "converted",
        "--out",
        o,
        "--split-file",
        r / "split.yaml",
        "--quiet",
    ],
    "export renet": lambda r, o, n: [
        "export",
        "renet",
        r / "converted",
        "--out",
        o,
        "--split-file",
        r / "split.yaml",
        "--quiet",
    ],
    "eval": lambda r, o, n: [
        "eval",
        "--pred",
        r / "pred.csv",
        "--gt",
        r / "converted",
        "--split-file",
        r / "split.yaml",
    ],
}


@pytest.mark.parametrize(
    "command", [pytest.param(c, marks=pytest.mark.fault("memory", c.split(" -")[0])) for c in COMMANDS]
)
def test_peak_memory_is_flat_in_sequence_length(command: str, lengths: dict[str, Path], tmp_path: Path) -> None:
    peaks = {}
    for length, root in lengths.items():
        out = tmp_path / length
        out.mkdir()
        peaks[length] = peak_mib(tmp_path / f"{length}.peak", *COMMANDS[command](root, out, f"n_{length}"))
    growth = peaks["long"] - peaks["short"]
    print(f"{command}: peak {peaks['short']:.0f} MiB at 30 frames, {peaks['long']:.0f} MiB at 90 frames")
    assert growth <= GROWTH_MIB, f"{command}: peak grew {growth:.0f} MiB from 30 to 90 frames ({peaks})"


@pytest.mark.fault("memory", "synth")
def test_synth_memory_grows_only_with_its_street(lengths: dict[str, Path]) -> None:
    """The exception: synth's textures cover the whole street, so its peak grows with the drive's length; the
    rate stays at the few MiB a second docs/reliability.md gives."""
    per_second = (SYNTH_PEAKS["long"] - SYNTH_PEAKS["short"]) / (SECONDS["long"] - SECONDS["short"])
    print(
        f"synth: peak {SYNTH_PEAKS['short']:.0f} MiB at {SECONDS['short']} s, {SYNTH_PEAKS['long']:.0f} MiB at "
        f"{SECONDS['long']} s: {per_second:.1f} MiB a simulated second"
    )
    assert per_second <= SYNTH_MIB_PER_SECOND, SYNTH_PEAKS
