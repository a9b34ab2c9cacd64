"""COCO, CVAT for video and MOT: round trips keep every field a format holds and warn about the rest, CVAT's
interpolation, and malformed files raise a DsecmodError naming the file, never another exception or a lost box."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dsecmod.errors import DsecmodError
from dsecmod.labels.canonical import LabelsMeta, empty_labels, sort_labels
from dsecmod.labels.collection import ImportResult, LabelSet, load_label_sets, write_label_sets
from dsecmod.labels.formats import coco, cvat, mot
from dsecmod.labels.formats.common import Written
from dsecmod.labels.taxonomy import load_taxonomy

TAX = load_taxonomy("dsec-mod")
N = 40  # frames of each synthetic sequence
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def make_sets(seed: int = 0) -> tuple[dict[str, LabelSet], dict[str, np.ndarray]]:
    """Two sequences of random tracks (every class, gaps, both moving flags, a track that changes class and one that
    lasts to the last frame), boxes on the canonical two-decimal grid; seq_a knows its frame count, seq_b not."""
    rng = np.random.default_rng(seed)
    sets, stamps = {}, {}
    for s, name in enumerate(("seq_a", "seq_b")):
        stamps[name] = 50_000_000_000 + np.cumsum(rng.integers(49_000, 51_000, N))
        parts = []
        for k in range(11):
            start = 0 if k == 0 else int(rng.integers(0, N - 12))
            frames = np.arange(start, N if k == 0 else int(rng.integers(start + 8, N)))
            gap = int(rng.integers(2, 5))
            frames = np.delete(frames, np.arange(gap, gap + int(rng.integers(1, 4))))  # a gap of 1-3 frames
            part = empty_labels(len(frames))
            part["frame"], part["t_us"], part["track_id"] = frames, stamps[name][frames], 100 * s + k + 1
            part["class"] = TAX.classes[k % len(TAX.classes)]
            if k == 9:  # a truck that the labels call a bus from its fifth box on
                part["class"][4:] = "bus"
            part["moving"] = rng.integers(0, 2) if k != 10 else np.arange(len(frames)) < 3  # k=10 stops moving
            xy = rng.uniform(-20, 560, 2) + np.cumsum(rng.normal(0, 3, (len(frames), 2)), axis=0)
            size = rng.uniform(1, 80, 2) + np.cumsum(rng.normal(0, 0.5, (len(frames), 2)), axis=0).clip(-0.9)
            part["x1"], part["y1"] = np.round(xy, 2).T
            part["x2"], part["y2"] = np.round(xy + size, 2).T
            parts.append(part)
        meta = LabelsMeta(sequence=name, source=f"test seed={seed}", n_frames=N if s == 0 else None)
        sets[name] = LabelSet(name, sort_labels(np.concatenate(parts)), meta)
    return sets, stamps


def boxes_of(sets: dict[str, LabelSet]) -> int:
    return sum(len(s.table) for s in sets.values())


def assert_same_boxes(got: dict[str, LabelSet], want: dict[str, LabelSet], tol: float, t_us: bool = True) -> None:
    """Same sequences, frames, tracks, classes and moving flags; corners within `tol` px; t_us equal or 0."""
    assert sorted(got) == sorted(want)
    for name in want:
        a, b = sort_labels(got[name].table), sort_labels(want[name].table)
        assert len(a) == len(b), name
        for field in ("frame", "track_id", "class", "moving"):
            np.testing.assert_array_equal(a[field], b[field], err_msg=f"{name} {field}")
        np.testing.assert_array_equal(a["t_us"], b["t_us"] if t_us else 0)
        for field in ("x1", "y1", "x2", "y2"):
            assert np.abs(a[field].astype(np.float64) - b[field]).max() <= tol, f"{name} {field}"
        assert got[name].meta.taxonomy == "dsec-mod"


# --- round trips -----------------------------------------------------------------------------------------------------


def test_factory_covers_what_the_round_trips_must_keep() -> None:
    sets, _ = make_sets()
    for s in sets.values():
        t = s.table
        assert set(t["class"]) == set(TAX.classes) and set(t["moving"]) == {0, 1}
        assert (t["x2"] > t["x1"]).all() and (t["y2"] > t["y1"]).all()
        one = t[t["track_id"] == t["track_id"][0]]
        assert (np.diff(one["frame"]) > 1).any()  # gaps
    assert sets["seq_a"].table["frame"].max() == N - 1


def test_coco_round_trip_keeps_every_field(tmp_path: Path) -> None:
    sets, _ = make_sets(1)
    out = tmp_path / "coco" / "labels.json"
    assert coco.write(sets, out) == Written(sum(len(s.table) for s in sets.values()), [])
    result = coco.read(out)
    assert result.warnings == []
    assert_same_boxes(result.sets, sets, tol=1e-2)
    for name, s in sets.items():
        assert result.sets[name].meta == s.meta
    doc = json.loads(out.read_text())
    images = doc["images"]
    assert len({i["id"] for i in images}) == len(images)
    a = [i for i in images if i["sequence"] == "seq_a"]
    assert [i["file_name"] for i in a] == [f"seq_a/rgb/{f:06d}.png" for f in range(N)]  # all frames, also empty ones
    labelled_b = np.unique(sets["seq_b"].table["frame"])
    assert len(images) - len(a) == len(labelled_b)  # seq_b: only frames with boxes
    assert all(
        ("t_us" in i) == (int(i["file_name"][-10:-4]) in set(sets[i["sequence"]].table["frame"].tolist()))
        for i in images
    )
    assert doc["categories"] == [
        {"id": i + 1, "name": c, "supercategory": "moving-object"} for i, c in enumerate(TAX.classes)
    ]
    ann = doc["annotations"][0]
    assert ann["iscrowd"] == 0 and set(ann["attributes"]) == {"track_id", "moving"}
    assert ann["area"] == pytest.approx(ann["bbox"][2] * ann["bbox"][3], abs=0.01)
    assert len(doc["annotations"]) == boxes_of(sets)


def test_writers_take_the_frame_count_from_labels_yaml(tmp_path: Path) -> None:
    """Sets loaded from disk carry n_frames in labels.yaml: the writers use it."""
    sets, _ = make_sets()
    write_label_sets(tmp_path / "labels", sets)
    loaded = load_label_sets(tmp_path / "labels")
    assert loaded["seq_a"].meta.n_frames == N
    coco.write(loaded, tmp_path / "c.json")
    images = json.loads((tmp_path / "c.json").read_text())["images"]
    assert sum(i["sequence"] == "seq_a" for i in images) == N
    cvat.write(loaded, tmp_path / "cvat")
    assert ET.parse(tmp_path / "cvat" / "seq_a.xml").getroot().findtext("meta/task/size") == str(N)


def test_coco_of_one_sequence_names_frames_as_the_converted_layout(tmp_path: Path) -> None:
    sets, _ = make_sets()
    one = {"seq_a": sets["seq_a"]}
    coco.write(one, tmp_path / "a.json")
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["images"][3]["file_name"] == "rgb/000003.png"
    assert_same_boxes(coco.read(tmp_path / "a.json").sets, one, tol=1e-2)


def test_plain_coco_is_imported_with_warnings_for_what_it_lacks(tmp_path: Path) -> None:
    path = tmp_path / "drive_3.json"
    path.write_text(
        json.dumps(
            {
                "images": [
                    {"id": 7, "file_name": "frames/frame_000012.jpg", "width": 1280, "height": 720},
                    {"id": 8, "file_name": "frames/frame_000013.jpg", "width": 1280, "height": 720},
                ],
                "categories": [{"id": 3, "name": "pedestrian"}, {"id": 1, "name": "car"}, {"id": 9, "name": "kite"}],
                "annotations": [
                    {"id": 11, "image_id": 7, "category_id": 1, "bbox": [10, 20, 30.5, 40]},
                    {
                        "id": 12,
                        "image_id": 8,
                        "category_id": 3,
                        "bbox": [1, 2, 3, 4],
                        "iscrowd": 1,
                        "segmentation": [[1, 2, 3, 4, 5, 6]],
                        "attributes": {"track_id": 5, "moving": False},
                    },
                ],
            }
        )
    )
    result = coco.read(path)
    s = result.sets["drive_3"]  # the file's stem
    t = s.table
    assert t["frame"].tolist() == [12, 13] and t["class"].tolist() == ["car", "pedestrian"]
    assert t["track_id"].tolist() == [11, 5] and t["moving"].tolist() == [1, 0] and t["t_us"].tolist() == [0, 0]
    assert (t["x2"][0], t["y2"][0]) == (40.5, 60.0)
    assert (s.meta.image_width, s.meta.image_height, s.meta.n_frames) == (1280, 720, None)
    text = "\n".join(result.warnings)
    for words in (
        "track_id = the annotation id",
        "moving = 1",
        "t_us = 0",
        "iscrowd",
        "segmentation",
        "no info.dsecmod",
    ):
        assert words in text
    assert list(coco.read(path, sequence="zurich_city_09_b").sets) == ["zurich_city_09_b"]


def test_cvat_round_trip_keeps_boxes_tracks_and_flags(tmp_path: Path) -> None:
    sets, stamps = make_sets(2)
    written = cvat.write(sets, tmp_path / "cvat")
    warnings = written.warnings
    assert written.boxes == sum(len(s.table) for s in sets.values())
    assert any("t_us" in w for w in warnings) and any("frame count unknown for seq_b" in w for w in warnings)
    assert sorted(p.name for p in (tmp_path / "cvat").iterdir()) == ["seq_a.xml", "seq_b.xml"]
    result = cvat.read(tmp_path / "cvat", timestamps=stamps)
    assert result.warnings == []
    assert_same_boxes(result.sets, sets, tol=1e-2)
    assert result.sets["seq_a"].meta.n_frames == N
    assert result.sets["seq_b"].meta.n_frames == sets["seq_b"].table["frame"].max() + 1  # the task's size
    assert result.sets["seq_a"].meta.source == sets["seq_a"].meta.source
    unstamped = cvat.read(tmp_path / "cvat")
    assert_same_boxes(unstamped.sets, sets, tol=1e-2, t_us=False)
    assert any("t_us = 0 for seq_a, seq_b" in w for w in unstamped.warnings)


def test_cvat_writes_keyframes_and_outside_boxes_as_cvat_does(tmp_path: Path) -> None:
    t = empty_labels(4)
    t["frame"], t["track_id"], t["class"], t["moving"] = [0, 1, 4, 9], 7, "car", [1, 1, 0, 0]
    t["x1"], t["y1"], t["x2"], t["y2"] = 1, 2, 3, 4
    cvat.write({"s": LabelSet("s", t, LabelsMeta("s", "test", n_frames=10))}, tmp_path / "s.xml")
    root = ET.parse(tmp_path / "s.xml").getroot()
    assert root.findtext("version") == "1.1" and root.findtext("meta/task/size") == "10"
    assert [label.findtext("name") for label in root.iter("label")] == list(TAX.classes)
    (track,) = root.findall("track")
    shapes = [(b.get("frame"), b.get("outside"), b.get("keyframe")) for b in track.findall("box")]
    # outside on the first missing frame of each gap; none after frame 9, the task's last
    assert shapes == [
        ("0", "0", "1"),
        ("1", "0", "1"),
        ("2", "1", "1"),
        ("4", "0", "1"),
        ("5", "1", "1"),
        ("9", "0", "1"),
    ]
    assert track.findtext("box/attribute[@name='track_id']") == "7"


CVAT_INTERPOLATION = """<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta><task><name>drive</name><size>20</size></task></meta>
  <track id="0" label="car">
    <box frame="0" outside="0" occluded="0" keyframe="1" xtl="0" ytl="10" xbr="20" ybr="30">
      <attribute name="moving">false</attribute></box>
    <box frame="10" outside="0" occluded="0" keyframe="1" xtl="100" ytl="10" xbr="140" ybr="50">
      <attribute name="moving">true</attribute></box>
    <box frame="12" outside="1" occluded="0" keyframe="1" xtl="100" ytl="10" xbr="140" ybr="50"/>
  </track>
  <track id="4" label="bus">
    <box frame="15" outside="0" occluded="1" keyframe="1" xtl="1" ytl="2" xbr="3" ybr="4"/>
  </track>
  <track id="5" label="car"><polygon frame="3" outside="0" points="1,2;3,4;5,1"/></track>
  <tag frame="2" label="car"/>
