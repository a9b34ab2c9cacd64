"""What `dsecmod download` fetches: the DSEC sequences by name (annotations/splits/dsec.yaml says which sit under
the server's train/ and which under test/), named sets of them (each DSEC split file of annotations/splits/: all its
sequences, or one part, e.g. `dsec-mod`, `dsec-mod-test`), and per sequence the five files DSEC-MOD needs of the
fifteen the server has (no right camera, disparity or optical flow), with where each lands in DSEC's layout."""

from __future__ import annotations

import difflib
import os
import re
from dataclasses import dataclass
from importlib import resources
from urllib.parse import quote, urlsplit

from dsecmod.errors import DsecmodError
from dsecmod.labels.split import load_split

OFFICIAL_URL = "https://download.ifi.uzh.ch/rpg/DSEC"
BASE_URL_ENV = "DSECMOD_DSEC_URL"  # a lab mirror laid out like the official server
DSEC_SPLIT = "dsec"
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,127}")  # a server folder name that is also a safe path part
PARTS = ("train", "test")


@dataclass(frozen=True)
class SequenceFile:
    """One of a sequence's downloads: `<seq>_<suffix>` on the server. A zip is unpacked (`zip = True`); a text
    file is placed at `target` (relative to the sequence folder)."""

    suffix: str
    zip: bool
    target: str = ""


# The files DSEC-MOD needs, in the order they are fetched (the largest first: the bar's ETA settles sooner)
FILES = (
    SequenceFile("images_rectified_left.zip", zip=True),
    SequenceFile("events_left.zip", zip=True),
    SequenceFile("calibration.zip", zip=True),
    SequenceFile("image_timestamps.txt", zip=False, target="images/timestamps.txt"),
    SequenceFile("image_exposure_timestamps_left.txt", zip=False, target="images/left/exposure_timestamps.txt"),
)


@dataclass(frozen=True)
class SequenceRequest:
    """A sequence to fetch: its name and the server folder (`train` or `test`) it sits in."""

    name: str
    part: str

    def url(self, base: str, file: SequenceFile) -> str:
        return f"{base.rstrip('/')}/{self.part}/{quote(self.name)}/{quote(self.name)}_{file.suffix}"


def base_url(given: str | None) -> str:
    """--base-url, else $DSECMOD_DSEC_URL, else the official server; an http(s) URL."""
    url = given or os.environ.get(BASE_URL_ENV) or OFFICIAL_URL
    if urlsplit(url).scheme not in ("http", "https") or not urlsplit(url).netloc:
        source = "--base-url" if given else f"${BASE_URL_ENV}"
        raise DsecmodError(
            f"{source} '{url}' is not an http(s) URL",
            None,
            f"give the folder that holds train/ and test/, e.g. {OFFICIAL_URL}",
        )
    return url


def dsec_parts() -> dict[str, str]:
    """Each DSEC sequence -> the server folder it sits in (train or test)."""
    split = load_split(DSEC_SPLIT)
    return {name: part for part, names in split.sequences.items() for name in names}


def named_sets() -> dict[str, tuple[str, ...]]:
    """Named sets of DSEC sequences: per split file of annotations/splits/ whose sequences are all DSEC's, its name
    (all its sequences) and `<name>-<part>` (one part's)."""
    known = dsec_parts()
    sets: dict[str, tuple[str, ...]] = {}
    folder = resources.files("dsecmod.annotations") / "splits"
    for name in sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")):
        split = load_split(name)
        everything = tuple(s for names in split.sequences.values() for s in names)
        if everything and all(s in known for s in everything):
            sets[name] = everything
            sets.update({f"{name}-{part}": names for part, names in split.sequences.items()})
    return sets


def resolve(names: list[str]) -> list[SequenceRequest]:
    """SEQ arguments -> the sequences to fetch, in order, each once: a DSEC sequence name, a named set, or
    `train/NAME` / `test/NAME` (a sequence of a mirror that DSEC does not list). An unknown name is a DsecmodError
    suggesting the nearest known ones."""
    parts, sets = dsec_parts(), named_sets()
    out: dict[str, SequenceRequest] = {}
    for given in names:
        if given in sets:
            out.update({s: SequenceRequest(s, parts[s]) for s in sets[given] if s not in out})
        elif given in parts:
            out.setdefault(given, SequenceRequest(given, parts[given]))
        elif given.partition("/")[0] in PARTS and SAFE_NAME.fullmatch(given.partition("/")[2]):
            part, _, name = given.partition("/")
            out.setdefault(name, SequenceRequest(name, part))
        else:
            nearest = difflib.get_close_matches(given, [*sets, *parts], n=3, cutoff=0.6)
            hint = f"did you mean {' or '.join(nearest)}? " if nearest else ""
            raise DsecmodError(
                f"unknown sequence '{given}'",
                None,
                f"{hint}give a DSEC sequence name (annotations/splits/dsec.yaml), a set "
                f"({', '.join(sets)}), or train/NAME or test/NAME for a mirror's own sequence",
            )
    return list(out.values())
