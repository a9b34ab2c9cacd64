"""The DSEC-MOD release's annotation pickle (`DSEC-GT.pkl`, the UCF101-24 / JHMDB tube convention).

Keys: `labels` (class names), `train_videos` / `test_videos` (a list of splits, only split 0 used), `nframes`
{seq: int}, `resolution` {seq: (h, w)}, `gttubes` {seq: {label index: [tube, ...]}} with each tube a float32
(n, 5) array of rows `[frame, x1, y1, x2, y2]`, frames 1-based and contiguous. Tubes <-> tracks: track ids are
1-based in tube order across labels; frames 1-based <-> 0-based.

A pickle can run code when loaded, so `RestrictedUnpickler` admits only the numpy globals such a file needs and
refuses everything else with a clear error.
"""

from __future__ import annotations

import importlib
import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import output_folder, read_input_bytes, write_bytes_atomic
from dsecmod.labels.canonical import INT32_MAX, LABEL_DTYPE, LabelsMeta, safe_sequence_name, sort_labels
from dsecmod.labels.collection import ImportResult, LabelSet
from dsecmod.labels.formats.common import Written, refuse_existing
from dsecmod.labels.split import Split, load_split
from dsecmod.labels.taxonomy import load_taxonomy, taxonomy_names, taxonomy_of

# what numpy's pickles name; numpy's stubs leave out these private functions, hence the module looked up by name
_MULTIARRAY = importlib.import_module("numpy._core.multiarray")
PICKLE_FIX = "give the DSEC-GT.pkl of the DSEC-MOD release (protocol 3, numpy arrays only)"
_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"): _MULTIARRAY._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _MULTIARRAY._reconstruct,
    ("numpy.core.multiarray", "scalar"): _MULTIARRAY.scalar,
    ("numpy._core.multiarray", "scalar"): _MULTIARRAY.scalar,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}
REQUIRED_KEYS = ("labels", "gttubes", "nframes", "resolution", "train_videos", "test_videos")
SPLIT_PARTS = ("train", "test")  # the only lists the release's loader reads


class RefusedGlobal(pickle.UnpicklingError):
    """The pickle names a global outside the allowed numpy ones."""


class RestrictedUnpickler(pickle.Unpickler):
    """Loads numpy arrays, dtypes and scalars, builtin containers and numbers; refuses any other global."""

    def find_class(self, module: str, name: str) -> object:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise RefusedGlobal(f"global '{module}.{name}' is not allowed") from None


def restricted_load(path: str | Path, fix: str) -> object:
    """The content of a pickle that should hold only numpy arrays and builtin containers (release and MOC/RENet
    detection pickles), through `RestrictedUnpickler`; any failure is a DsecmodError with `fix`."""
    data = read_input_bytes(path, fix)
    try:
        return RestrictedUnpickler(io.BytesIO(data), encoding="latin1").load()
    except RefusedGlobal as exc:
        raise DsecmodError(
            f"refused to unpickle: {exc} (such a pickle holds only numpy arrays)",
            path,
            fix + "; never load pickles you do not trust with plain pickle",
        ) from None
    except Exception as exc:  # noqa: BLE001 -- untrusted bytes: any failure to unpickle them is the file's fault
        raise DsecmodError(f"not a readable pickle ({type(exc).__name__}: {str(exc)[:200]})", path, fix) from None


def load_pickle(path: str | Path) -> dict[str, Any]:
    """The release pickle (DSEC-GT.pkl) at `path`, read by the restricted unpickler; a DsecmodError when it is not a
    dict holding the required keys."""
    content = restricted_load(path, PICKLE_FIX)
    if not isinstance(content, dict) or any(k not in content for k in REQUIRED_KEYS):
        keys = sorted(content) if isinstance(content, dict) else type(content).__name__
        raise DsecmodError(f"pickle holds {keys}, expected the keys {', '.join(REQUIRED_KEYS)}", path, PICKLE_FIX)
    return content


def read(src: Path, sequence: str | None = None, taxonomy: str | None = None) -> ImportResult:
    """Every sequence of the pickle as a label set (t_us is 0: the pickle has no timestamps). The taxonomy is the
    one whose classes are the pickle's `labels` (the release's: moving), so a round trip of dsec-mod labels reads
    back as dsec-mod."""
    d = load_pickle(src)
    try:
        return _label_sets(d, src, sequence, taxonomy)
    except (TypeError, KeyError, AttributeError, ValueError, IndexError) as exc:
        raise DsecmodError(
            f"the pickle's content is not the release's ({type(exc).__name__}: {str(exc)[:200]})", src, PICKLE_FIX
        ) from None


