"""Process-level faults: what every command meets before it reads any input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import dsecmod

PACKAGE = Path(dsecmod.__file__).parent


@pytest.mark.fault("silent", "every")
def test_no_writable_numba_cache_still_imports_every_kernel(tmp_path: Path) -> None:
    """A user who can write neither the install tree nor $HOME: numba finds no cache folder (simulated by allowing
    only its user-wide locator, under a path that is a file). Every module with a kernel still imports and runs
    (compiled without a cache) instead of failing at import."""
    modules = sorted(".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts) for p in PACKAGE.rglob("*.py")
                     if "from dsecmod.jit import njit" in p.read_text())
    assert len(modules) >= 10
    (tmp_path / "file").write_text("")
    nowhere = str(tmp_path / "file" / "cache")
    env = {**os.environ, "NUMBA_CACHE_LOCATOR_CLASSES": "numba.core.caching.UserWideCacheLocator",
           "HOME": nowhere, "XDG_CACHE_HOME": nowhere}
    code = ("import importlib, sys, numpy as np\n"
            "for name in sys.argv[1:]: importlib.import_module(name)\n"
            "from dsecmod.evaluation.iou import box_iou_inclusive\n"
            "print(box_iou_inclusive(np.array([[0., 0, 9, 9]]), np.array([[0., 0, 9, 9]])))")
    run = subprocess.run([sys.executable, "-c", code, *modules], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[[1.]]"
