"""8-bit codes of an image and the float values they stand for.

An 8-bit texture (PNG, JPEG, Blender's byte images) stores a code k in 0…255 per channel;
as a float it is k·(1/255) in float32: ``float32(k) * float32(1/255)``, a product with the
rounded reciprocal, which is what Blender's ``Image.pixels`` hands out for byte images
(checked with bpy 4.2 and 5.0 for all 256 codes) and what :func:`core.io.images.read_image`
gives. It differs from ``k / 255`` in the last bit for some codes (3, 6, 7, 12 …), so the
pipeline uses this one product everywhere. Holding the codes (1 byte a channel) instead of
the floats (4 bytes) is the memory of one click at 4K: 48–64 MB instead of 192–256 MB
(docs/performance.md); the floats are made only where they are used (the lesion texels, a
tile, a band of rows).

Not in the thesis: the storage of its images (§5.1) only.
"""
from __future__ import annotations

import numpy as np

__all__ = ["BYTE_SCALE", "codes_to_float", "float_buffer_to_codes"]

#: float32(1/255): a code k stands for float32(k) * BYTE_SCALE
BYTE_SCALE = np.float32(1.0 / 255.0)

_SLICE = 1 << 16          # values per slice of :func:`float_buffer_to_codes` (256 KB of float32)


def codes_to_float(a: np.ndarray, dtype=np.float32) -> np.ndarray:
    """A new float array of an image's values: uint8 codes k → ``float32(k) * BYTE_SCALE``
    (then cast to ``dtype``), float values copied as ``dtype``.

    Domain: uint8 codes 0…255, or floats (any range, kept). Range: [0, 1] for codes.
    """
    a = np.asarray(a)
    if a.dtype == np.uint8:
        out = a.astype(np.float32)
        out *= BYTE_SCALE
        return out if np.dtype(dtype) == np.float32 else out.astype(dtype)
    if a.dtype.kind != "f":
        raise ValueError(f"an image must be uint8 codes or floats, got dtype {a.dtype}")
    return np.array(a, dtype=dtype, copy=True)


def _codes_of(f: np.ndarray) -> np.ndarray | None:
    """uint8 codes of the float32 values ``f`` if each is exactly a code's float (bits:
    −0.0 and NaN are not), else None."""
    q = f * np.float32(255.0)
    q += np.float32(0.5)
    with np.errstate(invalid="ignore"):    # NaN, inf, out of 0…255: any k, the check fails
        k = q.astype(np.uint8)
    back = k.astype(np.float32)
    back *= BYTE_SCALE
    return k if np.array_equal(back.view(np.uint32), f.view(np.uint32)) else None


def float_buffer_to_codes(buf: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray | None:
    """The uint8 codes of an (H, W, C) image held as a flat float32 buffer whose every
    value is ``float32(k) * BYTE_SCALE`` for a code k, made in the buffer's own memory,
    which then shrinks to them; None (the buffer as it was) when a value is no code
    (between codes, out of [0, 1], −0.0, NaN).

    For Blender's ``Image.pixels.foreach_get`` buffer of a byte image: a 4096² RGBA texture
    needs a 256 MB float32 buffer; converted here, a slice of rows at a time with each code
    written over the floats already read, the process holds 64 MB of codes afterwards and
    never the codes beside the full float buffer. Rows stay in the buffer's order.

    Parameters
    ----------
    buf : (H·W·C,) float32, C-contiguous, owning its memory, no views of it alive: it is
        consumed (resized in place to the codes' bytes; use only the result).
    shape : (H, W, C) of the image.

    Returns
    -------
    (H, W, C) uint8 C-contiguous (a view of ``buf``'s shrunk memory) with
    ``codes_to_float(result).ravel()`` equal to the floats bit for bit, or None.
    """
    h, w, c = (int(v) for v in shape)
    row = w * c
    if (buf.dtype != np.float32 or buf.ndim != 1 or buf.size != h * row
            or not buf.flags.c_contiguous or not buf.flags.owndata):
        raise ValueError(f"buf must be a flat C-contiguous float32 array owning its {h * row} "
                         f"values, got {buf.dtype} {buf.shape}")
    b8 = buf.view(np.uint8)
    step = max(1, _SLICE // max(1, row))
    done = []
    for y0 in range(0, h, step):
        y1 = min(h, y0 + step)
        k = _codes_of(buf[y0 * row:y1 * row])
        if k is None:             # put the floats of the slices already done back (exact)
            for a, b in reversed(done):
                buf[a * row:b * row] = codes_to_float(b8[a * row:b * row].copy())
            return None
        b8[y0 * row:y1 * row] = k          # over floats of rows < y1 only: all read already
        done.append((y0, y1))
    del b8
    buf.resize(-(-h * row // 4), refcheck=False)     # the floats' memory beyond the codes goes
    return buf.view(np.uint8)[:h * row].reshape(h, w, c)