def _label_sets(d: dict[str, Any], src: Path, sequence: str | None, taxonomy: str | None) -> ImportResult:
    labels = [str(x) for x in d["labels"]]
    if taxonomy is None:
        known = taxonomy_of(labels)
        if known is None:
            raise DsecmodError(
                f"the pickle's labels {labels!s:.80} are the classes of no known taxonomy",
                src,
                f"give labels of one of the taxonomies {', '.join(taxonomy_names())} (annotations/taxonomies)",
            )
        taxonomy = known.name
    warnings = ["DSEC-GT.pkl holds no timestamps: t_us is 0 (labels.csv frames index images/timestamps.txt)"]
    sets: dict[str, LabelSet] = {}
    names = [sequence] if sequence else sorted(d["gttubes"])
    for seq in names:
        if seq not in d["gttubes"]:
            raise DsecmodError(f"sequence '{seq}' is not in the pickle", src, f"use one of {sorted(d['gttubes'])}")
        safe_sequence_name(seq, "the gttubes key", src, "give the sequences their DSEC names (or pass --sequence)")
        rows: list[np.ndarray] = []
        track = 0
        for label_index in sorted(d["gttubes"][seq]):
            for tube in d["gttubes"][seq][label_index]:
                tube = np.asarray(tube)
                if tube.ndim != 2 or tube.shape[1] != 5:
                    raise DsecmodError(f"{seq}: a tube has shape {tube.shape}, expected (n, 5)", src, PICKLE_FIX)
                _check_tube(tube.astype(np.float64), seq, labels[label_index], src)
                track += 1
                part = np.zeros(len(tube), LABEL_DTYPE)
                part["frame"] = tube[:, 0].astype(np.int64) - 1
                part["track_id"] = track
                part["class"] = labels[label_index]
                for k, col in enumerate(("x1", "y1", "x2", "y2")):
                    part[col] = tube[:, k + 1]
                part["moving"] = 1
                rows.append(part)
        table = sort_labels(np.concatenate(rows)) if rows else np.zeros(0, LABEL_DTYPE)
        h, w = (int(v) for v in d["resolution"].get(seq, (480, 640)))
        n_frames = int(d["nframes"][seq]) if seq in d["nframes"] else None
        meta = LabelsMeta(
            sequence=seq,
            source=f"renet-pkl {Path(src).name}",
            taxonomy=taxonomy,
            image_width=w,
            image_height=h,
            n_frames=n_frames,
        )
        sets[seq] = LabelSet(seq, table, meta)
    splits = {"train": [str(s) for s in d["train_videos"][0]], "test": [str(s) for s in d["test_videos"][0]]}
    if len(d["train_videos"]) > 1 or len(d["test_videos"]) > 1:
        warnings.append(f"only split 0 of {len(d['train_videos'])} is kept")
    return ImportResult(sets, warnings, splits)


def _check_tube(tube: np.ndarray, seq: str, label: str, src: Path) -> None:
    """A tube's rows `[frame, x1, y1, x2, y2]`: frames whole numbers 1.. (the release counts from 1), corners finite
    (in float32) with x2 > x1 and y2 > y1; else a DsecmodError naming the sequence and the frame."""
    frame, corners = tube[:, 0], tube[:, 1:].astype(np.float32)
    with np.errstate(invalid="ignore"):
        bad_frame = ~np.isfinite(frame) | (frame < 1) | (frame > INT32_MAX) | (frame % 1 != 0)
        bad_box = (
            ~np.isfinite(corners).all(axis=1) | ~(corners[:, 2] > corners[:, 0]) | ~(corners[:, 3] > corners[:, 1])
        )
    for bad, problem in (
        (bad_frame, "the frame must be a whole number >= 1 (the release counts frames from 1)"),
        (
            bad_box,
            f"the {label} box {tube[int(np.argmax(bad_box)), 1:].tolist()} needs finite "
            "corners with x2 > x1 and y2 > y1",
        ),
    ):
        if bad.any():
            raise DsecmodError(
                f"sequence {seq}, frame {frame[np.argmax(bad)]:g}: {problem}",
                src,
                "fix that tube, or re-export the pickle",
            )


