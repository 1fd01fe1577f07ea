"""Image I/O at the CLI edge: encodings, bit depths, alpha, clear errors."""
from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from core.io.images import ImageIOError, read_image, write_image


def _rand(shape, seed=0):
    return np.random.default_rng(seed).random(shape).astype(np.float32)


def test_png8_round_trip_is_exact_on_8bit_levels(tmp_path):
    rgb = np.rint(_rand((7, 9, 3)) * 255) / 255
    write_image(tmp_path / "a.png", rgb, 8)
    img = read_image(tmp_path / "a.png")
    assert img.encoding == "srgb" and img.bit_depth == 8 and img.alpha is None
    assert img.rgb.dtype == np.float32 and img.rgb.shape == (7, 9, 3)
    assert np.array_equal(np.rint(img.rgb * 255), np.rint(rgb * 255))


def test_png16_keeps_16_bits_and_alpha(tmp_path):
    rgb = _rand((5, 6, 3), 1)
    alpha = _rand((5, 6), 2)
    write_image(tmp_path / "b.png", rgb, 16, alpha=alpha)
    img = read_image(tmp_path / "b.png")
    assert img.bit_depth == 16 and img.encoding == "srgb"
    assert np.max(np.abs(img.rgb - rgb)) <= 0.5 / 65535 + 1e-7
    assert np.max(np.abs(img.alpha - alpha)) <= 0.5 / 65535 + 1e-7


def _filtered_png16(q: np.ndarray, ftypes) -> bytes:
    """Reference PNG encoder, one filter type per row (or one for all), RFC 2083 §6."""
    h, w, n = q.shape
    data = q.astype(">u2").view(np.uint8).reshape(h, w * n * 2).astype(np.int32)
    bpp = 2 * n
    rows = []
    for y in range(h):
        ftype = ftypes if isinstance(ftypes, int) else ftypes[y]
        line, prev = data[y], data[y - 1] if y else np.zeros_like(data[0])
        out = np.zeros_like(line)
        for x in range(line.size):
            a = line[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if ftype == 3:
                pred = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            if ftype == 0:
                pred = 0
            elif ftype == 1:
                pred = a
            elif ftype == 2:
                pred = b
            out[x] = (line[x] - pred) % 256
        rows.append(bytes([ftype]) + out.astype(np.uint8).tobytes())

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"".join(rows))) + chunk(b"IEND", b""))


@pytest.mark.parametrize("ftype", [1, 2, 3, 4, [4, 0, 3, 1, 2, 4, 3]])
def test_png16_decoder_undoes_every_filter(tmp_path, ftype):
    q = np.random.default_rng(7).integers(0, 65536, (7, 5, 3)).astype(np.uint16)
    (tmp_path / "f.png").write_bytes(_filtered_png16(q, ftype))
    img = read_image(tmp_path / "f.png")
    assert np.array_equal(np.rint(img.rgb * 65535).astype(np.uint16), q)


def test_greyscale_is_promoted_to_rgb(tmp_path):
    import imageio.v3 as iio

    g = (np.arange(12, dtype=np.uint8) * 20).reshape(3, 4)
    iio.imwrite(tmp_path / "g.png", g)
    img = read_image(tmp_path / "g.png")
    assert img.rgb.shape == (3, 4, 3)
    assert np.array_equal(img.rgb[..., 0], img.rgb[..., 2])
    assert np.allclose(img.rgb[..., 1] * 255, g)


def test_palette_one_bit_and_grey_alpha_images(tmp_path):
    from PIL import Image

    Image.new("P", (4, 3), 5).save(tmp_path / "p.png")
    Image.new("1", (4, 3), 1).save(tmp_path / "b.png")
    Image.new("LA", (4, 3), (100, 50)).save(tmp_path / "la.png")
    assert read_image(tmp_path / "p.png").rgb.shape == (3, 4, 3)
    assert np.all(read_image(tmp_path / "b.png").rgb == 1.0)
    la = read_image(tmp_path / "la.png")
    assert np.allclose(la.rgb * 255, 100) and np.allclose(la.alpha * 255, 50)


def test_exr_is_linear_float_and_unclipped(tmp_path):
    rgb = _rand((4, 4, 3), 3) * 2.0
    write_image(tmp_path / "c.exr", rgb)
    img = read_image(tmp_path / "c.exr")
    assert img.encoding == "linear" and img.bit_depth == 32
    assert np.array_equal(img.rgb, rgb)