</annotations>
"""


def test_cvat_interpolates_between_keyframes_and_outside_stops_the_track(tmp_path: Path) -> None:
    path = tmp_path / "annotations.xml"
    path.write_text(CVAT_INTERPOLATION)
    result = cvat.read(path)
    s = result.sets["drive"]  # the task's name
    t = s.table
    car, bus = t[t["class"] == "car"], t[t["class"] == "bus"]
    assert car["frame"].tolist() == list(range(12))  # 0..9 interpolated, 10 and 11 hold, 12 is outside
    f = np.arange(11)
    np.testing.assert_allclose(car["x1"][:11], 10 * f, atol=1e-4)
    np.testing.assert_allclose(car["x2"][:11], 20 + 12 * f, atol=1e-4)
    np.testing.assert_allclose(car["y2"][:11], 30 + 2 * f, atol=1e-4)
    assert car["y1"].tolist() == [10] * 12 and car["x1"][11] == 100
    assert car["moving"].tolist() == [0] * 10 + [1, 1]  # interpolated frames take the earlier keyframe's
    assert (car["track_id"] == 1).all()  # CVAT id 0 + 1
    assert bus["frame"].tolist() == list(range(15, 20)) and (bus["track_id"] == 5).all()  # to the task's end
    assert s.meta.n_frames == 20
    text = "\n".join(result.warnings)
    for words in (
        "4 boxes without a track_id attribute",
        "2 boxes without a moving attribute",
        "1 boxes occluded",
        "1 <polygon> shapes ignored",
        "1 <tag> elements ignored",
    ):
        assert words in text


def test_mot_round_trip_keeps_boxes_ids_classes_and_moving(tmp_path: Path) -> None:
    sets, stamps = make_sets(3)
    written = mot.write(sets, tmp_path / "mot")
    warnings = written.warnings
    assert written.boxes == sum(len(s.table) for s in sets.values())
    text = "\n".join(warnings)
    assert "1=car, 2=truck" in text and "8=others" in text and "t_us" in text and "frame count" in text
    assert sorted(p.name for p in (tmp_path / "mot").iterdir()) == ["labels.txt", "seq_a.txt", "seq_b.txt"]
    assert (tmp_path / "mot" / "labels.txt").read_text().splitlines() == list(TAX.classes)
    first = (tmp_path / "mot" / "seq_a.txt").read_text().splitlines()[0].split(",")
    row = sort_labels(sets["seq_a"].table)[0]
    assert first[0] == str(row["frame"] + 1) and first[6] == str(row["moving"])  # 1-based, conf = moving
    assert first[7] == str(TAX.class_id(str(row["class"])) + 1) and first[8] == "1"
    result = mot.read(tmp_path / "mot", timestamps=stamps)
    assert result.warnings == []
    assert_same_boxes(result.sets, sets, tol=1e-2)
    assert result.sets["seq_b"].meta.n_frames == N  # from the timestamps
    unstamped = mot.read(tmp_path / "mot")
    assert_same_boxes(unstamped.sets, sets, tol=1e-2, t_us=False)
    assert any("t_us = 0" in w for w in unstamped.warnings)


def test_mot_one_file_and_the_mot_challenge_layout(tmp_path: Path) -> None:
    sets, _ = make_sets()
    with pytest.raises(DsecmodError, match="one sequence"):
        mot.write(sets, tmp_path / "both.txt")
    gt = tmp_path / "MOT17-02" / "gt" / "gt.txt"
    mot.write({"seq_a": sets["seq_a"]}, gt)
    assert list(mot.read(gt).sets) == ["MOT17-02"]
    assert list(mot.read(tmp_path).sets) == ["MOT17-02"]
    assert list(mot.read(gt, sequence="other").sets) == ["other"]


def test_mot_variants_warn_for_what_they_cannot_say(tmp_path: Path) -> None:
    ten = tmp_path / "det.txt"
    ten.write_text("1,-1,10,20,30,40,0.87,-1,-1,-1\n2,3,10,20,30,40,1,5.5,1.2,-1\n")
    result = mot.read(ten)
    t = result.sets["det"].table
    assert t["class"].tolist() == ["car", "car"] and t["moving"].tolist() == [1, 1] and t["frame"].tolist() == [0, 1]
    text = "\n".join(result.warnings)
    assert "carry no class" in text and "a score, not the moving flag" in text and "world coordinates" in text
    nine = tmp_path / "gt.txt"
    nine.write_text("\n3,1,1,1,5,5,0,8,0.25\r\n\n")
    result = mot.read(nine, taxonomy="dsec-mod")  # no labels.txt: the ids are the named taxonomy's
    t = result.sets["gt"].table
    assert (t["frame"][0], t["class"][0], t["moving"][0], t["x2"][0]) == (2, "others", 0, 6)
    assert any("visibility" in w for w in result.warnings)


def test_mot_class_ids_are_what_labels_txt_declares(tmp_path: Path) -> None:
    """A MOT file of another tool (datumaro: SEQ/gt/gt.txt and its own label order in SEQ/gt/labels.txt) is read
    through its labels.txt; without one, an id means nothing and the read is refused unless the taxonomy is named."""
    gt = tmp_path / "seq_x" / "gt" / "gt.txt"
    gt.parent.mkdir(parents=True)
    gt.write_text("1,1,10,20,30,40,1,1,1\n1,2,50,20,30,40,0,2,1\n2,1,12,20,30,40,1,1,1\n")
    with pytest.raises(DsecmodError, match="no labels.txt beside the file") as refused:
        mot.read(gt)
    assert refused.value.path == gt and "--taxonomy" in refused.value.fix
    (gt.parent / "labels.txt").write_text("truck\ncar\n")  # datumaro's order, not dsec-mod's (car, truck, ...)
    table = mot.read(gt).sets["seq_x"].table
    assert sorted(zip(table["track_id"].tolist(), table["class"].tolist())) == [(1, "truck"), (1, "truck"), (2, "car")]
    (gt.parent / "labels.txt").write_text("truck\nsailboat\n")
    with pytest.raises(DsecmodError, match="sailboat") as unknown:
        mot.read(gt)
    assert unknown.value.path == gt.parent / "labels.txt"
    (gt.parent / "labels.txt").write_text("truck\n")  # id 2 has no name
    with pytest.raises(DsecmodError, match="class must be 1..1"):
        mot.read(gt)


# --- malformed input -------------------------------------------------------------------------------------------------

COCO_OK = {
    "images": [{"id": 1, "file_name": "rgb/000000.png", "width": 640, "height": 480}],
    "categories": [{"id": 1, "name": "car"}],
    "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [1, 2, 3, 4]}],
}


def _coco(**change: object) -> str:
    doc = json.loads(json.dumps(COCO_OK))
    for key, value in change.items():
        part, field = key.split("__")
        doc[part][0][field] = value
    return json.dumps(doc)


def _cvat(box: str = 'frame="0" xtl="1" ytl="2" xbr="3" ybr="4"', label: str = "car", size: str = "5") -> str:
    return (
        f"<annotations><version>1.1</version><meta><task><size>{size}</size></task></meta>"
        f'<track id="0" label="{label}"><box {box}/></track></annotations>'
    )


def mot_dsec_mod(path: str | Path) -> ImportResult:
    """MOT read with the taxonomy named: class ids read as dsec-mod's index + 1."""
    return mot.read(path, taxonomy="dsec-mod")


