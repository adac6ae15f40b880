"""Texture loading and sampling: exact texel values, orientation, wrap modes, filters, errors."""
from __future__ import annotations

import struct
import zlib

import numpy as np
import OpenEXR
import pytest
from PIL import Image

from foldgen.errors import FieldError
from foldgen.textures import (load_texture, sample_texture, sample_texture_filtered,
                              texture_from_array)


# --- a small independent PNG writer (Pillow cannot write 16-bit colour PNGs) -----------------

def _paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    return np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))


def _filter_row(kind, row, prev, bpp):
    row = row.astype(np.int64)
    prev = prev.astype(np.int64)
    left = np.concatenate([np.zeros(bpp, np.int64), row[:-bpp]])
    upleft = np.concatenate([np.zeros(bpp, np.int64), prev[:-bpp]])
    pred = [np.zeros_like(row), left, prev, (left + prev) // 2, _paeth(left, prev, upleft)][kind]
    return ((row - pred) % 256).astype(np.uint8)


def write_png(path, values, bit_depth, filters=(0, 1, 2, 3, 4)):
    """values: (H, W, C) ints, top row first; rows filtered with the given filter types cyclically."""
    values = np.asarray(values)
    if values.ndim == 2:
        values = values[..., None]
    h, w, c = values.shape
    colour = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    dtype = ">u2" if bit_depth == 16 else "u1"
    raw_rows = values.astype(dtype).reshape(h, -1).view(np.uint8).reshape(h, -1)
    bpp = c * bit_depth // 8
    out, prev = [], np.zeros(raw_rows.shape[1], np.uint8)
    for r in range(h):
        kind = filters[r % len(filters)]
        out.append(bytes([kind]) + _filter_row(kind, raw_rows[r], prev, bpp).tobytes())
        prev = raw_rows[r]

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(
            ">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, colour, 0, 0, 0)
    blob = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(b"".join(out))) + chunk(b"IEND", b""))
    path.write_bytes(blob)


def write_exr(path, values):
    arr = np.asarray(values, dtype=np.float32)
    key = {2: "Y", 3: "RGB"}[arr.ndim] if arr.ndim == 2 or arr.shape[2] == 3 else "RGBA"
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                 {key: arr}).write(str(path))


def texel_centres(w, h):
    """UVs of every texel centre, in file order (row 0 = top = v near 1), shape (h*w, 2)."""
    i, r = np.meshgrid(np.arange(w), np.arange(h))
    u = (i + 0.5) / w
    v = (h - 1 - r + 0.5) / h
    return np.stack([u.ravel(), v.ravel()], axis=1)


RNG = np.random.default_rng(7)


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("bit_depth", [8, 16])
def test_png_texel_centres_are_exact(tmp_path, channels, bit_depth):
    top = 2 ** bit_depth - 1
    values = RNG.integers(0, top + 1, size=(5, 7, channels))
    values[0, 0, 0], values[-1, -1, 0] = 0, top
    path = tmp_path / f"t{bit_depth}_{channels}.png"
    write_png(path, values, bit_depth)
    tex = load_texture(path)
    uv = texel_centres(7, 5)
    # stored channel answering r, g, b, a (None: absent alpha reads as 1)
    source = {1: (0, 0, 0, None), 2: (0, 0, 0, 1), 3: (0, 1, 2, None), 4: (0, 1, 2, 3)}[channels]
    for name, src in zip("rgba", source):
        got = sample_texture(tex, uv, channel=name)
        expected = 1.0 if src is None else values[..., src].ravel() / top
        np.testing.assert_array_equal(got, np.broadcast_to(expected, got.shape))


def test_png16_decoder_agrees_with_pillow_high_byte(tmp_path):
    # Pillow reads a 16-bit RGB PNG as 8-bit (the high byte): an independent check of the
    # filter decoding on every filter type.
    values = RNG.integers(0, 65536, size=(9, 11, 3))
    path = tmp_path / "rgb16.png"
    write_png(path, values, 16)
    with Image.open(path) as im:
        high = np.asarray(im.convert("RGB"))
    np.testing.assert_array_equal(high, values >> 8)
    tex = load_texture(path)
    np.testing.assert_array_equal(tex.data[::-1], values / 65535.0)


def test_pillow_written_png_and_orientation(tmp_path):
    # File row 0 is v = 1: the top-left texel is sampled at (u, v) near (0, 1).
    img = np.zeros((4, 4), np.uint8)
    img[0, 0] = 255
    path = tmp_path / "corner.png"
    Image.fromarray(img).save(path)
    tex = load_texture(path)
    got = sample_texture(tex, [[0.125, 0.875], [0.125, 0.125], [0.875, 0.875]])
    np.testing.assert_array_equal(got, [1.0, 0.0, 0.0])
    g16 = np.array([[0, 65535], [1000, 30000]], np.uint16)
    Image.fromarray(g16).save(tmp_path / "g16.png")
    tex16 = load_texture(tmp_path / "g16.png")
    np.testing.assert_array_equal(sample_texture(tex16, texel_centres(2, 2)),
                                  g16.ravel() / 65535.0)


