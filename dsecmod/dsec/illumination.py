"""Each sequence's illumination (one of `protocol.ILLUMINATIONS`: day, twilight, night), where known:
annotations/illumination.yaml for DSEC sequences, a synthetic sequence's own synth.yaml otherwise. Sequence metadata,
not labels: convert records it in meta.yaml, export and evaluation group by it."""

from __future__ import annotations

from functools import cache
from pathlib import Path

from dsecmod.files import read_yaml_mapping
from dsecmod.protocol import ILLUMINATIONS


@cache
def known_illumination() -> dict[str, str]:
    """Sequence name -> illumination (day, twilight, night) from annotations/illumination.yaml, which lists only what a
    published source states; read once."""
    from importlib import resources

    import yaml  # here, not at the top: the lookup is used by commands, which should start fast

    path = resources.files("dsecmod.annotations") / "illumination.yaml"
    return dict(yaml.safe_load(path.read_text()).get("sequences") or {})


def sequence_illumination(name: str, folder: str | Path | None = None) -> str | None:
    """The illumination of sequence `name` (its folder may hold a synth.yaml), or None when not known."""
    if name in known_illumination():
        return known_illumination()[name]
    synth = None if folder is None else Path(folder) / "synth.yaml"
    if synth is not None and synth.is_file():
        value = read_yaml_mapping(synth, "synth.yaml", "generate the synthetic sequence again").get("illumination")
        return str(value) if value in ILLUMINATIONS else None
    return None