def test_jpeg_reads_as_srgb(tmp_path):
    rgb = np.full((16, 16, 3), [0.8, 0.6, 0.5], np.float32)
    write_image(tmp_path / "d.jpg", rgb)
    img = read_image(tmp_path / "d.jpg")
    assert img.encoding == "srgb" and img.bit_depth == 8
    assert np.max(np.abs(img.rgb - rgb)) < 0.02


def test_missing_unreadable_and_non_rgb_files_fail_clearly(tmp_path):
    with pytest.raises(ImageIOError, match="does not exist"):
        read_image(tmp_path / "nope.png")
    (tmp_path / "junk.png").write_bytes(b"hello world, not an image")
    with pytest.raises(ImageIOError, match="not a PNG, JPEG or OpenEXR"):
        read_image(tmp_path / "junk.png")
    from core.io.exr import write_exr

    write_exr(tmp_path / "m.exr", {"M": np.zeros((2, 2))})
    with pytest.raises(ImageIOError, match="not an RGB image"):
        read_image(tmp_path / "m.exr")
    from PIL import Image

    Image.new("CMYK", (4, 4)).save(tmp_path / "cmyk.jpg")
    with pytest.raises(ImageIOError, match="not an RGB image"):
        read_image(tmp_path / "cmyk.jpg")


def test_write_rejects_bad_arguments(tmp_path):
    rgb = np.zeros((2, 2, 3))
    with pytest.raises(ImageIOError, match="bit_depth"):
        write_image(tmp_path / "x.png", rgb, 12)
    with pytest.raises(ImageIOError, match="shape"):
        write_image(tmp_path / "x.png", np.zeros((2, 2)))
    with pytest.raises(ImageIOError, match="extension"):
        write_image(tmp_path / "x.bmp", rgb)
    with pytest.raises(ImageIOError, match="does not exist"):
        write_image(tmp_path / "no" / "x.png", rgb)


@pytest.mark.parametrize("h", [1, 15, 16, 17, 100])
def test_banded_png_decodes_with_pillow_and_zlib(tmp_path, h):
    """Parallel deflate bands + one combined Adler-32 make a PNG every decoder accepts
    (zlib checks the Adler-32; Pillow reads it), for heights around the band size."""
    import zlib

    from core.io import images

    rng = np.random.default_rng(h)
    px = rng.integers(0, 256, (h, 37, 3), dtype=np.uint8)
    images.write_png(tmp_path / "b.png", px)
    raw = zlib.decompress(b"".join(b for t, b in images._png_chunks(str(tmp_path / "b.png"))
                                   if t == b"IDAT"))
    assert len(raw) == h * (37 * 3 + 1)
    back = read_image(tmp_path / "b.png")
    np.testing.assert_array_equal(np.rint(back.rgb * 255).astype(np.uint8), px)
    px16 = rng.integers(0, 65536, (h, 9, 4), dtype=np.uint16)
    images.write_png(tmp_path / "b16.png", px16)
    back16 = read_image(tmp_path / "b16.png")
    np.testing.assert_array_equal(np.rint(back16.alpha * 65535).astype(np.uint16), px16[..., 3])


def test_segment_memo_never_changes_the_bytes(tmp_path):
    """Same pixels ⇒ same file whether the bands were compressed now or remembered, and a
    changed band is compressed anew (its rows come back changed)."""
    from core.io import images

    px = np.random.default_rng(1).integers(0, 256, (70, 40, 3), dtype=np.uint8)
    images._segments.clear()
    images.write_png(tmp_path / "a.png", px)
    assert len(images._segments) == 5                     # 70 rows = 5 bands of 16
    images.write_png(tmp_path / "b.png", px)              # every band from the memo
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    px[40, 3] ^= 0xFF                                     # band 2 and (Up filter) nothing else
    images.write_png(tmp_path / "c.png", px)
    assert len(images._segments) == 6
    back = np.rint(read_image(tmp_path / "c.png").rgb * 255).astype(np.uint8)
    np.testing.assert_array_equal(back, px)
    images._segments.clear()
    images.write_png(tmp_path / "d.png", px)              # nothing remembered: same bytes
    assert (tmp_path / "c.png").read_bytes() == (tmp_path / "d.png").read_bytes()


