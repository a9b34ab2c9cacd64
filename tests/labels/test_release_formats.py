"""The DSEC-MOD release pickle and DSEC-Detection tracks.npy, on the real files."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dsecmod.dsec.frames import write_timestamps
from dsecmod.errors import DsecmodError
from dsecmod.labels.collection import load_label_sets, write_label_sets
from dsecmod.labels.formats import dsec_det, renet_pkl
from dsecmod.labels.split import load_split
from dsecmod.labels.stats import label_stats


@pytest.fixture(scope="module")
def release(realdata: Path) -> Path:
    return realdata / "renet/DSEC-GT.pkl"


def test_round_trip_reproduces_the_release_exactly(release: Path, tmp_path: Path) -> None:
    """renet-pkl -> canonical labels.csv on disk -> renet-pkl: same keys, sequences, tubes, boxes, splits."""
    imported = renet_pkl.read(release)
    write_label_sets(tmp_path / "labels", imported.sets)
    again = load_label_sets(tmp_path / "labels")
    out = tmp_path / "DSEC-GT.pkl"
    (tmp_path / "split.yaml").write_text(yaml.safe_dump(imported.splits, sort_keys=False))
    renet_pkl.write(again, out, load_split(str(tmp_path / "split.yaml")))
    original, written = renet_pkl.load_pickle(release), renet_pkl.load_pickle(out)
    assert sorted(original) == sorted(written)
    assert original["labels"] == written["labels"] == ["Moving"]
    assert original["train_videos"] == written["train_videos"] and original["test_videos"] == written["test_videos"]
    assert original["nframes"] == written["nframes"]
    assert {k: tuple(v) for k, v in original["resolution"].items()} == written["resolution"]
    assert sorted(original["gttubes"]) == sorted(written["gttubes"])
    for seq, tubes in original["gttubes"].items():
        assert list(tubes) == list(written["gttubes"][seq]) == [0]
        a, b = tubes[0], written["gttubes"][seq][0]
        assert len(a) == len(b)
        for ta, tb in zip(a, b):
            assert ta.dtype == tb.dtype == np.float32
            np.testing.assert_array_equal(ta, tb)


def release_loader_accepts(path: Path) -> dict:
    """What the paper's dataset class asserts of DSEC-GT.pkl before it reads a frame (facts of its loader, not its
    code): every sequence in exactly one of train_videos[0] / test_videos[0], nframes for each."""
    with path.open("rb") as f:
        content = pickle.load(f, encoding="iso-8859-1")
    train, test = content["train_videos"][0], content["test_videos"][0]
    assert len(train) + len(test) == len(content["nframes"]) == len(content["gttubes"])
    assert set(train) | set(test) == set(content["nframes"]) and not set(train) & set(test)
    return content


def test_export_places_every_sequence_in_train_or_test(tmp_path: Path) -> None:
    """`labels export --to renet-pkl --split synthetic`: both synthetic sequences placed (the pickle the paper's
    loader takes); without a split that names them it is an error naming them, and no file is written."""
    from dsecmod.commands import main
    from dsecmod.labels.canonical import LABEL_DTYPE, LabelsMeta
    from dsecmod.labels.collection import LabelSet

    rows = np.array([(f, 0, 1, "Moving", 10, 10, 50, 50, 1) for f in range(20)], LABEL_DTYPE)
    sets = {
        n: LabelSet(n, rows, LabelsMeta(n, "test", taxonomy="moving", n_frames=20))
        for n in ("synth_day_train", "synth_night_test")
    }
    write_label_sets(tmp_path / "labels", sets)
    out = tmp_path / "gt.pkl"
    assert (
        main(
            [
                "labels",
                "export",
                "--to",
                "renet-pkl",
                str(tmp_path / "labels"),
                "--out",
                str(out),
                "--split",
                "synthetic",
            ]
        )
        == 0
    )
    content = release_loader_accepts(out)
    assert content["train_videos"] == [["synth_day_train"]] and content["test_videos"] == [["synth_night_test"]]
    refused = tmp_path / "refused.pkl"
    with pytest.raises(
        DsecmodError,
        match=r"2 sequences are in neither train nor test of split 'dsec-mod': "
        r"synth_day_train \(in no part\), synth_night_test",
    ):
        renet_pkl.write(load_label_sets(tmp_path / "labels"), refused)
    assert not refused.exists()
    assert main(["labels", "export", "--to", "renet-pkl", str(tmp_path / "labels"), "--out", str(refused)]) == 1
    assert not refused.exists()


def test_release_figures(release: Path) -> None:
    report = label_stats(renet_pkl.read(release).sets, load_split("dsec-mod"))
    assert (report["all"]["sequences"], report["all"]["frames"], report["all"]["tracks"], report["all"]["boxes"]) == (
        16,
        13_314,
        698,
        54_068,
    )
    assert report["splits"]["train"]["frames"] == 10_495 and report["splits"]["test"]["frames"] == 2_819
    assert report["splits"]["train"]["tracks"] == 576 and report["splits"]["test"]["tracks"] == 122
    assert report["splits"]["train"]["boxes"] == 44_262 and report["splits"]["test"]["boxes"] == 9_806
    assert report["all"]["track_length"][0] == 15 and report["all"]["track_length"][2] == 975
    assert report["all"]["objects_per_frame"][1] == 10
    split = load_split("dsec-mod")
    for name, s in report["sequences"].items():
        assert s["frames"] == split.frames[name] and s["tracks"] == split.tubes[name]


class Exploit:
    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (print, ("this must never run",))


def test_hostile_pickle_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({"labels": ["Moving"], "gttubes": Exploit()}, protocol=3))
    with pytest.raises(DsecmodError, match="refused to unpickle: global 'builtins.print'") as info:
        renet_pkl.load_pickle(path)
    assert str(path) in str(info.value)
    assert "must never run" not in capsys.readouterr().out


@pytest.mark.parametrize(
    "data, message",
    [
        (b"not a pickle", "not a readable pickle"),
        (pickle.dumps([1, 2, 3], protocol=3), "expected the keys"),
        (pickle.dumps({"labels": []}, protocol=3)[:-5], "not a readable pickle"),
    ],
)
def test_malformed_pickles(tmp_path: Path, data: bytes, message: str) -> None:
    path = tmp_path / "bad.pkl"
    path.write_bytes(data)
    with pytest.raises(DsecmodError, match=message):
        renet_pkl.load_pickle(path)


def test_pickle_with_the_keys_but_not_the_content(tmp_path: Path) -> None:
    path = tmp_path / "odd.pkl"
    path.write_bytes(
        pickle.dumps(
            {
                "labels": ["Moving"],
                "gttubes": {"s": [1, 2]},
                "nframes": {},
                "resolution": {},
                "train_videos": [[]],
                "test_videos": [[]],
            },
            protocol=3,
        )
    )
    with pytest.raises(DsecmodError, match="not the release's") as info:
        renet_pkl.read(path)
    assert str(path) in str(info.value)


@pytest.fixture(scope="module")
def interlaken(realdata: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The real interlaken_00_c as far as it is here: calibration, exposures, and its image timestamps (DSEC's
    images/timestamps.txt is not here, but every one of its 537 frames carries a box, so tracks.npy names them)."""
    src = realdata / "dsec/interlaken_00_c"
    seq = tmp_path_factory.mktemp("real") / "interlaken_00_c"
    (seq / "calibration").mkdir(parents=True)
    shutil.copy(src / "cam_to_cam.yaml", seq / "calibration/cam_to_cam.yaml")
    shutil.copy(src / "interlaken_00_c_image_exposure_timestamps_left.txt", seq)
    write_timestamps(seq / "interlaken_00_c_image_timestamps.txt", np.unique(np.load(src / "tracks.npy")["t"]))
    return seq


