"""8-bit codes and the floats they stand for (core.io.codes)."""
import numpy as np
import pytest

from core.io.codes import codes_to_float, float_buffer_to_codes
from core.io.images import read_image, write_png, write_texture

CODES = np.arange(256, dtype=np.uint8)


def test_a_code_stands_for_its_product_with_the_rounded_reciprocal(tmp_path):
    f = codes_to_float(CODES)
    assert f.dtype == np.float32
    np.testing.assert_array_equal(f, CODES.astype(np.float32) * np.float32(1 / 255))
    assert f[0] == 0.0 and f[255] == 1.0
    # not k / 255 for every code: the pipeline uses the one product Blender and read_image give
    assert (f != CODES.astype(np.float32) / np.float32(255)).any()
    write_png(tmp_path / "c.png", np.stack([CODES, CODES[::-1], CODES], -1)[None])
    np.testing.assert_array_equal(read_image(tmp_path / "c.png").rgb[0, :, 0], f)
    assert codes_to_float(CODES, np.float64).dtype == np.float64
    with pytest.raises(ValueError, match="uint8 codes or floats"):
        codes_to_float(CODES.astype(np.int32))


def test_codes_of_a_float_buffer_replace_it_in_its_own_memory_bit_for_bit():
    rng = np.random.default_rng(1)
    k = rng.integers(0, 256, (3000, 70, 4), dtype=np.uint8)    # several slices of rows
    buf = codes_to_float(k).ravel().copy()
    floats = buf.copy()
    got = float_buffer_to_codes(buf, k.shape)
    assert got.dtype == np.uint8 and got.flags.c_contiguous and got.shape == k.shape
    np.testing.assert_array_equal(got, k)
    np.testing.assert_array_equal(codes_to_float(got).ravel().view(np.uint32), floats.view(np.uint32))
    assert buf.nbytes == k.size                               # the buffer shrank to the codes
    with pytest.raises(ValueError, match="owning"):
        float_buffer_to_codes(floats[::2], (1500, 70, 4))


@pytest.mark.parametrize("bad", [0.5 / 255, np.nan, -0.0, 1.5, -1 / 255, np.inf])
@pytest.mark.parametrize("row", [5, 2999])            # in the first slice, in the last
def test_a_value_that_is_no_code_leaves_the_float_buffer_as_it_was(bad, row):
    f = codes_to_float(np.random.default_rng(4).integers(0, 256, (3000, 70, 4), dtype=np.uint8))
    f[row, 1, 2] = bad if bad != 0.5 / 255 else f[row, 1, 2] + bad
    buf = f.ravel().copy()
    assert float_buffer_to_codes(buf, f.shape) is None
    np.testing.assert_array_equal(buf.view(np.uint32), f.ravel().view(np.uint32))


@pytest.mark.parametrize("alpha", [False, True])
def test_a_png_of_codes_has_the_bytes_of_the_png_of_their_floats(tmp_path, alpha):
    k = np.random.default_rng(2).integers(0, 256, (37, 19, 4), dtype=np.uint8)
    write_texture(tmp_path / "k.png", k, "PNG8", alpha)
    write_texture(tmp_path / "f.png", codes_to_float(k), "PNG8", alpha)
    assert (tmp_path / "k.png").read_bytes() == (tmp_path / "f.png").read_bytes()
    write_texture(tmp_path / "k16.png", k, "PNG16", alpha)
    write_texture(tmp_path / "f16.png", codes_to_float(k), "PNG16", alpha)
    assert (tmp_path / "k16.png").read_bytes() == (tmp_path / "f16.png").read_bytes()