mot_dsec_mod.__module__ = mot.__name__  # its cases are named after the format

MALFORMED: list[tuple[Callable[..., ImportResult], str, str | bytes, str]] = [
    (coco.read, "x.json", '{"images": [{"id": 1', "not valid JSON (line 1"),
    (coco.read, "x.json", "[1, 2]", "must be a JSON object"),
    (
        coco.read,
        "x.json",
        json.dumps({**COCO_OK, "annotations": COCO_OK["annotations"] * 2}),
        "annotation id 1 is there twice",
    ),
    (coco.read, "x.json", _coco(annotations__bbox=[1, 2, -3, 4]), "width and height > 0"),
    (coco.read, "x.json", _coco(annotations__bbox=[1, 2, 3]), "bbox must be"),
    (coco.read, "x.json", _coco(annotations__bbox=[1, 2, 3, 1e39]), "beyond float32"),
    (coco.read, "x.json", _coco(annotations__category_id=2), "category_id 2 is not among"),
    (coco.read, "x.json", _coco(categories__name="kite"), "'kite' is not in taxonomy dsec-mod"),
    (coco.read, "x.json", _coco(images__file_name="rgb/first.png"), "no frame number"),
    (coco.read, "x.json", _coco(images__width="640"), "needs 'width' as an integer"),
    (coco.read, "x.json", _coco(images__t_us=1.5), "'t_us' must be an integer"),
    (coco.read, "x.json", _coco(annotations__attributes={"moving": "yes"}), "moving must be 0/1"),
    (coco.read, "x.json", _coco(annotations__image_id=True), "needs 'image_id' as an integer"),
    (coco.read, "x.json", _coco(images__sequence="../up"), "cannot name a sequence folder"),
    (coco.read, "x.json", _coco(images__width=0), "must be > 0"),
    (cvat.read, "x.xml", _cvat()[:-20], "not well-formed XML at line 1"),
    (cvat.read, "x.xml", "<annotation/>", "not <annotations>"),
    (cvat.read, "x.xml", "<annotations><image id='0'/></annotations>", "CVAT for images"),
    (cvat.read, "x.xml", _cvat('frame="0" xtl="5" ytl="2" xbr="3" ybr="4"'), "xbr > xtl"),
    (cvat.read, "x.xml", _cvat('frame="0" xtl="1" ytl="nan" xbr="3" ybr="4"'), "finite"),
    (cvat.read, "x.xml", _cvat('frame="-1" xtl="1" ytl="2" xbr="3" ybr="4"'), "box frame must be an integer 0.."),
    (cvat.read, "x.xml", _cvat('frame="7" xtl="1" ytl="2" xbr="3" ybr="4"'), "beyond the task's size 5"),
    (cvat.read, "x.xml", _cvat('frame="0" xtl="1" ytl="2" xbr="3" ybr="4" outside="2"'), "outside must be 0/1"),
    (cvat.read, "x.xml", _cvat(label="kite"), "label 'kite' is not in taxonomy"),
    (cvat.read, "x.xml", _cvat(size="many"), "meta <size> must be an integer"),
    (cvat.read, "x.xml", "<annotations><meta><project/></meta></annotations>", "project export"),
    (cvat.read, "x.xml", _cvat('frame="0" xtl="1" ytl="2" xbr="3" ybr="4"') + "<!-- -->" + _cvat(), "line 1"),
    (cvat.read, "x.xml", '<?xml version="1.0" encoding="utf-7"?><annotations/>', "not readable XML"),
    (mot.read, "x.txt", "1,1,10,20,30,40,1,1\n", "line 1 has 8 fields"),
    (mot.read, "x.txt", "1,1,10,20,30,40,1,1,1\n2,1,10,20,30,40,1,1,1,1\n", "line 2 has 10 fields"),
    (mot.read, "x.txt", "1,1,10,20,-30,40,1,1,1\n", "line 1 needs bb_width > 0"),
    (mot.read, "x.txt", "1,1,10,20,30,40,1,1,1\n\n2,1,10,20,30,40,1,9,1\n", "no labels.txt beside the file"),
    (mot_dsec_mod, "x.txt", "1,1,10,20,30,40,1,1,1\n\n2,1,10,20,30,40,1,9,1\n", "line 3 class must be 1..8"),
    (mot.read, "x.txt", "0,1,10,20,30,40,1,1,1\n", "frame must be an integer >= 1"),
    (mot.read, "x.txt", "1.5,1,10,20,30,40,1,1,1\n", "frame must be an integer >= 1"),
    (mot.read, "x.txt", "1,1,10,twenty,30,40,1,1,1\n", "not a number"),
    (mot.read, "x.txt", "1,1,10,inf,30,40,1,1,1\n", "not a finite number"),
    (mot.read, "x.txt", b"1,1,\xff\n", "not UTF-8"),
]


