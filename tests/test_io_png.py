"""PNG and EXR files through foldgen.io: full 16-bit depth, interlaced files, one row order."""
from __future__ import annotations

import numpy as np
import png  # pypng: an independent writer of interlaced 16-bit files
import pytest
from PIL import Image

from foldgen.errors import FieldError
from foldgen.io.images import read_exr, read_image, write_exr
from foldgen.io.png import encode_png, read_png
from foldgen.textures import load_texture, sample_texture

RNG = np.random.default_rng(14)


def _write_pypng(path, values, *, interlace, bitdepth=16):
    """values: (H, W, C) ints, top row first."""
    h, w, c = values.shape
    writer = png.Writer(w, h, bitdepth=bitdepth, greyscale=c <= 2, alpha=c in (2, 4),
                        interlace=interlace)
    with open(path, "wb") as fh:
        writer.write(fh, values.reshape(h, w * c).tolist())


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_interlaced_16_bit_png_loads_with_16_bit_precision(tmp_path, channels):
    # Odd sizes so every Adam7 pass has a partial block; values whose low byte matters.
    values = RNG.integers(0, 65536, size=(13, 11, channels))
    values[0, 0, 0], values[-1, -1, -1] = 1, 65534          # 8 bits would read 0 and 65535
    path = tmp_path / f"i{channels}.png"
    _write_pypng(path, values, interlace=True)
    assert path.read_bytes()[28] == 1                         # the IHDR says Adam7
    tex = load_texture(path)
    np.testing.assert_array_equal(tex.data[::-1], values / 65535.0)
    assert np.any(values % 257 != 0)                          # not representable in 8 bits


def test_interlaced_16_bit_rgb_texel_centres_sample_exactly(tmp_path):
    values = RNG.integers(0, 65536, size=(6, 9, 3))
    path = tmp_path / "rgb.png"
    _write_pypng(path, values, interlace=True)
    tex = load_texture(path)
    i, r = np.meshgrid(np.arange(9), np.arange(6))
    uv = np.stack([((i + 0.5) / 9).ravel(), ((6 - 1 - r + 0.5) / 6).ravel()], axis=1)
    for k, name in enumerate("rgb"):
        np.testing.assert_array_equal(sample_texture(tex, uv, name), values[..., k].ravel() / 65535)


def test_interlaced_8_bit_and_16_bit_grey_read_exactly(tmp_path):
    grey = RNG.integers(0, 65536, size=(7, 5, 1))
    _write_pypng(tmp_path / "g16.png", grey, interlace=True)
    np.testing.assert_array_equal(read_image(tmp_path / "g16.png"), grey / 65535.0)
    rgb8 = RNG.integers(0, 256, size=(7, 5, 3))
    _write_pypng(tmp_path / "c8.png", rgb8, interlace=True, bitdepth=8)
    np.testing.assert_array_equal(read_image(tmp_path / "c8.png"), rgb8 / 255.0)


def test_encoded_png_reads_back_exactly_and_pillow_agrees(tmp_path):
    values = RNG.random((9, 7, 3))
    blob = encode_png(values, bits=16)
    (tmp_path / "n.png").write_bytes(blob)
    back = read_png(tmp_path / "n.png", max_pixels=1000)
    np.testing.assert_array_equal(back, np.floor(values * 65535 + 0.5) / 65535)  # top row first
    with Image.open(tmp_path / "n.png") as im:                # Pillow: the high bytes only
        np.testing.assert_array_equal(np.asarray(im.convert("RGB")),
                                      np.floor(values * 65535 + 0.5).astype(np.int64) >> 8)


def test_damaged_16_bit_png_is_a_field_error_that_quotes_nothing(tmp_path):
    blob = bytearray(encode_png(RNG.random((8, 8, 3)), bits=16))
    idat = blob.index(b"IDAT")
    blob[idat + 10:idat + 14] = b"oops"                       # the checksum no longer matches
    (tmp_path / "bad.png").write_bytes(bytes(blob))
    with pytest.raises(FieldError, match=r"cannot read texture .*bad\.png") as info:
        load_texture(tmp_path / "bad.png")
    assert "oops" not in str(info.value)


def test_exr_round_trip_is_in_file_order(tmp_path):
    y = np.arange(12, dtype=np.float32).reshape(3, 4)        # row 0 = the image's top
    write_exr(tmp_path / "y.exr", {"Y": y, "coverage": y * 0 + 1})
    back = read_exr(tmp_path / "y.exr")
    assert set(back) == {"Y", "coverage"} and back["Y"].dtype == np.float32
    np.testing.assert_array_equal(back["Y"], y)
    np.testing.assert_array_equal(read_image(tmp_path / "y.exr")[..., 0], y)
    # Textures put row 0 at v = 0: the file's top row is sampled near v = 1.
    tex = load_texture(tmp_path / "y.exr")
    assert sample_texture(tex, [[0.125, 5 / 6]], "r")[0] == y[0, 0]


def test_read_image_refuses_a_large_header_before_decoding(tmp_path):
    _write_pypng(tmp_path / "big.png", np.zeros((40, 40, 3), np.int64), interlace=True)
    with pytest.raises(FieldError, match=r"40 x 40 = 1.6e\+03 pixels \(from its header\), over "
                                         r"the limit 1000"):
        read_image(tmp_path / "big.png", max_pixels=1000)
