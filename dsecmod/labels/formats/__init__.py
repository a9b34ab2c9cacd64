"""Label formats: one registry of what each format reads and writes, and the contract every format module keeps.

Each format lives in its own module here and is registered below as a `LabelFormat`: its name (the spelling of
`dsecmod labels import --from` / `export --to`), the module, a one-line description and what it can do. The CLI
asks this registry and has no branch per format; a new format is one module plus one `register` call.

The contract of a format module (what `LabelFormat.read` / `write` call; the registry adapts the capabilities):
- `read(src, sequence=None, taxonomy=<the format's own>, [timestamps=None]) -> ImportResult`: every sequence `src`
  holds as a canonical `LabelSet` (0-based frames, corners in pixels of the labels' frame space, moving 0/1), plus
  a warning for each thing the source holds that the canonical format cannot, and for each default it assumed
  (never silent). `sequence` names the one sequence to read or how to name it; a format that `needs_sequence` gets
  the raw sequence folder instead. A format that `takes_timestamps` takes `timestamps={sequence: t_us per frame}`
  for t_us, which it does not hold itself. A format that `holds_splits` returns its train/test lists in `splits`.
- `write(sets, out, taxonomy, overwrite=False) -> Written`, or `write(sets, out, split, overwrite=False)` for a
  format that `holds_splits`: every set written atomically to `out` (a file or a folder, as the module docstring
  says; folders made by `files.output_folder`), returning `common.Written`: the boxes the output holds (those it
  cannot hold are left out) and the warnings: what the format cannot hold. A file already there is refused
  (`common.refuse_existing`) unless `overwrite`. A class outside the taxonomy, a sequence the split does not place,
  or an unwritable `out` is a DsecmodError naming the file and the fix.

This module is imported by `dsecmod --help`: it imports no numpy, h5py or cv2; a format's module is imported when
the format is first used.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, cast

from dsecmod.errors import DsecmodError
from dsecmod.registry import Registry

if TYPE_CHECKING:
    import numpy as np

    from dsecmod.labels.collection import ImportResult, LabelSet
    from dsecmod.labels.formats.common import Written
    from dsecmod.labels.split import Split


@dataclass(frozen=True)
class LabelFormat:
    """A label format: its CLI name, the module holding `read` / `write`, what it is, and what it can do."""

    name: str
    module: str
    description: str
    reads: bool = True
    writes: bool = True
    needs_sequence: bool = False  # read and write need the raw sequence folder (its timestamps, calibration)
    takes_timestamps: bool = False  # read takes the image timestamps for t_us (the format holds no time)
    holds_splits: bool = False  # read returns train/test lists; write places every sequence by a split
    picks_taxonomy: bool = False  # the file names its classes; read checks them against a taxonomy the user picks

    def _load(self) -> ModuleType:
        return importlib.import_module(self.module)

    def read(
        self, src: str | Path, sequence_dir: str | Path | None = None, taxonomy: str | None = None
    ) -> ImportResult:
        """Every sequence of `src`. `sequence_dir` is the raw sequence the labels belong to: the folder itself for a
        format that needs it, its name otherwise, and its image timestamps for a format that takes them. `taxonomy`
        (a format that picks one; default dsec-mod) is the one the file's class names must belong to."""
        if not self.reads:
            raise DsecmodError(f"{self.name} labels cannot be read", src, f"read one of {', '.join(readable())}")
        if taxonomy is not None and not self.picks_taxonomy:
            pickers = ", ".join(n for n in readable() if LABEL_FORMATS[n].picks_taxonomy)
            raise DsecmodError(
                f"{self.name} labels bring their own classes; a taxonomy is for {pickers}", src, "leave --taxonomy out"
            )
        module, src = self._load(), Path(src)
        if self.needs_sequence:
            return cast("ImportResult", module.read(src, None if sequence_dir is None else str(sequence_dir)))
        name = None if sequence_dir is None else Path(sequence_dir).name
        chosen = {} if taxonomy is None else {"taxonomy": taxonomy}
        stamps = _image_timestamps(sequence_dir) if self.takes_timestamps and sequence_dir is not None else None
        result = (
            module.read(src, name, **chosen)
            if stamps is None
            else module.read(src, name, **chosen, timestamps={name: stamps})
        )
        return cast("ImportResult", result)

    def write(
        self,
        sets: dict[str, LabelSet],
        out: str | Path,
        split: Split | None = None,
        overwrite: bool = False,
        sequence_dir: str | Path | None = None,
    ) -> Written:
        """`sets` written to `out`; the boxes written and the warnings. `split` places the sequences of a format that
        holds splits (default: dsec-mod); the others take the sets' one taxonomy and refuse a split. A format that
        `needs_sequence` gets the raw sequence folder (its calibration, timestamps). A file already there is
        replaced only when `overwrite`."""
        if not self.writes:
            raise DsecmodError(f"{self.name} labels cannot be written", out, f"write one of {', '.join(writable())}")
        module, out = self._load(), Path(out)
        if self.holds_splits:
            return cast("Written", module.write(sets, out, split, overwrite))
        if split is not None:
            raise DsecmodError(f"{self.name} holds no splits", out, "leave the split out")
        taxonomies = {s.meta.taxonomy for s in sets.values()}
        if len(taxonomies) != 1:
            raise DsecmodError(
                f"the label sets mix taxonomies {sorted(taxonomies)}", out, "export sequences of one taxonomy at a time"
            )
        if self.needs_sequence:
            return cast(
                "Written",
                module.write(
                    sets, out, taxonomies.pop(), overwrite, None if sequence_dir is None else str(sequence_dir)
                ),
            )
        return cast("Written", module.write(sets, out, taxonomies.pop(), overwrite))