@pytest.mark.parametrize(
    ("read", "name", "content", "problem"),
    MALFORMED,
    ids=[f"{r.__module__.rsplit('.', 1)[1]}-{i}" for i, (r, *_) in enumerate(MALFORMED)],
)
def test_malformed_files_name_the_file_and_the_problem(
    tmp_path: Path, read: Callable[..., ImportResult], name: str, content: str | bytes, problem: str
) -> None:
    path = tmp_path / name
    path.write_bytes(content.encode() if isinstance(content, str) else content)
    with pytest.raises(DsecmodError) as err:
        read(path)
    assert str(path) in str(err.value) and problem in str(err.value) and err.value.fix


@pytest.mark.parametrize("read", [coco.read, cvat.read, mot.read])
def test_a_missing_file_is_a_dsecmod_error(tmp_path: Path, read: Callable[..., ImportResult]) -> None:
    with pytest.raises(DsecmodError, match="file not found"):
        read(tmp_path / "absent.txt")


def test_writers_refuse_classes_outside_the_taxonomy(tmp_path: Path) -> None:
    sets, _ = make_sets()
    for write, out in ((coco.write, tmp_path / "x.json"), (cvat.write, tmp_path / "cvat"), (mot.write, tmp_path / "m")):
        with pytest.raises(DsecmodError, match="not in taxonomy moving"):
            write(sets, out, "moving")


