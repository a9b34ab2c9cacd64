"""Sequence names, sets and URLs: DSEC's own split decides the server folder; unknown names suggest the nearest."""

from __future__ import annotations

import pytest

from dsecmod.download.catalog import BASE_URL_ENV, FILES, OFFICIAL_URL, base_url, dsec_parts, named_sets, resolve
from dsecmod.errors import DsecmodError
from dsecmod.labels.split import load_split


def test_dsec_has_41_train_and_12_test_sequences() -> None:
    parts = list(dsec_parts().values())
    assert parts.count("train") == 41 and parts.count("test") == 12


def test_dsec_mod_sets_name_its_16_sequences_in_their_dsec_folders() -> None:
    sets = named_sets()
    split = load_split("dsec-mod")
    assert sets["dsec-mod"] == split.sequences["train"] + split.sequences["test"] and len(sets["dsec-mod"]) == 16
    test = {r.name: r.part for r in resolve(["dsec-mod-test"])}
    # four DSEC-MOD test sequences are DSEC test sequences, zurich_city_09_b a DSEC train one
    assert test == {
        "zurich_city_09_b": "train",
        "zurich_city_13_a": "test",
        "zurich_city_13_b": "test",
        "zurich_city_14_b": "test",
        "zurich_city_14_c": "test",
    }
    assert "synthetic" not in sets  # its names are no DSEC sequences


def test_resolve_keeps_order_and_each_sequence_once() -> None:
    names = [r.name for r in resolve(["zurich_city_13_a", "dsec-mod-test", "train/my_seq"])]
    assert names[:2] == ["zurich_city_13_a", "zurich_city_09_b"] and names.count("zurich_city_13_a") == 1
    assert names[-1] == "my_seq" and len(names) == 6


@pytest.mark.parametrize(
    "name,nearest",
    [("zurich_city_13", "zurich_city_13_a"), ("dsec-mod-tset", "dsec-mod-test"), ("interlaken_00c", "interlaken_00_c")],
)
def test_unknown_name_suggests_the_nearest(name: str, nearest: str) -> None:
    with pytest.raises(DsecmodError, match=f"unknown sequence '{name}'") as info:
        resolve([name])
    assert nearest in str(info.value.fix)


@pytest.mark.parametrize("name", ["train/../x", "val/seq", "train/", "train/a/b", "/etc"])
def test_mirror_names_are_single_safe_folder_names(name: str) -> None:
    with pytest.raises(DsecmodError, match="unknown sequence"):
        resolve([name])


def test_url_layout_and_base_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    request = resolve(["zurich_city_09_b"])[0]
    monkeypatch.delenv(BASE_URL_ENV, raising=False)
    assert base_url(None) == OFFICIAL_URL
    assert (
        request.url(base_url(None), FILES[1])
        == f"{OFFICIAL_URL}/train/zurich_city_09_b/zurich_city_09_b_events_left.zip"
    )
    monkeypatch.setenv(BASE_URL_ENV, "http://mirror.lab:8000/dsec/")
    assert request.url(base_url(None), FILES[0]).startswith("http://mirror.lab:8000/dsec/train/zurich_city_09_b/")
    assert base_url("https://other/") == "https://other/"
    with pytest.raises(DsecmodError, match="not an http"):
        base_url("/local/folder")


def test_the_five_files_and_nothing_else() -> None:
    suffixes = {f.suffix for f in FILES}
    assert suffixes == {
        "events_left.zip",
        "images_rectified_left.zip",
        "calibration.zip",
        "image_timestamps.txt",
        "image_exposure_timestamps_left.txt",
    }
    assert not any("right" in s or "disparity" in s or "flow" in s for s in suffixes)