def test_dsec_detection_boxes_come_through(realdata: Path, interlaken: Path) -> None:
    tracks = np.load(realdata / "dsec/interlaken_00_c/tracks.npy")
    result = dsec_det.read(realdata / "dsec/interlaken_00_c/tracks.npy", str(interlaken))
    table = result.sets["interlaken_00_c"].table
    outside = [w for w in result.warnings if "wholly outside" in w]
    n_outside = int(outside[0].split()[0]) if outside else 0
    assert len(table) + n_outside == len(tracks) == 934  # every box imported or named in a warning
    assert len(table) >= 920
    assert set(table["class"]) <= {"pedestrian", "cyclist", "car", "bus", "truck", "motorcyclist", "train"}
    assert np.all((table["x1"] >= 0) & (table["x2"] <= 640) & (table["y1"] >= 0) & (table["y2"] <= 480))
    assert np.all(table["x2"] > table["x1"])
    timestamps = np.unique(tracks["t"])
    np.testing.assert_array_equal(table["t_us"], timestamps[table["frame"]])
    assert any("moving=1" in w for w in result.warnings) and any("class_confidence" in w for w in result.warnings)


def test_dsec_detection_errors(realdata: Path, interlaken: Path, tmp_path: Path) -> None:
    src = realdata / "dsec/interlaken_00_c/tracks.npy"
    with pytest.raises(DsecmodError, match="--sequence"):
        dsec_det.read(src, None)
    tracks = np.load(src)
    tracks["t"][5] += 1
    shifted = tmp_path / "tracks.npy"
    np.save(shifted, tracks)
    with pytest.raises(DsecmodError, match="no image's"):
        dsec_det.read(shifted, str(interlaken))
    np.save(shifted, np.zeros(3))
    with pytest.raises(DsecmodError, match="lacks the fields"):
        dsec_det.read(shifted, str(interlaken))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=400))
def test_fuzzed_release_pickles_fail_clearly(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "fuzz.pkl"
    path.write_bytes(data)
    with pytest.raises(DsecmodError) as info:  # never another exception, never code run
        renet_pkl.read(path)
    assert str(path) in str(info.value)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=300))
def test_fuzzed_tracks_files_fail_clearly(tmp_path: Path, interlaken: Path, data: bytes) -> None:
    path = tmp_path / "tracks.npy"
    path.write_bytes(b"\x93NUMPY" + data if data[:1] == b"\x00" else data)
    with pytest.raises(DsecmodError) as info:
        dsec_det.read(path, str(interlaken))
    assert str(path) in str(info.value)


def test_illumination_where_known(synth_night: Path) -> None:
    from dsecmod.dsec.illumination import sequence_illumination

    assert sequence_illumination("synth_night", synth_night) == "night"
    assert sequence_illumination("zurich_city_09_b") is None  # unpublished, so not guessed
