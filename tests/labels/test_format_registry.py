"""The label-format registry: every format module keeps the contract, unknown names list the known ones, and the
registry (what `dsecmod --help` imports) loads no numpy, h5py or cv2."""

from __future__ import annotations

import importlib
import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dsecmod.errors import DsecmodError
from dsecmod.labels.formats import LABEL_FORMATS, LabelFormat, label_format, readable, writable


def test_each_format_module_has_what_its_capabilities_say() -> None:
    for fmt in LABEL_FORMATS.values():
        module = importlib.import_module(fmt.module)
        assert hasattr(module, "read") == fmt.reads and hasattr(module, "write") == fmt.writes, fmt.name
        if fmt.reads:
            assert ("timestamps" in inspect.signature(module.read).parameters) == fmt.takes_timestamps, fmt.name
        if fmt.writes:
            assert ("split" in inspect.signature(module.write).parameters) == fmt.holds_splits, fmt.name


def test_the_cli_names() -> None:
    assert readable() == ("renet-pkl", "dsec-det", "coco", "cvat", "mot")
    assert writable() == ("renet-pkl", "dsec-det", "coco", "cvat", "mot")


def test_unknown_format_lists_the_known_ones() -> None:
    with pytest.raises(DsecmodError, match="renet-pkl, dsec-det, coco, cvat, mot"):
        label_format("yolo")


def test_a_format_refuses_what_it_cannot_do(tmp_path) -> None:
    read_only = LabelFormat("read-only", "dsecmod.labels.formats.mot", "a format that only reads", writes=False)
    with pytest.raises(DsecmodError, match="read-only labels cannot be written"):
        read_only.write({}, tmp_path / "x")


def test_registry_and_command_import_nothing_heavy() -> None:
    code = (
        "import sys, dsecmod.commands.labels; "
        "print(sorted({'numpy', 'h5py', 'cv2', 'numba', 'yaml', 'torch'} & set(sys.modules)))"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}  # this checkout's dsecmod
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    assert out.strip() == "[]"
