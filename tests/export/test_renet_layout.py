"""`dsecmod export renet`: the folders and file numbering RENet's training code reads, event images drawn from
the right windows, and a DSEC-GT.pkl that round-trips through `dsecmod labels import --from renet-pkl`."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from dsecmod.commands import main
from dsecmod.converted import ConvertedSequence
from dsecmod.dsec.images import read_rgb
from dsecmod.errors import DsecmodError
from dsecmod.events.representations import RenetImage, renet_image_from_counts
from dsecmod.export.renet_layout import EVENT_DIRS, PICKLE, RGB_DIR, event_image, export_renet, window_order
from dsecmod.labels.canonical import read_labels_or_empty
from dsecmod.labels.collection import load_label_sets
from dsecmod.labels.formats.renet_pkl import load_pickle
from dsecmod.labels.split import load_split


@pytest.fixture(scope="module")
def layout(converted_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("renet")
    export_renet(converted_root, out, "synthetic", progress=False)
    return out


def test_folders_and_numbering(layout: Path, converted_root: Path) -> None:
    assert sorted(p.name for p in layout.iterdir() if not p.name.startswith(".")) == sorted(
        [RGB_DIR, *EVENT_DIRS, PICKLE]
    )
    for name in ("synth_day", "synth_night"):
        seq = ConvertedSequence.open(converted_root / name)
        expected = [f"{f + 1:06d}.png" for f in seq.frames.frame]
        assert expected[0] == "000001.png"
        for folder in (RGB_DIR, *EVENT_DIRS):
            assert sorted(p.name for p in (layout / folder / name).iterdir()) == expected
        assert (layout / RGB_DIR / name / "000004.png").read_bytes() == seq.rgb_path(3).read_bytes()


def test_event_images_from_shortest_to_longest(layout: Path, converted_root: Path) -> None:
    seq = ConvertedSequence.open(converted_root / "synth_day")
    assert window_order(seq) == ("exposure", "exposure2x", "interval")
    inked = []
    with seq.events() as f:
        for folder, window in zip(EVENT_DIRS, window_order(seq)):
            image = read_rgb(layout / folder / "synth_day" / "000008.png")
            assert image.shape == (480, 640, 3) and image.dtype == np.uint8
            np.testing.assert_array_equal(image, renet_image_from_counts(f[window][7]).transpose(1, 2, 0))
            inked.append(int((image < 255).any(axis=2).sum()))
    assert inked[0] < inked[1] < inked[2]  # nested windows: the longer, the more pixels with events


def test_renet_image_conversions_are_copied() -> None:
    tensor = np.random.default_rng(0).integers(0, 256, (3, 480, 640), dtype=np.uint8)
    np.testing.assert_array_equal(event_image(tensor, RenetImage), tensor.transpose(1, 2, 0))


def test_pickle_round_trips_through_labels_import(layout: Path, converted_root: Path, tmp_path: Path) -> None:
    content = load_pickle(layout / PICKLE)
    assert content["labels"] == ["Moving"]
    assert content["train_videos"] == [["synth_day"]] and content["test_videos"] == [["synth_night"]]
    assert main(["labels", "import", "--from", "renet-pkl", str(layout / PICKLE), "--out", str(tmp_path)]) == 0
    imported = load_label_sets(tmp_path)
    assert yaml.safe_load((tmp_path / "split.yaml").read_text()) == {"train": ["synth_day"], "test": ["synth_night"]}
    for name in ("synth_day", "synth_night"):
        seq = ConvertedSequence.open(converted_root / name)
        table, _ = read_labels_or_empty(seq.folder)
        moving = table[table["moving"] == 1]
        back = imported[name].table
        assert content["nframes"][name] == seq.n_frames and imported[name].meta.n_frames == seq.n_frames
        assert content["resolution"][name] == (480, 640) and set(back["class"]) == {"Moving"}
        key = ("frame", "x1", "y1", "x2", "y2")
        ours = np.sort(np.array([tuple(r[k] for k in key) for r in moving]), axis=0)
        theirs = np.sort(np.array([tuple(r[k] for k in key) for r in back]), axis=0)
        np.testing.assert_allclose(theirs, ours)


def test_rerun_keeps_the_files(layout: Path, converted_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "again"
    export_renet(converted_root / "synth_night", out, "synthetic", progress=False)
    png = out / EVENT_DIRS[1] / "synth_night" / "000002.png"
    stamp = png.stat().st_mtime_ns
    png_missing = out / RGB_DIR / "synth_night" / "000003.png"
    png_missing.unlink()
    export_renet(converted_root / "synth_night", out, "synthetic", progress=False)
    assert (
        png.stat().st_mtime_ns == stamp
        and png_missing.read_bytes() == (layout / RGB_DIR / "synth_night" / "000003.png").read_bytes()
    )
    swapped = ("interval", "exposure2x", "exposure")  # another run key: nothing of the old one is kept
    export_renet(converted_root / "synth_night", out, "synthetic", windows=swapped, progress=False)
    np.testing.assert_array_equal(
        read_rgb(out / EVENT_DIRS[0] / "synth_night" / "000002.png"),
        read_rgb(layout / EVENT_DIRS[2] / "synth_night" / "000002.png"),
    )


def test_bad_windows_and_splits(converted_root: Path, tmp_path: Path) -> None:
    with pytest.raises(DsecmodError, match="needs 3 windows.*--windows gave exposure, interval"):
        export_renet(converted_root, tmp_path, "synthetic", windows=("exposure", "interval"), progress=False)
    with pytest.raises(DsecmodError, match="in no part of split 'dsec-mod'"):
        export_renet(converted_root, tmp_path, progress=False)
    split = tmp_path / "split.yaml"
    split.write_text("name: mine\ntrain: [synth_night]\n")
    report = export_renet(converted_root / "synth_night", tmp_path / "mine", str(split), progress=False)
    assert (
        report.sequences == {"synth_night": "train"}
        and cv2.imread(str(tmp_path / "mine" / EVENT_DIRS[0] / "synth_night" / "000001.png")) is not None
    )
    for text, problem in (
        ("- a\n- b\n", "split file must be a mapping"),
        ("train: 5\n", "split is malformed"),
        ("train: [a\n", "split file is not valid YAML"),
        ("patterns: [{match: x}]\n", "split is malformed"),
    ):
        split.write_text(text)
        load_split.cache_clear()
        with pytest.raises(DsecmodError, match=f"{split}: {problem}"):
            export_renet(converted_root, tmp_path / "bad", str(split), progress=False)