def _read_or_error(read: Callable[..., ImportResult], path: Path, data: bytes) -> ImportResult | None:
    """The importer's result, or None after a DsecmodError that names the file; any other exception fails."""
    path.write_bytes(data)
    try:
        return read(path)
    except DsecmodError as exc:
        assert str(path) in str(exc)
        return None


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """Small valid files of each format, for mutation."""
    sets, _ = make_sets(4)
    small = {"seq_a": LabelSet("seq_a", sets["seq_a"].table[:12], replace(sets["seq_a"].meta, n_frames=12))}
    root = tmp_path_factory.mktemp("valid")
    coco.write(small, root / "v.json")
    cvat.write(small, root / "v.xml")
    mot.write(small, root / "v.txt")
    return {suffix: (root / f"v{suffix}").read_bytes() for suffix in (".json", ".xml", ".txt")}


READERS = {".json": coco.read, ".xml": cvat.read, ".txt": mot.read}


@FUZZ
@given(data=st.binary(max_size=200) | st.text(max_size=200).map(str.encode), suffix=st.sampled_from(sorted(READERS)))
def test_garbage_is_a_dsecmod_error_or_a_valid_result(tmp_path: Path, data: bytes, suffix: str) -> None:
    _read_or_error(READERS[suffix], tmp_path / f"garbage{suffix}", data)