def test_write_texture_quantises_like_rounding_and_leaves_input(tmp_path):
    from core.io.images import write_texture

    rgb = np.random.default_rng(4).uniform(-0.1, 1.1, (33, 20, 4)).astype(np.float32)
    before = rgb.copy()
    write_texture(tmp_path / "t.png", rgb, "PNG8", alpha=True)
    np.testing.assert_array_equal(rgb, before)
    back = read_image(tmp_path / "t.png")
    want = np.floor(np.clip(before, 0, 1) * np.float32(255) + np.float32(0.5)).astype(np.uint8)
    np.testing.assert_array_equal(np.rint(back.rgb * 255).astype(np.uint8), want[..., :3])
    np.testing.assert_array_equal(np.rint(back.alpha * 255).astype(np.uint8), want[..., 3])


def test_remembered_base_rows_are_what_the_texture_write_reuses(tmp_path):
    """Warming the memo with the base colour leaves only the changed bands to compress, and
    the file is the same bytes as a cold write."""
    import threading

    from core.io import images

    base = np.random.default_rng(6).uniform(0, 1, (80, 24, 4)).astype(np.float32)
    out = base.copy()
    out[35, 5, :3] = 0.2                                  # one lesion texel: band 2 (rows 32-47)
    images._segments.clear()
    images.write_texture(tmp_path / "cold.png", out.copy(), "PNG8")
    images._segments.clear()
    images.remember_texture_rows(base, "PNG8")
    assert len(images._segments) == 5
    images.write_texture(tmp_path / "warm.png", out, "PNG8")
    assert len(images._segments) == 6                     # only band 2 was compressed anew
    assert (tmp_path / "warm.png").read_bytes() == (tmp_path / "cold.png").read_bytes()
    stop = threading.Event()
    stop.set()
    images._segments.clear()
    images.remember_texture_rows(base, "PNG16", stop=stop)   # stopped: nothing done
    images.remember_texture_rows(base, "EXR")                # EXR: nothing to remember
    assert len(images._segments) == 0


def test_a_parked_memo_leaves_memory_and_comes_back_with_what_was_added_meanwhile(tmp_path):
    from core.io import images

    px = np.random.default_rng(8).integers(0, 256, (70, 40, 3), dtype=np.uint8)
    other = np.random.default_rng(9).integers(0, 256, (40, 40, 3), dtype=np.uint8)
    images._segments.clear()
    images.write_png(tmp_path / "a.png", px)
    held = dict(images._segments)
    with images.texture_rows_parked():
        assert len(images._segments) == 0 and images._segments_bytes == 0
        images.write_png(tmp_path / "o.png", other)          # 3 bands added meanwhile
    assert len(images._segments) == 5 + 3
    assert images._segments_bytes == sum(len(v[0]) for v in images._segments.values())
    assert all(images._segments[k][:2] == v[:2] for k, v in held.items())
    assert list(images._segments)[:5] == list(held)          # older first: the LRU order kept
    images.write_png(tmp_path / "b.png", px)                 # every band remembered: same bytes
    assert len(images._segments) == 8
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    images._segments.clear()
    images._segments_bytes = 0


def test_tiled_colour_map_takes_the_remembered_base_bands(tmp_path, monkeypatch):
    """A colour map held as the remembered base plus changed tiles (the pipeline's TiledMap)
    reads and filters only the bands its tiles touch, and the row above them (Up filter);
    the others come from the memo. Same bytes as the dense array written cold."""
    from core.io import images
    from core.surface.tiles import TiledMap

    base = np.random.default_rng(7).uniform(0, 1, (200, 70, 3)).astype(np.float32)
    out = TiledMap(base.shape, np.float32, background=base)
    out[63:64, 5:6] = np.float32(0.1)      # tile row 0 (rows 0-63): its last row, read by band 64
    out[199:200, 69:70] = np.float32(0.9)  # tile row 3 (rows 192-199): band 192
    images._segments.clear()
    images.write_texture(tmp_path / "cold.png", np.asarray(out), "PNG8")
    images._segments.clear()
    images.remember_texture_rows(base, "PNG8")
    read = []
    real = images._png_band
    monkeypatch.setattr(images, "_png_band", lambda rows, y0, h, lv: read.append(y0) or real(rows, y0, h, lv))
    images.write_texture(tmp_path / "warm.png", out, "PNG8")
    assert sorted(read) == [0, 16, 32, 48, 64, 192]
    assert (tmp_path / "warm.png").read_bytes() == (tmp_path / "cold.png").read_bytes()
    read.clear()
    images.write_texture(tmp_path / "other.png", TiledMap(base.shape, np.float32,
                                                          background=base.copy()), "PNG8")
    assert len(read) == 13                 # another base array: every band read (and hashed)
