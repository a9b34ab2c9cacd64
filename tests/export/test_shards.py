"""`dsecmod export shards`: clip and frame counts, frame contents read back with plain tarfile + blosc2 and with
webdataset, clips assembled from frames, byte-identical reruns and resumes, and clear errors for bad manifests and
damaged shards."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import tarfile
from pathlib import Path

import numpy as np
import pytest

from dsecmod.commands import main
from dsecmod.converted import ConvertedSequence
from dsecmod.errors import DsecmodError
from dsecmod.export.shards import ShardOptions, export_shards
from dsecmod.labels.canonical import read_labels, read_labels_or_empty, write_labels
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.shardformat.manifest import TaxonomyRecord, load_manifest, shard_entries, verify_shards
from dsecmod.shardformat.reader import FrameArrays, decode_frame, iter_clips, iter_frames
from dsecmod.shardformat.sample import clip_labels, sample_meta
from dsecmod.shardformat.tar import tar_members
from tests.shardformat.test_tar import members_by_tarfile

OPTIONS = ShardOptions(split="synthetic", shard_bytes=4_000_000)
SPLIT_OF = {"synth_day": "train", "synth_night": "test"}  # annotations/splits/synthetic.yaml


def digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def expected_keys(root: Path, clip: int, stride: int) -> dict[str, set[str]]:
    """Every clip start of every labelled sequence, by split: rows 0, S, 2S, ... with K rows left."""
    keys: dict[str, set[str]] = {}
    for name, split in SPLIT_OF.items():
        frames = ConvertedSequence.open(root / name).frames.frame
        keys.setdefault(split, set()).update(f"{name}/{f:06d}" for f in frames[: len(frames) - clip + 1 : stride])
    return keys


def all_frames(out: Path) -> list[tuple[str, FrameArrays]]:
    """(key, decoded frame) of every frame sample of every shard, in shard order."""
    manifest = load_manifest(out)
    return [
        (key, decode_frame(members, manifest.sample))
        for entry in shard_entries(out, manifest)
        for key, members in iter_frames(entry.path)
    ]


def all_clips(out: Path) -> list:
    manifest = load_manifest(out)
    return [c for entry in shard_entries(out, manifest) for c in iter_clips(entry.path, manifest.sample)]


@pytest.fixture(scope="module")
def shards(converted_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("shards")
    export_shards(converted_root, out, OPTIONS, progress=False)
    return out


def test_one_clip_per_labelled_key_frame_and_each_frame_once(shards: Path, converted_root: Path) -> None:
    manifest = load_manifest(shards)
    keys = expected_keys(converted_root, 3, 1)
    assert {k: v.samples for k, v in manifest.splits.items()} == {k: len(v) for k, v in keys.items()}
    clips = all_clips(shards)
    for split, part in manifest.splits.items():
        assert {c.key for c in clips if c.meta.split == split} == keys[split]
        assert sum(s.samples for s in part.shards) == part.samples and len(part.shards) > 1
    assert len(clips) == len({c.key for c in clips})
    assert manifest.sources["synth_night"].samples == len(keys["test"])
    assert manifest.taxonomy == TaxonomyRecord("dsec-mod", tuple(load_taxonomy("dsec-mod").classes))
    for entry, record in zip(shard_entries(shards, manifest), [r for p in manifest.splits.values() for r in p.shards]):
        frames = [key for key, _ in iter_frames(entry.path)]
        assert len(frames) == len(set(frames)) == record.frames  # each frame once in a shard
    stored = [key for key, _ in all_frames(shards)]
    n_frames = sum(ConvertedSequence.open(converted_root / name).n_frames for name in SPLIT_OF)
    shards_of = {split: len(part.shards) for split, part in manifest.splits.items()}
    assert set(stored) == {
        f"{name}/{f:06d}" for name in SPLIT_OF for f in ConvertedSequence.open(converted_root / name).frames.frame
    }
    assert len(stored) <= n_frames + 2 * sum(shards_of.values())  # a shard repeats at most the K-1 frames after it


def test_shards_are_bounded(shards: Path) -> None:
    for entry in shard_entries(shards, load_manifest(shards)):
        assert entry.bytes <= OPTIONS.shard_bytes and entry.path.stat().st_size == entry.bytes


def test_frame_sample_holds_the_converted_frame(shards: Path, converted_root: Path) -> None:
    seq = ConvertedSequence.open(converted_root / "synth_day")
    table, _ = read_labels_or_empty(seq.folder)
    manifest = load_manifest(shards)
    members = next(
        m
        for entry in shard_entries(shards, manifest)
        for key, m in iter_frames(entry.path)
        if key == "synth_day/000005"
    )
    assert sorted(members) == [
        "events_exposure.blosc2",
        "events_exposure2x.blosc2",
        "events_interval.blosc2",
        "labels.json",
        "meta.json",
        "rgb.blosc2",
    ]
    frame = decode_frame(members, manifest.sample)
    row = seq.row_of(5)
    np.testing.assert_array_equal(frame.rgb, seq.rgb(row))
    with seq.events() as f:
        for w in seq.window_names:
            np.testing.assert_array_equal(frame.events[w], f[w][row])
    labels, meta = frame.labels, frame.meta
    assert meta.frame == 5 and meta.illumination == "day" and meta.t_us == int(seq.frames.t_us[row])
    here = table[table["frame"] == 5]
    assert labels.track_ids.tolist() == here["track_id"].tolist() and labels.moving.tolist() == here["moving"].tolist()
    np.testing.assert_allclose(labels.boxes, np.stack([here[c] for c in ("x1", "y1", "x2", "y2")], 1), atol=0.006)
    assert tuple(load_taxonomy("dsec-mod").classes[i] for i in labels.class_ids) == labels.classes
    clip = next(c for c in all_clips(shards) if c.key == "synth_day/000005")
    rows = np.array([seq.row_of(f) for f in (5, 6, 7)])
    assert clip.labels == clip_labels(table, seq.frames.frame[rows], "dsec-mod")
    assert clip.meta == sample_meta(seq, "train", rows, seq.window_names) and clip.meta.frames == (5, 6, 7)
    assert clip.rgb.shape == (3, 480, 640, 3) and not clip.rgb.flags.writeable


def test_plain_tarfile_blosc2_and_json_read_it_without_dsecmod(shards: Path, converted_root: Path) -> None:
    """What a reader without this toolkit does: tarfile, blosc2, json, and index.json's shapes."""
    import blosc2

    seq = ConvertedSequence.open(converted_root / "synth_night")
    index = json.loads((shards / "index.json").read_text())
    path = shards / index["splits"]["test"]["shards"][0]["name"]
    with tarfile.open(path) as tar:
        members = {m.name: tar.extractfile(m).read() for m in tar}  # type: ignore[union-attr]
    first = "synth_night/000000"
    spec = index["sample"]["events"]["interval"]
    events = np.frombuffer(blosc2.decompress2(members[f"{first}.events_interval.blosc2"]), spec["dtype"])
    with seq.events() as f:
        np.testing.assert_array_equal(events.reshape(spec["shape"]), f["interval"][0])
    meta = json.loads(members[f"{first}.meta.json"])
    assert meta["frame"] == 0 and meta["clip"] is True
    rgb = np.frombuffer(blosc2.decompress2(members[f"{first}.rgb.blosc2"]), np.uint8)
    np.testing.assert_array_equal(rgb.reshape(index["sample"]["rgb"]["shape"]), seq.rgb(0))
    assert all(re.fullmatch(r"synth_night/\d{6}", m.split(".", 1)[0]) for m in members)  # WebDataset's key