@FUZZ
@given(suffix=st.sampled_from(sorted(READERS)), where=st.floats(0, 1, exclude_max=True))
def test_truncated_files_fail_or_keep_every_complete_box(
    tmp_path: Path, valid_files: dict[str, bytes], suffix: str, where: float
) -> None:
    data = valid_files[suffix].rstrip()
    cut = data[: int(where * len(data))]
    result = _read_or_error(READERS[suffix], tmp_path / f"cut{suffix}", cut)
    if suffix != ".txt":
        assert result is None  # truncated JSON and XML are never well-formed
    elif result is not None:
        complete = [line for line in cut.decode().split("\n") if len(line.split(",")) == 9]
        assert boxes_of(result.sets) == len(complete)


@FUZZ
@given(
    suffix=st.sampled_from(sorted(READERS)),
    where=st.floats(0, 1, exclude_max=True),
    byte=st.sampled_from(b'0123456789-.,e\n <>"=/x\x00\xff'),
)
def test_corrupted_files_fail_or_lose_no_box(
    tmp_path: Path, valid_files: dict[str, bytes], suffix: str, where: float, byte: int
) -> None:
    data = bytearray(valid_files[suffix])
    data[int(where * len(data))] = byte
    result = _read_or_error(READERS[suffix], tmp_path / f"bad{suffix}", bytes(data))
    if result is None or suffix == ".xml":  # CVAT boxes are interpolated, not counted one to one
        return
    if suffix == ".json":
        assert boxes_of(result.sets) == len(json.loads(bytes(data))["annotations"])
    else:
        assert boxes_of(result.sets) == len([line for line in bytes(data).decode().split("\n") if line.strip()])


