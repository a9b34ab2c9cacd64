"""`dsecmod export shards`: sample counts, sample contents read back with plain tarfile and with webdataset,
byte-identical reruns and resumes, and clear errors for bad manifests and damaged shards."""

from __future__ import annotations

import hashlib
import io
import json
import re
import shutil
import tarfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from dsecmod.commands import main
from dsecmod.converted import ConvertedSequence
from dsecmod.errors import DsecmodError
from dsecmod.export.manifest import TaxonomyRecord, load_manifest, shard_entries, verify_shards
from dsecmod.export.sample import iter_samples
from dsecmod.export.shards import ShardOptions, export_shards
from dsecmod.export.tar import tar_members
from dsecmod.labels.canonical import read_labels, read_labels_or_empty, write_labels
from dsecmod.labels.taxonomy import load_taxonomy
from tests.export.test_tar import members_by_tarfile

OPTIONS = ShardOptions(split="synthetic", shard_bytes=30_000_000)
SPLIT_OF = {"synth_day": "train", "synth_night": "test"}  # annotations/splits/synthetic.yaml


def digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def expected_keys(root: Path, clip: int, stride: int) -> dict[str, set[str]]:
    """Every clip start of every labelled sequence, by split: rows 0, S, 2S, ... with K rows left."""
    keys: dict[str, set[str]] = {}
    for name, split in SPLIT_OF.items():
        frames = ConvertedSequence.open(root / name).frames.frame
        keys.setdefault(split, set()).update(f"{name}/{f:06d}" for f in frames[: len(frames) - clip + 1: stride])
    return keys


def all_samples(out: Path) -> list[dict]:
    return [s for entry in shard_entries(out, load_manifest(out)) for s in iter_samples(entry.path)]


