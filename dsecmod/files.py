"""File I/O shared by every reader and writer.

Input: a missing or unreadable file is one `DsecmodError` naming it and the fix. Output is atomic: write `name.tmp`,
then rename over `name`, so a killed run never leaves a file that looks done.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from dsecmod.errors import DsecmodError


def tmp_path(path: Path) -> Path:
    return path.with_name(path.name + ".tmp")


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it is renamed to `path`, on error removed."""
    path = Path(path)
    tmp = tmp_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise DsecmodError(
            f"cannot write file ({exc.strerror or exc})", path, "check that the folder exists and is writable"
        ) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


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