def write(sets: dict[str, LabelSet], out: Path, split: Split | None = None, overwrite: bool = False) -> Written:
    """The release pickle (protocol 3) of the label sets; only moving boxes (the release holds no others).
    `labels` is the sets' taxonomy (the release's own is `moving`: ['Moving']). Every sequence goes into
    `train_videos` or `test_videos` by `split` (default: dsec-mod); one in neither is an error, as the paper's
    loader asserts that the two lists hold every sequence."""
    split = split or load_split("dsec-mod")
    if out.is_dir():
        raise DsecmodError("is a folder", out, "give the pickle to write, e.g. DSEC-GT.pkl")
    output_folder(out.parent)
    refuse_existing([out], overwrite)
    parts = train_or_test(list(sets), split, out)
    warnings: list[str] = []
    taxonomies = {s.meta.taxonomy for s in sets.values()}
    if len(taxonomies) != 1:
        raise DsecmodError(
            f"the label sets mix taxonomies {sorted(taxonomies)}", out, "export sequences of one taxonomy at a time"
        )
    labels = list(load_taxonomy(taxonomies.pop()).classes)
    gttubes: dict[str, dict[int, list[np.ndarray]]] = {}
    nframes: dict[str, int] = {}
    resolution: dict[str, tuple[int, int]] = {}
    for seq, s in sorted(sets.items()):
        static = int(np.count_nonzero(s.table["moving"] == 0))
        if static:
            warnings.append(f"{seq}: {static} static boxes (moving=0) are left out: the release holds moving ones")
        table = s.table[s.table["moving"] == 1]
        tubes: dict[int, list[np.ndarray]] = {}
        for track in np.unique(table["track_id"]):
            rows = table[table["track_id"] == track]
            rows = rows[np.argsort(rows["frame"], kind="stable")]
            breaks = np.flatnonzero(np.diff(rows["frame"]) != 1) + 1
            if len(breaks):
                warnings.append(
                    f"{seq}: track {track} has gaps; it becomes {len(breaks) + 1} tubes (tubes are contiguous)"
                )
            for part in np.split(rows, breaks):
                tube = np.stack([part["frame"] + 1, part["x1"], part["y1"], part["x2"], part["y2"]], 1)
                tubes.setdefault(labels.index(str(part["class"][0])), []).append(tube.astype(np.float32))
        gttubes[seq] = tubes
        if s.meta.n_frames is None:
            warnings.append(f"{seq}: frame count unknown, nframes = last labelled frame + 1")
        nframes[seq] = int(s.meta.n_frames if s.meta.n_frames is not None else table["frame"].max() + 1)
        resolution[seq] = (int(s.meta.image_height), int(s.meta.image_width))
    videos = {}  # the split's own order for the sequences it lists, then those its patterns place, sorted
    for split_part in SPLIT_PARTS:
        listed = [seq for seq in split.sequences.get(split_part, ()) if seq in sets]
        videos[split_part] = listed + sorted(seq for seq in sets if parts[seq] == split_part and seq not in listed)
    content = {
        "labels": labels,
        "gttubes": gttubes,
        "nframes": nframes,
        "train_videos": [videos["train"]],
        "test_videos": [videos["test"]],
        "resolution": resolution,
    }
    write_bytes_atomic(out, pickle.dumps(content, protocol=3))
    boxes = sum(len(tube) for tubes in gttubes.values() for part in tubes.values() for tube in part)
    return Written(boxes, warnings)


def train_or_test(sequences: list[str], split: Split, out: Path) -> dict[str, str]:
    """Each sequence's part (train or test) in `split`; sequences in neither are one error naming them."""
    parts = {seq: split.part_of(seq) for seq in sequences}
    loose = sorted(seq for seq, part in parts.items() if part not in SPLIT_PARTS)
    if loose:
        shown = ", ".join(f"{seq} ({parts[seq] or 'in no part'})" for seq in loose[:6])
        raise DsecmodError(
            f"{len(loose)} sequences are in neither train nor test of split '{split.name}': {shown}"
            f"{' ...' if len(loose) > 6 else ''} (the release's loader needs every sequence in one)",
            out,
            "give --split-file NAME|FILE whose train/test parts name them (e.g. --split-file synthetic "
            "for synthetic sequences), or export only sequences of the split",
        )
    return {seq: part for seq, part in parts.items() if part is not None}  # none is None after the check