def test_webdataset_reads_what_tarfile_reads(shards: Path) -> None:
    import webdataset as wds

    for entry in shard_entries(shards, load_manifest(shards)):
        ours = dict(iter_frames(entry.path))
        theirs = list(wds.WebDataset(str(entry.path), shardshuffle=False, empty_check=False).decode())
        assert [s["__key__"] for s in theirs] == list(ours)
        for sample in theirs[:: max(1, len(theirs) // 3)]:
            mine = ours[sample["__key__"]]
            assert sample["meta.json"] == json.loads(bytes(mine["meta.json"]))
            assert sample["labels.json"] == json.loads(bytes(mine["labels.json"]))
            assert all(sample[m] == bytes(mine[m]) for m in mine if m.endswith(".blosc2"))  # undecoded: the bytes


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
    _, members = next(iter_frames(tmp_path / "test-000000.tar"))
    assert sorted(members) == ["events_interval.blosc2", "labels.json", "meta.json", "rgb.blosc2"]
    clip = all_clips(tmp_path)[0]
    assert clip.events["interval"].shape == (2, 2, 480, 640) and list(clip.events) == ["interval"]


def test_frames_without_boxes_are_samples_and_unlabelled_sequences_are_not(
    converted_root: Path, tmp_path: Path
) -> None:
    root = tmp_path / "root"
    for name in SPLIT_OF:
        shutil.copytree(converted_root / name, root / name)
    table, meta = read_labels(root / "synth_night")
    write_labels(root / "synth_night", table[table["frame"] > 4], meta)  # frames 0..4 become labelled negatives
    (root / "synth_day" / "labels.csv").unlink()
    report = export_shards(
        root, tmp_path / "out", ShardOptions(split="synthetic", windows=("exposure",)), progress=False
    )
    keys = expected_keys(converted_root, 3, 1)
    assert report.samples == {"test": len(keys["test"])} and report.manifest is not None
    assert report.manifest.unlabelled == ("synth_day",)
    first = all_clips(tmp_path / "out")[0]
    assert first.key == "synth_night/000000" and [f.boxes.tolist() for f in first.labels.per_frame] == [[], [], []]


@pytest.mark.parametrize("image_format", ["png", "jpg", "npy"])
def test_other_image_formats(converted_root: Path, tmp_path: Path, image_format: str) -> None:
    """png: the converted file as it is; npy: the pixels; both exact. jpg: close. webdataset decodes each."""
    import webdataset as wds

    options = ShardOptions(split="synthetic", image_format=image_format, windows=("exposure",))
    report = export_shards(converted_root / "synth_night", tmp_path, options, progress=False)
    assert report.manifest is not None and report.manifest.sample["rgb"]["format"] == image_format
    seq = ConvertedSequence.open(converted_root / "synth_night")
    frames = dict(all_frames(tmp_path))
    rgb = frames["synth_night/000001"].rgb
    if image_format == "jpg":
        assert np.abs(rgb.astype(int) - seq.rgb(1)).mean() < 3
    else:
        np.testing.assert_array_equal(rgb, seq.rgb(1))
    if image_format == "png":
        _, members = next(iter_frames(sorted(tmp_path.glob("test-*.tar"))[0]))
        assert bytes(members["rgb.png"]) == seq.rgb_path(0).read_bytes()
    first = next(
        iter(wds.WebDataset(str(tmp_path / "test-000000.tar"), shardshuffle=False, empty_check=False).decode("rgb8"))
    )
    decoded = first[f"rgb.{image_format}"]
    assert decoded.shape == (480, 640, 3) and (image_format == "jpg" or np.array_equal(decoded, seq.rgb(0)))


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
        list(iter_frames(entry.path))
    with tarfile.open(shards / entry.path.name) as tar:
        boundary = tar.getmembers()[1].offset  # cut right after the first member: tarfile alone stops quietly there
    entry.path.write_bytes(data[:boundary])
    with pytest.raises(DsecmodError, match="without the end-of-archive blocks"):
        list(iter_frames(entry.path))
    entry.path.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    with pytest.raises(DsecmodError, match="sha256 differs"):
        verify_shards(tmp_path / "s")


def test_cli(converted_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    args = [
        "export",
        "shards",
        str(converted_root),
        "--out",
        str(out),
        "--split",
        "synthetic",
        "--windows",
        "exposure",
        "--shard-size",
        "15",
        "--quiet",
    ]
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