def _image_timestamps(sequence_dir: str | Path) -> np.ndarray | None:
    """The image timestamps of a raw sequence, None where it has none (a format without time then gets t_us = 0)."""
    from dsecmod.dsec.sequence import Sequence

    seq = Sequence(sequence_dir)
    return seq.frame_timing.timestamps_us if seq.find("timestamps") else None


LABEL_FORMATS: Registry[LabelFormat] = Registry("label format")


def register(fmt: LabelFormat) -> LabelFormat:
    """Add a format to `LABEL_FORMATS` under its name; a name registered twice is a programming error."""
    return LABEL_FORMATS.register(fmt.name, fmt)


def label_format(name: str) -> LabelFormat:
    """The format called `name`; an unknown name is a DsecmodError listing the known ones."""
    return LABEL_FORMATS[name]


def readable() -> tuple[str, ...]:
    """Names of the formats that can be imported."""
    return tuple(name for name, fmt in LABEL_FORMATS.items() if fmt.reads)


def writable() -> tuple[str, ...]:
    """Names of the formats that can be exported."""
    return tuple(name for name, fmt in LABEL_FORMATS.items() if fmt.writes)


register(
    LabelFormat(
        "renet-pkl",
        "dsecmod.labels.formats.renet_pkl",
        "the DSEC-MOD release's DSEC-GT.pkl: tubes of moving objects and the train/test lists",
        holds_splits=True,
    )
)
register(
    LabelFormat(
        "dsec-det",
        "dsecmod.labels.formats.dsec_det",
        "DSEC-Detection's tracks.npy: timestamped boxes in the distorted frame, all taken as moving",
        needs_sequence=True,
    )
)
register(
    LabelFormat(
        "coco",
        "dsecmod.labels.formats.coco",
        "COCO detection JSON, with extra keys that keep tracks, motion and timestamps",
        picks_taxonomy=True,
    )
)
register(
    LabelFormat(
        "cvat",
        "dsecmod.labels.formats.cvat",
        "CVAT for video 1.1 XML: one task a sequence",
        takes_timestamps=True,
        picks_taxonomy=True,
    )
)
register(
    LabelFormat(
        "mot",
        "dsecmod.labels.formats.mot",
        "MOT Challenge ground-truth txt: one file a sequence, motion in the conf column",
        takes_timestamps=True,
        picks_taxonomy=True,
    )
)