@pytest.fixture(scope="module")
def shards(converted_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("shards")
    export_shards(converted_root, out, OPTIONS, progress=False)
    return out


def test_one_sample_per_labelled_key_frame(shards: Path, converted_root: Path) -> None:
    manifest = load_manifest(shards)
    keys = expected_keys(converted_root, 3, 1)
    assert {k: v.samples for k, v in manifest.splits.items()} == {k: len(v) for k, v in keys.items()}
    samples = all_samples(shards)
    for split, part in manifest.splits.items():
        assert {s["__key__"] for s in samples if s["meta.json"]["split"] == split} == keys[split]
        assert sum(s.samples for s in part.shards) == part.samples and len(part.shards) > 1
    assert len(samples) == len({s["__key__"] for s in samples})
    assert manifest.sources["synth_night"].samples == len(keys["test"])
    assert manifest.taxonomy == TaxonomyRecord("dsec-mod", tuple(load_taxonomy("dsec-mod").classes))


def test_shards_are_bounded(shards: Path) -> None:
    for entry in shard_entries(shards, load_manifest(shards)):
        assert entry.bytes <= OPTIONS.shard_bytes and entry.path.stat().st_size == entry.bytes


def test_sample_holds_the_converted_clip(shards: Path, converted_root: Path) -> None:
    seq = ConvertedSequence.open(converted_root / "synth_day")
    table, _ = read_labels_or_empty(seq.folder)
    sample = next(s for s in all_samples(shards) if s["__key__"] == "synth_day/000005")
    rows = [seq.row_of(f) for f in (5, 6, 7)]
    assert sorted(sample) == ["__key__", "events_exposure.npy", "events_exposure2x.npy", "events_interval.npy",
                              "labels.json", "meta.json", "rgb_0.png", "rgb_1.png", "rgb_2.png"]
    for k, row in enumerate(rows):
        np.testing.assert_array_equal(sample[f"rgb_{k}.png"], seq.rgb(row))
    with seq.events() as f:
        for w in seq.window_names:
            np.testing.assert_array_equal(sample[f"events_{w}.npy"], f[w][rows[0]:rows[-1] + 1])
    labels, meta = sample["labels.json"], sample["meta.json"]
    assert labels["frames"] == meta["frames"] == [5, 6, 7] and meta["key_frame"] == 5
    assert meta["illumination"] == "day" and meta["t_us"] == seq.frames.t_us[rows].tolist()
    for k, frame in enumerate((5, 6, 7)):
        here = table[table["frame"] == frame]
        assert labels["track_ids"][k] == here["track_id"].tolist() and labels["moving"][k] == here["moving"].tolist()
        np.testing.assert_allclose(labels["boxes"][k], np.stack([here[c] for c in ("x1", "y1", "x2", "y2")], 1),
                                   atol=0.006)
        assert [load_taxonomy("dsec-mod").classes[i] for i in labels["class_ids"][k]] == labels["classes"][k]


def test_plain_tarfile_and_numpy_read_it_without_dsecmod(shards: Path, converted_root: Path) -> None:
    """What a reader without this toolkit does: tarfile, numpy's .npy reader, json, any PNG decoder."""
    seq = ConvertedSequence.open(converted_root / "synth_night")
    path = shards / json.loads((shards / "index.json").read_text())["splits"]["test"]["shards"][0]["name"]
    with tarfile.open(path) as tar:
        members = {m.name: tar.extractfile(m).read() for m in tar}  # type: ignore[union-attr]
    first = "synth_night/000000"
    events = np.load(io.BytesIO(members[f"{first}.events_interval.npy"]), allow_pickle=False)
    with seq.events() as f:
        np.testing.assert_array_equal(events, f["interval"][0:3])
    assert json.loads(members[f"{first}.meta.json"])["frames"] == [0, 1, 2]
    png = cv2.imdecode(np.frombuffer(members[f"{first}.rgb_2.png"], np.uint8), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(png[..., ::-1], seq.rgb(2))
    assert all(re.fullmatch(r"synth_night/\d{6}", m.split(".", 1)[0]) for m in members)  # WebDataset's key


def test_webdataset_reads_what_tarfile_reads(shards: Path) -> None:
    import webdataset as wds

    manifest = load_manifest(shards)
    ours = {s["__key__"]: s for s in all_samples(shards)}
    urls = [str(shards / s.name) for part in manifest.splits.values() for s in part.shards]
    theirs = list(wds.WebDataset(urls, shardshuffle=False, empty_check=False).decode("rgb8"))
    assert sorted(s["__key__"] for s in theirs) == sorted(ours)
    for sample in theirs[:: max(1, len(theirs) // 6)]:
        mine = ours[sample["__key__"]]
        for name, value in mine.items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(sample[name], value)
            elif name != "__key__":
                assert sample[name] == value


def test_rerun_is_byte_identical_and_up_to_date(shards: Path, converted_root: Path, tmp_path: Path) -> None:
    again = export_shards(converted_root, tmp_path, OPTIONS, workers=2, progress=False)
    assert again.status == "exported" and digest(tmp_path) == digest(shards)
    assert export_shards(converted_root, tmp_path, OPTIONS, progress=False).status == "up to date"
    lost = sorted(tmp_path.glob("train-*.tar"))[1]
    lost.write_bytes(lost.read_bytes()[:1000])  # a finished export damaged later: that shard is written again
    repaired = export_shards(converted_root, tmp_path, OPTIONS, progress=False)
    assert (repaired.status, repaired.shards_written) == ("resumed", 1) and digest(tmp_path) == digest(shards)


def test_interrupted_export_resumes_identically(shards: Path, converted_root: Path, tmp_path: Path) -> None:
    stopped = export_shards(converted_root, tmp_path, OPTIONS, progress=False, stop_after_shards=2)
    assert stopped.status == "interrupted" and not (tmp_path / "index.json").exists()
    names = [e.path.name for e in shard_entries(shards, load_manifest(shards))]
    missing = [n for n in names if not (tmp_path / n).exists()]
    assert len(missing) == len(names) - 2
    (tmp_path / (missing[0] + ".tmp")).write_bytes(b"a shard half written when the run was killed")
    resumed = export_shards(converted_root, tmp_path, OPTIONS, progress=False)
    assert (resumed.status, resumed.shards_kept, resumed.shards_written) == ("resumed", 2, len(names) - 2)
    assert digest(tmp_path) == digest(shards)


def test_other_config_replaces_the_shards(converted_root: Path, tmp_path: Path) -> None:
    export_shards(converted_root, tmp_path, OPTIONS, progress=False)
    options = ShardOptions(split="synthetic", clip=2, stride=2, shard_bytes=10**9, windows=("interval",))
    report = export_shards(converted_root, tmp_path, options, progress=False)
    assert sorted(p.name for p in tmp_path.glob("*.tar")) == ["test-000000.tar", "train-000000.tar"]
    keys = expected_keys(converted_root, 2, 2)
    assert report.samples == {k: len(v) for k, v in keys.items()}
    sample = next(iter_samples(tmp_path / "test-000000.tar"))
    assert sample["events_interval.npy"].shape == (2, 2, 480, 640) and "events_exposure.npy" not in sample


def test_frames_without_boxes_are_samples_and_unlabelled_sequences_are_not(converted_root: Path,
                                                                           tmp_path: Path) -> None:
    root = tmp_path / "root"
    for name in SPLIT_OF:
        shutil.copytree(converted_root / name, root / name)
    table, meta = read_labels(root / "synth_night")
    write_labels(root / "synth_night", table[table["frame"] > 4], meta)  # frames 0..4 become labelled negatives
    (root / "synth_day" / "labels.csv").unlink()
    report = export_shards(root, tmp_path / "out", ShardOptions(split="synthetic", windows=("exposure",)),
                           progress=False)
    keys = expected_keys(converted_root, 3, 1)
    assert report.samples == {"test": len(keys["test"])} and report.manifest is not None and report.manifest.unlabelled == ("synth_day",)
    first = next(iter_samples(tmp_path / "out" / "test-000000.tar"))
    assert first["__key__"] == "synth_night/000000" and first["labels.json"]["boxes"] == [[], [], []]


def test_jpg_images(converted_root: Path, tmp_path: Path) -> None:
    options = ShardOptions(split="synthetic", image_format="jpg", windows=("exposure",))
    export_shards(converted_root / "synth_night", tmp_path, options, progress=False)
    sample = next(iter_samples(tmp_path / "test-000000.tar"))
    png = ConvertedSequence.open(converted_root / "synth_night").rgb(0)
    assert np.abs(sample["rgb_0.jpg"].astype(int) - png).mean() < 3


def test_npy_images_are_the_converted_pixels_and_read_by_webdataset(converted_root: Path, tmp_path: Path) -> None:
    import webdataset as wds

    options = ShardOptions(split="synthetic", image_format="npy", windows=("exposure",))
    report = export_shards(converted_root / "synth_night", tmp_path, options, progress=False)
    seq = ConvertedSequence.open(converted_root / "synth_night")
    sample = next(iter_samples(tmp_path / "test-000000.tar"))
    assert [m for m in sample if m.startswith("rgb_")] == ["rgb_0.npy", "rgb_1.npy", "rgb_2.npy"]
    for k in range(3):
        assert sample[f"rgb_{k}.npy"].dtype == np.uint8 and np.array_equal(sample[f"rgb_{k}.npy"], seq.rgb(k))
    assert report.manifest is not None and report.manifest.sample["rgb"]["format"] == "npy"
    first = next(iter(wds.WebDataset(str(tmp_path / "test-000000.tar"), shardshuffle=False, empty_check=False
                                     ).decode()))
    assert np.array_equal(first["rgb_1.npy"], seq.rgb(1))
    # the size estimate is exact for npy images: shards stay within --shard-size
    tars = sorted(tmp_path.glob("test-*.tar"))
    assert all(t.stat().st_size <= options.shard_bytes for t in tars[:-1]) or len(tars) == 1


def test_bad_manifest_is_a_clear_error(shards: Path, tmp_path: Path) -> None:
    shutil.copytree(shards, tmp_path / "s")
    manifest = tmp_path / "s" / "index.json"
    content = json.loads(manifest.read_text())
    manifest.write_text("{not json")
    with pytest.raises(DsecmodError, match="index.json: manifest is not valid JSON"):
        verify_shards(tmp_path / "s")
    manifest.write_text(json.dumps({k: v for k, v in content.items() if k != "splits"}))
    with pytest.raises(DsecmodError, match="expected the keys"):
        load_manifest(tmp_path / "s")
    manifest.write_text(json.dumps({**content, "format_version": 99}))
    with pytest.raises(DsecmodError, match="version 99"):
        load_manifest(tmp_path / "s")
    with pytest.raises(DsecmodError, match="index.json: file not found"):
        load_manifest(tmp_path)


def test_truncated_shard_names_the_shard(shards: Path, tmp_path: Path) -> None:
    shutil.copytree(shards, tmp_path / "s")
    entry = shard_entries(tmp_path / "s", load_manifest(tmp_path / "s"))[1]
    data = entry.path.read_bytes()
    entry.path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DsecmodError, match=f"{entry.path}: shard is {len(data) // 2} bytes"):
        verify_shards(tmp_path / "s")
    with pytest.raises(DsecmodError, match=f"{entry.path}: shard is damaged or truncated"):
        list(iter_samples(entry.path))
    with tarfile.open(shards / entry.path.name) as tar:
        boundary = tar.getmembers()[1].offset  # cut right after the first member: tarfile alone stops quietly there
    entry.path.write_bytes(data[:boundary])
    with pytest.raises(DsecmodError, match="without the end-of-archive blocks"):
        list(iter_samples(entry.path))
    entry.path.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    with pytest.raises(DsecmodError, match="sha256 differs"):
        verify_shards(tmp_path / "s")


def test_cli(converted_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    args = ["export", "shards", str(converted_root), "--out", str(out), "--split", "synthetic", "--windows",
            "exposure", "--shard-size", "15", "--quiet"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "train" in text and "test-{000000.." in text and "exported" in text
    assert main(["export", "verify", str(out)]) == 0 and "ok:" in capsys.readouterr().out
    (out / "index.json").write_text("[]")
    assert main(["export", "verify", str(out)]) == 1
    assert "index.json: manifest holds list" in capsys.readouterr().err
    assert main(["export", "shards", str(converted_root), "--out", str(tmp_path / "x"), "--quiet"]) == 1
    assert "in no part of split 'dsec-mod'" in capsys.readouterr().err


def test_tar_members_of_exported_shards(shards: Path) -> None:
    for entry in shard_entries(shards, load_manifest(shards)):
        data = entry.path.read_bytes()
        assert list(tar_members(data)) == members_by_tarfile(data)
