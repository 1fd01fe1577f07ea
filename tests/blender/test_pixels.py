"""Blender's pixels reach core as 8-bit codes for byte images (issue 14: a quarter of the
float32 memory), as floats otherwise, and give the same result either way."""
from __future__ import annotations

import os

import numpy as np
import pytest

pytestmark = pytest.mark.bpy


def _codes_image(h, tmp_path, alpha: bool):
    """A byte PNG with all 256 codes in every channel, loaded by Blender."""
    import bpy

    k = np.arange(256, dtype=np.uint8)
    px = np.stack([np.tile(k, (8, 1)), np.tile(k[::-1], (8, 1)), np.tile(k, (8, 1))], -1)
    if alpha:
        px = np.concatenate([px, np.full(px.shape[:2] + (1,), 200, np.uint8)], -1)
    path = os.path.join(str(tmp_path), f"codes{int(alpha)}.png")
    h.write_png(path, px)
    return bpy.data.images.load(path), px


@pytest.mark.parametrize("alpha", [False, True])
def test_a_byte_image_is_read_as_its_codes_and_they_are_blenders_floats(addon, h, tmp_path, alpha):
    from_codes = addon.core.io.codes.codes_to_float
    img, px = _codes_image(h, tmp_path, alpha)
    rgb, has_alpha, encoding, fmt = addon.pigment_addon.material_io.read_pixels(img)
    assert rgb.dtype == np.uint8 and (has_alpha, encoding, fmt) == (alpha, "srgb", "PNG8")
    np.testing.assert_array_equal(rgb, px)                   # row 0 = top, every code exact
    floats = np.empty(len(img.pixels), np.float32)
    img.pixels.foreach_get(floats)
    floats = floats.reshape(8, 256, 4)[::-1, :, :rgb.shape[2]]
    np.testing.assert_array_equal(from_codes(rgb).view(np.uint32), floats.view(np.uint32))


def test_a_float_image_keeps_its_float32_values(addon, tmp_path):
    import bpy

    img = bpy.data.images.new("floaty", 16, 8, alpha=True, float_buffer=True)
    vals = np.random.default_rng(5).uniform(0, 1, 16 * 8 * 4).astype(np.float32)
    img.pixels.foreach_set(vals)
    rgb, alpha, encoding, _ = addon.pigment_addon.material_io.read_pixels(img)
    assert rgb.dtype == np.float32 and encoding == "linear" and alpha   # alpha < 1: kept
    np.testing.assert_array_equal(rgb, vals.reshape(8, 16, 4)[::-1])