def test_exr_values_as_they_are(tmp_path):
    rgb = RNG.normal(size=(3, 5, 3)).astype(np.float32) * 10
    write_exr(tmp_path / "rgb.exr", rgb)
    tex = load_texture(tmp_path / "rgb.exr")
    uv = texel_centres(5, 3)
    for k, name in enumerate("rgb"):
        np.testing.assert_array_equal(sample_texture(tex, uv, channel=name),
                                      rgb[..., k].ravel().astype(np.float64))
    lum = sample_texture(tex, uv, channel="luminance")
    np.testing.assert_allclose(lum, (rgb.astype(np.float64) @ [0.2126, 0.7152, 0.0722]).ravel(),
                               rtol=0, atol=1e-12)
    y = RNG.uniform(-2, 3, size=(4, 6)).astype(np.float32)
    write_exr(tmp_path / "y.exr", y)
    tex_y = load_texture(tmp_path / "y.exr")
    for name in ("r", "g", "b", "luminance"):
        np.testing.assert_array_equal(sample_texture(tex_y, texel_centres(6, 4), channel=name),
                                      y.ravel().astype(np.float64))


def test_bilinear_between_centres_and_wrap_modes():
    # 1 x 4 image, row order irrelevant: values 0, 1, 2, 3 from left to right.
    tex = texture_from_array(np.array([[0.0, 1.0, 2.0, 3.0]]))
    u = np.array([0.25, 0.0, 1.0, 0.125 - 1.0, 0.5 + 3.0, -0.2])
    uv = np.stack([u, np.full_like(u, 0.5)], axis=1)
    rep = sample_texture(tex, uv, wrap="repeat")
    # u = 0.25 is halfway between centres 0.125 and 0.375; u = 0 and 1 are halfway between the
    # last and first texels when tiling.
    np.testing.assert_allclose(rep[:5], [0.5, 1.5, 1.5, 0.0, 1.5], atol=1e-12)
    clamp = sample_texture(tex, uv, wrap="clamp")
    np.testing.assert_allclose(clamp, [0.5, 0.0, 3.0, 0.0, 3.0, 0.0], atol=1e-12)
    # repeat is periodic with period 1 in both axes
    pts = RNG.uniform(-3, 3, size=(50, 2))
    tex2 = texture_from_array(RNG.uniform(size=(6, 5)))
    np.testing.assert_allclose(sample_texture(tex2, pts), sample_texture(tex2, pts + [2, -1]),
                               atol=1e-12)


def test_filtered_sample_matches_bilinear_and_box_average():
    img = RNG.uniform(size=(16, 12))
    tex = texture_from_array(img)
    uv = RNG.uniform(-1, 2, size=(40, 2))
    for wrap in ("repeat", "clamp"):
        np.testing.assert_allclose(sample_texture_filtered(tex, uv, 0.0, wrap=wrap),
                                   sample_texture(tex, uv, wrap=wrap), atol=1e-12)
    # A box of one full period averages the whole image, wherever it sits.
    np.testing.assert_allclose(sample_texture_filtered(tex, uv, 1.0), img.mean(), atol=1e-12)
    # Brute force: dense midpoint samples of the nearest-texel image over the box.
    fp = np.array([0.3, 0.17])
    centre = np.array([[0.41, 0.93]])
    for wrap in ("repeat", "clamp"):
        n = 1200
        s = (np.arange(n) + 0.5) / n - 0.5
        pu = centre[0, 0] + s * fp[0]
        pv = centre[0, 1] + s * fp[1]
        iu = np.floor(pu * 12).astype(int)
        iv = np.floor(pv * 16).astype(int)
        if wrap == "repeat":
            iu, iv = iu % 12, iv % 16
        else:
            iu, iv = np.clip(iu, 0, 11), np.clip(iv, 0, 15)
        brute = tex.data[iv[:, None], iu[None, :], 0].mean()
        got = sample_texture_filtered(tex, centre, fp[None, :], wrap=wrap)[0]
        assert abs(got - brute) < 2e-3


def test_nan_map_is_refused_with_count(tmp_path):
    vals = np.ones((4, 4), np.float32)
    vals[1, 2] = np.nan
    vals[3, 3] = np.inf
    write_exr(tmp_path / "bad.exr", vals)
    with pytest.raises(FieldError, match=r"bad\.exr.*2 texel"):
        load_texture(tmp_path / "bad.exr")


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(FieldError, match="nope.png"):
        load_texture(tmp_path / "nope.png")
    (tmp_path / "junk.png").write_bytes(b"not an image at all")
    with pytest.raises(FieldError, match="junk.png"):
        load_texture(tmp_path / "junk.png")
    (tmp_path / "trunc.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    with pytest.raises(FieldError, match="trunc.png"):
        load_texture(tmp_path / "trunc.png")


def test_bad_channel_and_wrap():
    tex = texture_from_array(np.zeros((2, 2)))
    with pytest.raises(FieldError, match="channel"):
        sample_texture(tex, [[0.5, 0.5]], channel="x")
    with pytest.raises(FieldError, match="wrap"):
        sample_texture(tex, [[0.5, 0.5]], wrap="mirror")


def test_every_texel_centre_is_exact_for_many_widths():
    # (i + 0.5) / W * W is not always i + 0.5 in floating point; centres must still be exact.
    for w in range(1, 120):
        img = np.random.default_rng(w).uniform(size=(2, w))
        u = (np.arange(w) + 0.5) / w
        uv = np.column_stack([np.tile(u, 2), np.repeat([0.75, 0.25], w)])
        got = sample_texture(texture_from_array(img), uv)
        np.testing.assert_array_equal(got, img.ravel())
