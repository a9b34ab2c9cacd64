"""The one table of image codecs: each format's member, encoded from a converted PNG and decoded back (exact where
lossless), its size estimate (exact for npy), and the command line's --image-format choices."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dsecmod.dsec.images import read_rgb, write_rgb_png
from dsecmod.errors import DsecmodError
from dsecmod.shardformat.images import IMAGE_CODECS, IMAGE_FORMATS, RGB_SHAPE, image_codec
from dsecmod.shardformat.sample import rgb_member


@pytest.fixture(scope="module")
def png(tmp_path_factory: pytest.TempPathFactory) -> Path:
    y, x = np.mgrid[:480, :640]
    rgb = np.stack([x * 255 // 639, y * 255 // 479, (x + y) % 256], -1).astype(np.uint8)  # smooth: JPEG stays close
    path = tmp_path_factory.mktemp("png") / "000000.png"
    write_rgb_png(path, rgb)
    return path


@pytest.mark.parametrize("name", IMAGE_FORMATS)
def test_each_codec_decodes_what_it_encodes(png: Path, name: str) -> None:
    codec = image_codec(name)
    data = codec.encode(png)
    out = np.empty(RGB_SHAPE, np.uint8)
    codec.decode(memoryview(data), out)
    if codec.lossless:
        np.testing.assert_array_equal(out, read_rgb(png))
    else:
        assert np.abs(out.astype(int) - read_rgb(png)).mean() < 3
    sizes = np.array([png.stat().st_size])
    assert rgb_member(name) == f"rgb.{codec.extension}" and codec.estimate(sizes).shape == (1,)
    assert codec.estimate(sizes)[0] > 0 and (name != "npy" or codec.estimate(sizes)[0] == len(data))


def test_the_table_is_the_one_list_of_formats(capsys: pytest.CaptureFixture[str]) -> None:
    from dsecmod.commands import build_parser

    assert IMAGE_FORMATS == tuple(IMAGE_CODECS) == ("blosc2", "png", "jpg", "npy")
    with pytest.raises(DsecmodError, match="unknown image format 'tif'"):
        image_codec("tif")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["export", "shards", "c", "--out", "o", "--image-format", "tif"])
    err = capsys.readouterr().err
    assert "invalid choice: 'tif'" in err and all(f in err for f in IMAGE_FORMATS)