def test_labels_import_takes_the_taxonomy_the_file_names_its_classes_in(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`--taxonomy moving` reads a COCO file of the release's one class; without it the class is refused, naming the
    option; a format that brings its own classes refuses the option."""
    from dsecmod.commands import main

    path = tmp_path / "seq_m.json"
    path.write_text(
        json.dumps(
            {
                "images": [{"id": 1, "file_name": "rgb/000000.png", "width": 640, "height": 480}],
                "categories": [{"id": 1, "name": "Moving"}],
                "annotations": [{"id": 4, "image_id": 1, "category_id": 1, "bbox": [10, 20, 30, 40]}],
            }
        )
    )
    assert main(["labels", "import", "--from", "coco", str(path), "--out", str(tmp_path / "plain")]) == 1
    assert "labels import --taxonomy" in capsys.readouterr().err
    assert (
        main(["labels", "import", "--from", "coco", str(path), "--out", str(tmp_path / "l"), "--taxonomy", "moving"])
        == 0
    )
    s = load_label_sets(tmp_path / "l")["seq_m"]
    assert s.meta.taxonomy == "moving" and s.table["class"].tolist() == ["Moving"]
    assert (
        main(
            ["labels", "import", "--from", "renet-pkl", str(path), "--out", str(tmp_path / "r"), "--taxonomy", "moving"]
        )
        == 1
    )
    assert "leave --taxonomy out" in capsys.readouterr().err


def test_dsec_det_export_round_trips_through_the_importer(synth_day: Path, tmp_path: Path) -> None:
    """Written in the distorted frame with DSEC-Detection's dtype, read back by the importer: the same boxes
    (to the outline mapping's fraction of a pixel, a few pixels where the image border clips), classes mapped,
    `others` left out and named."""
    import subprocess
    import sys

    from dsecmod.labels.canonical import read_labels
    from dsecmod.labels.formats.dsec_det import TRACKS_DTYPE

    run = [sys.executable, "-m", "dsecmod", "labels"]
    out = tmp_path / "tracks.npy"
    done = subprocess.run(
        [*run, "export", "--to", "dsec-det", str(synth_day), "--out", str(out), "--sequence", str(synth_day)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert np.load(out).dtype == TRACKS_DTYPE
    back = subprocess.run(
        [*run, "import", "--from", "dsec-det", str(out), "--sequence", str(synth_day), "--out", str(tmp_path / "back")],
        capture_output=True,
        text=True,
    )
    assert back.returncode == 0, back.stderr
    original, _ = read_labels(synth_day)
    again, _ = read_labels(tmp_path / "back" / "synth_day")
    kept = original[original["class"] != "others"]
    assert len(again) == len(kept)
    by_key = {(int(r["frame"]), int(r["track_id"])): r for r in kept}
    diffs = np.array(
        [
            max(
                abs(float(by_key[(int(r["frame"]), int(r["track_id"]))][c]) - float(r[c]))
                for c in ("x1", "y1", "x2", "y2")
            )
            for r in again
        ]
    )
    assert np.median(diffs) < 0.3 and diffs.max() < 8
    assert all(by_key[(int(r["frame"]), int(r["track_id"]))]["class"] == r["class"] for r in again)
    if (original["class"] == "others").any():
        assert "others" in done.stdout
    refused = subprocess.run(
        [*run, "export", "--to", "dsec-det", str(synth_day), "--out", str(out)], capture_output=True, text=True
    )
    assert refused.returncode == 1 and "--sequence" in refused.stderr and "Traceback" not in refused.stderr


def test_export_counts_the_boxes_it_wrote(synth_day: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An export says how many boxes the output holds, and how many of the labels it left out (the release pickle
    holds moving boxes only; tracks.npy only boxes inside the distorted image), not how many it was given."""
    import pickle

    from dsecmod.commands import main
    from dsecmod.labels.canonical import read_labels

    given = len(read_labels(synth_day)[0])
    out = tmp_path / "DSEC-GT.pkl"
    assert (
        main(["labels", "export", "--to", "renet-pkl", str(synth_day), "--out", str(out), "--split-file", "synthetic"])
        == 0
    )
    text = capsys.readouterr().out
    tubes = pickle.loads(out.read_bytes())["gttubes"]["synth_day"]
    held = sum(len(tube) for part in tubes.values() for tube in part)
    assert 0 < held < given
    assert f"exported {held:,} boxes of 1 sequences to {out} ({given - held:,} of the {given:,} left out" in text
    npy = tmp_path / "T.NPY"  # the suffix in any case names the file
    assert (
        main(["labels", "export", "--to", "dsec-det", str(synth_day), "--out", str(npy), "--sequence", str(synth_day)])
        == 0
    )
    text = capsys.readouterr().out
    assert npy.is_file() and f"exported {len(np.load(npy)):,} boxes of 1 sequences to {npy}" in text
