"""Skin images on disk for the command line and the tests (thesis §5.1, outputs of §5.3).

The renderer works on float32 ``(H, W, 3)`` RGB in ``[0, 1]`` together with the
*encoding* of those numbers: ``"srgb"`` for 8/16-bit PNG and JPEG files (values
are sRGB-encoded, IEC 61966-2-1) and ``"linear"`` for float OpenEXR files
(scene-linear Rec.709/sRGB primaries). The colour mapping (thesis §5.3) needs
that encoding to reach CIE XYZ correctly.

This module is an edge of the pipeline: the CLI, the tests and the add-on's texture
writing (:func:`write_texture`) use it; the add-on reads images through bpy. imageio (with Pillow) is
imported lazily; PNGs are written here (:func:`write_png`, the project's one PNG
writer, 8 and 16 bits) and 16-bit RGB PNGs, which Pillow truncates to 8 bits, are
decoded here with :mod:`zlib` (non-interlaced only). Row 0 is the top row.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import struct
import tempfile
import threading
import weakref
import zlib
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Iterator, Literal

import numpy as np

from .codes import BYTE_SCALE, codes_to_float
from .exr import ExrError, read_exr, write_exr

__all__ = ["ImageData", "ImageIOError", "read_image", "write_image", "write_png", "write_texture",
           "quantise_inplace", "remember_texture_rows", "texture_rows_parked"]

_PNG_SIG = b"\x89PNG\r\n\x1a\n"
_PNG_EXT = (".png",)
_JPEG_EXT = (".jpg", ".jpeg")
_EXR_EXT = (".exr",)


class ImageIOError(ValueError):
    """An image could not be read or written; the message names the file and why."""


@dataclass(frozen=True)
class ImageData:
    """A skin image as the renderer consumes it.

    Attributes
    ----------
    rgb : ndarray, float32, shape (H, W, 3)
        Colour in ``[0, 1]`` for PNG/JPEG; EXR values are kept as stored
        (scene-linear, may exceed 1).
    encoding : {"srgb", "linear"}
        ``"srgb"`` for 8/16-bit integer files, ``"linear"`` for float EXR.
    bit_depth : int
        8 or 16 for integer files, 32 for EXR (read as float32).
    alpha : ndarray, float32, shape (H, W), or None
        Straight (not premultiplied) alpha in ``[0, 1]`` when the file has one.
    """

    rgb: np.ndarray
    encoding: Literal["srgb", "linear"]
    bit_depth: int
    alpha: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of the image."""
        return self.rgb.shape[:2]


# --------------------------------------------------------------------------- reading

def read_image(path: str | os.PathLike) -> ImageData:
    """Read a PNG (8/16-bit), JPEG or OpenEXR image as float32 RGB.

    Parameters
    ----------
    path : str or PathLike
        Image file. The format is detected from the file's first bytes (PNG,
        JPEG, EXR), not from its name.

    Returns
    -------
    ImageData
        Greyscale files are promoted to three equal channels; palette images are
        expanded; an alpha channel is returned separately.

    Raises
    ------
    ImageIOError
        The file is missing, not a readable PNG/JPEG/EXR, or not an RGB/grey
        image (e.g. CMYK JPEG, an EXR without R, G, B or Y channels).
    """
    p = os.fspath(path)
    if not os.path.exists(p):
        raise ImageIOError(f"image {p!r} does not exist")
    if not os.path.isfile(p):
        raise ImageIOError(f"image {p!r} is not a file")
    try:
        with open(p, "rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise ImageIOError(f"cannot read image {p!r}: {exc}") from exc
    if head[:4] == b"\x76\x2f\x31\x01":  # OpenEXR magic number
        return _read_exr_image(p)
    if head == _PNG_SIG:
        info = _png_header(p)
        if info["bit_depth"] == 16:
            return _read_png16(p, info)
        return _read_with_imageio(p)
    if head[:3] == b"\xff\xd8\xff":
        return _read_with_imageio(p)
    raise ImageIOError(f"cannot read image {p!r}: not a PNG, JPEG or OpenEXR file")


def _read_exr_image(p: str) -> ImageData:
    try:
        ch = read_exr(p)
    except ExrError as exc:
        raise ImageIOError(str(exc)) from exc
    if all(k in ch for k in ("R", "G", "B")):
        rgb = np.stack([ch["R"], ch["G"], ch["B"]], axis=-1)
    elif "Y" in ch:
        rgb = np.repeat(ch["Y"][..., None], 3, axis=-1)
    else:
        raise ImageIOError(f"image {p!r} is not an RGB image: EXR channels {sorted(ch)} "
                           "contain neither R, G, B nor Y")
    alpha = ch.get("A")
    return ImageData(np.ascontiguousarray(rgb, dtype=np.float32), "linear", 32,
                     None if alpha is None else alpha.astype(np.float32))


def _read_with_imageio(p: str) -> ImageData:
    import imageio.v3 as iio

    try:
        meta = iio.immeta(p)
        arr = iio.imread(p)
    except Exception as exc:  # Pillow raises many types on corrupt data
        raise ImageIOError(f"cannot read image {p!r}: {exc}") from exc
    mode = str(meta.get("mode", ""))
    if mode in ("CMYK", "LAB", "HSV", "YCbCr", "I", "F"):
        raise ImageIOError(f"image {p!r} is not an RGB image (colour mode {mode}); "
                           "convert it to RGB or greyscale first")
    if arr.dtype == bool:  # 1-bit images
        arr = arr.astype(np.uint8) * np.uint8(255)
    return _from_integer_array(p, arr, 16 if arr.dtype == np.uint16 else 8)


def _from_integer_array(p: str, arr: np.ndarray, bit_depth: int) -> ImageData:
    if arr.dtype not in (np.uint8, np.uint16):
        raise ImageIOError(f"image {p!r} has unsupported sample type {arr.dtype}; "
                           "expected 8 or 16 bits per channel")
    scale = BYTE_SCALE if arr.dtype == np.uint8 else np.float32(1.0 / 65535.0)
    a = arr.astype(np.float32) * scale
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or a.shape[2] not in (1, 2, 3, 4):
        raise ImageIOError(f"image {p!r} is not an RGB image: shape {arr.shape}")
    n = a.shape[2]
    rgb = np.repeat(a[..., :1], 3, axis=-1) if n <= 2 else a[..., :3]
    alpha = a[..., -1] if n in (2, 4) else None
    return ImageData(np.ascontiguousarray(rgb), "srgb", bit_depth,
                     None if alpha is None else np.ascontiguousarray(alpha))


def _png_chunks(p: str):
    with open(p, "rb") as f:
        data = f.read()
    pos = 8
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        ctype = data[pos + 4:pos + 8]
        yield ctype, data[pos + 8:pos + 8 + length]
        pos += 12 + length
        if ctype == b"IEND":
            return


def _png_header(p: str) -> dict:
    for ctype, body in _png_chunks(p):
        if ctype == b"IHDR" and len(body) == 13:
            w, h, depth, ctype_, comp, filt, interlace = struct.unpack(">IIBBBBB", body)
            return {"width": w, "height": h, "bit_depth": depth, "colour_type": ctype_,
                    "interlace": interlace}
        break
    raise ImageIOError(f"cannot read image {p!r}: PNG header (IHDR) missing or corrupt")


_PNG_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}  # colour type -> samples per pixel


def _read_png16(p: str, info: dict) -> ImageData:
    """Decode a non-interlaced 16-bit PNG (Pillow would truncate it to 8 bits)."""
    ct = info["colour_type"]
    if ct not in _PNG_CHANNELS:
        raise ImageIOError(f"image {p!r}: 16-bit PNG colour type {ct} is not supported")
    if info["interlace"]:
        raise ImageIOError(f"image {p!r}: interlaced 16-bit PNG is not supported; "
                           "re-save it without interlacing")
    w, h, nch = info["width"], info["height"], _PNG_CHANNELS[ct]
    try:
        raw = zlib.decompress(b"".join(b for t, b in _png_chunks(p) if t == b"IDAT"))
    except zlib.error as exc:
        raise ImageIOError(f"cannot read image {p!r}: corrupt PNG data ({exc})") from exc
    bpp = 2 * nch
    stride = w * bpp
    if len(raw) < h * (stride + 1):
        raise ImageIOError(f"cannot read image {p!r}: PNG data is truncated")
    rows = np.frombuffer(raw, np.uint8, h * (stride + 1)).reshape(h, stride + 1)
    out = _unfilter(rows[:, 1:], rows[:, 0], bpp, p)
    arr = out.view(">u2").reshape(h, w, nch).astype(np.uint16)
    return _from_integer_array(p, arr, 16)


def _unfilter(data: np.ndarray, ftypes: np.ndarray, bpp: int, p: str) -> np.ndarray:
    """Undo PNG scanline filters (RFC 2083 §6), vectorised along anti-diagonals.

    Pixel (y, x) depends only on its left, upper and upper-left neighbours, so
    all pixels with the same x + y are decoded together: H + W − 1 NumPy steps
    instead of one per pixel, whatever mix of filter types the rows use.
    """
    h, stride = data.shape
    bad = np.flatnonzero(ftypes > 4)
    if bad.size:
        raise ImageIOError(f"cannot read image {p!r}: unknown PNG filter type {int(ftypes[bad[0]])}")
    w = stride // bpp
    raw = data.reshape(h, w, bpp).astype(np.int32)
    ft = ftypes.astype(np.int32)
    out = np.zeros((h + 1, w + 1, bpp), np.int32)  # a zero row and column in front
    for d in range(h + w - 1):
        y = np.arange(max(0, d - w + 1), min(h, d + 1))
        x = d - y
        a, b, c = out[y + 1, x], out[y, x + 1], out[y, x]  # left, up, upper-left
        pa, pb, pc = np.abs(b - c), np.abs(a - c), np.abs(a + b - 2 * c)
        paeth = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        t = ft[y][:, None]
        pred = np.select([t == 0, t == 1, t == 2, t == 3], [0, a, b, (a + b) >> 1], paeth)
        out[y + 1, x + 1] = (raw[y, x] + pred) & 255
    return out[1:, 1:].astype(np.uint8).reshape(h, stride)


# --------------------------------------------------------------------------- writing

def write_image(path: str | os.PathLike, rgb: np.ndarray, bit_depth: int = 8,
                alpha: np.ndarray | None = None) -> None:
    """Write float RGB to a PNG (8/16-bit), JPEG (8-bit) or OpenEXR file.

    Parameters
    ----------
    path : str or PathLike
        Destination; the format follows the extension (``.png``, ``.jpg``,
        ``.jpeg``, ``.exr``). The folder must exist.
    rgb : ndarray, shape (H, W, 3)
        Colour; for PNG/JPEG clipped to ``[0, 1]`` and quantised by rounding to
        ``2**bit_depth − 1`` levels. For EXR written as float32 unchanged.
    bit_depth : {8, 16, 32}
        PNG: 8 or 16 bits per channel. JPEG: 8 only. EXR: 16 writes half
        floats, 8 or 32 write float32.
    alpha : ndarray, shape (H, W), optional
        Straight alpha in ``[0, 1]`` written as a fourth channel (PNG: RGBA,
        EXR: ``A``; not possible for JPEG).
    """
    p = os.fspath(path)
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ImageIOError(f"rgb must have shape (H, W, 3), got {a.shape}")
    if alpha is not None:
        alpha = np.asarray(alpha)
        if alpha.shape != a.shape[:2]:
            raise ImageIOError(f"alpha must have shape {a.shape[:2]}, got {alpha.shape}")
    if bit_depth not in (8, 16, 32):
        raise ImageIOError(f"bit_depth = {bit_depth!r}; allowed: 8, 16 (PNG), 32 (EXR)")
    folder = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(folder):
        raise ImageIOError(f"cannot write {p!r}: folder {folder!r} does not exist")
    ext = os.path.splitext(p)[1].lower()
    if ext in _EXR_EXT:
        ch = {"R": a[..., 0], "G": a[..., 1], "B": a[..., 2]}
        if alpha is not None:
            ch["A"] = alpha
        try:
            write_exr(p, ch, half=(bit_depth == 16))
        except ExrError as exc:
            raise ImageIOError(str(exc)) from exc
        return
    if ext not in _PNG_EXT + _JPEG_EXT:
        raise ImageIOError(f"cannot write {p!r}: unknown extension {ext!r}; "
                           "use .png, .jpg, .jpeg or .exr")
    if bit_depth == 32:
        raise ImageIOError(f"bit_depth = 32 needs an .exr file, not {ext!r}")
    if ext in _JPEG_EXT and (bit_depth != 8 or alpha is not None):
        raise ImageIOError(f"cannot write {p!r}: JPEG holds 8-bit RGB only (no 16 bits, no alpha)")
    full = a if alpha is None else np.concatenate([a, alpha[..., None]], axis=-1)
    maxv = 255.0 if bit_depth == 8 else 65535.0
    q = np.rint(np.clip(np.nan_to_num(full.astype(np.float64)), 0.0, 1.0) * maxv)
    q = q.astype(np.uint8 if bit_depth == 8 else np.uint16)
    try:
        if ext in _JPEG_EXT:
            import imageio.v3 as iio

            iio.imwrite(p, q, quality=95)
        else:
            write_png(p, q, level=6)
    except Exception as exc:
        raise ImageIOError(f"cannot write {p!r}: {exc}") from exc


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(data, zlib.crc32(kind))      # no copy of a large IDAT for its CRC
    return b"".join((struct.pack(">I", len(data)), kind, data, struct.pack(">I", crc)))


#: rows per deflate segment of a PNG (thread-parallel; also what the segment memo keys on)
PNG_BAND_ROWS = 16
#: the memo keeps at most this many bytes of compressed segments (least recently used go)
PNG_MEMO_BYTES = 160 * 2**20
#: and only the segments used by the last this many passes (a texture written, or a base
#: colour remembered): the base's bands and the last result's stay, older results' go
PNG_MEMO_PASSES = 2
_segments: OrderedDict[tuple, list] = OrderedDict()     # key → [segment, adler, last pass]
_segments_bytes = 0
_segments_lock = threading.Lock()
_pass = 0


def _begin_pass() -> None:
    global _pass
    with _segments_lock:
        _pass += 1


def _end_pass() -> None:
    """Drop the segments no pass of the last :data:`PNG_MEMO_PASSES` used."""
    global _segments_bytes
    with _segments_lock:
        old = [k for k, v in _segments.items() if v[2] <= _pass - PNG_MEMO_PASSES]
        for k in old:
            _segments_bytes -= len(_segments.pop(k)[0])


def _adler32_combine(a1: int, a2: int, len2: int) -> int:
    """Adler-32 of A + B from those of A and B (zlib's adler32_combine, RFC 1950)."""
    base = 65521
    rem = len2 % base
    s1 = a1 & 0xFFFF
    s2 = (rem * s1) % base
    s1 = (s1 + (a2 & 0xFFFF) + base - 1) % base
    s2 = (s2 + (a1 >> 16) + (a2 >> 16) + base - rem) % base
    return s1 | (s2 << 16)


def _band_segment(filtered: np.ndarray, level: int) -> tuple[bytes, int, tuple]:
    """(raw deflate of one band ending on a full flush, Adler-32 of the band, memo key).

    A full flush empties the compressor's dictionary, so bands are independent and their
    segments concatenate into one valid zlib stream (RFC 1951 §3.2.4, zlib's Z_FULL_FLUSH).
    Compressing a band is a pure function of its bytes, so finished segments are memoised
    (bounded by :data:`PNG_MEMO_BYTES`): rows that a later run leaves as they were — the skin
    away from the lesions — are not compressed again. Same bytes with or without the memo.
    """
    global _segments_bytes
    data = memoryview(filtered.reshape(-1))
    key = (hashlib.sha1(data).digest(), data.nbytes, level)
    hit = _memo_get(key)
    if hit is not None:
        return hit[0], hit[1], key
    c = zlib.compressobj(level, zlib.DEFLATED, -15)
    seg = (c.compress(data) + c.flush(zlib.Z_FULL_FLUSH), zlib.adler32(data))
    with _segments_lock:
        if key not in _segments:
            _segments[key] = [seg[0], seg[1], _pass]
            _segments_bytes += len(seg[0])
        while _segments_bytes > PNG_MEMO_BYTES and _segments:
            _segments_bytes -= len(_segments.popitem(last=False)[1][0])
    return seg[0], seg[1], key


def _memo_get(key: tuple) -> tuple[bytes, int] | None:
    """The memoised (segment, Adler-32) of ``key``, marked used by this pass; None if gone."""
    with _segments_lock:
        hit = _segments.get(key)
        if hit is None:
            return None
        _segments.move_to_end(key)
        hit[2] = _pass
        return hit[0], hit[1]


def _png_band_keyed(rows, y0: int, h: int, level: int) -> tuple[bytes, int, int, tuple]:
    """:func:`_png_band` and the band's memo key."""
    y1 = min(h, y0 + PNG_BAND_ROWS)
    r = rows(max(0, y0 - 1), y1)
    body = np.empty((y1 - y0, r.shape[1] + 1), np.uint8)
    body[:, 0] = 2
    if y0 == 0:
        body[:, 1:] = r
        body[1:, 1:] -= r[:-1]   # the row above row 0 counts as zeros
    else:
        np.subtract(r[1:], r[:-1], out=body[:, 1:])   # wraps modulo 256 as PNG requires
    seg, adler, key = _band_segment(body, level)
    return seg, adler, body.size, key


def _png_band(rows, y0: int, h: int, level: int) -> tuple[bytes, int, int]:
    """(segment, Adler-32, filtered size) of the band starting at row ``y0`` (Up filter)."""
    return _png_band_keyed(rows, y0, h, level)[:3]


def _png_pieces(h: int, w: int, n: int, depth: int, rows, level: int,
                known: dict | None = None) -> list[bytes]:
    """A whole PNG, as the pieces that make its bytes when joined (written one after the
    other, so no copy of the compressed stream is made), whose scanlines ``rows(y0, y1)``
    gives as (y1 - y0, W·n·depth/8) uint8.

    Every scanline uses the Up filter (good on smooth skin at a fast zlib level). Bands of
    :data:`PNG_BAND_ROWS` rows are filtered and compressed in parallel threads (NumPy and
    zlib release the GIL); a band reads one row above it for its first row's filter.
    ``known``: band start → (memo key, Adler-32, filtered size) of bands whose filtered
    bytes are known to be those of a band already compressed (:func:`write_texture`): their
    segment is taken from the memo without reading the rows, while it is there.
    """
    ctype = {1: 0, 2: 4, 3: 2, 4: 6}[n]

    def band(y0: int) -> tuple[bytes, int, int]:
        k = known.get(y0) if known else None
        if k is not None and k[0][2] == level:
            hit = _memo_get(k[0])
            if hit is not None:
                return hit[0], k[1], k[2]
        return _png_band(rows, y0, h, level)

    starts = range(0, h, PNG_BAND_ROWS)
    workers = min(len(starts), os.cpu_count() or 1, 4)
    _begin_pass()
    try:
        if workers > 1:
            with ThreadPoolExecutor(workers) as pool:
                parts = list(pool.map(band, starts))
        else:
            parts = [band(y) for y in starts]
    finally:
        _end_pass()
    adler = 1
    for _, a, size in parts:
        adler = _adler32_combine(adler, a, size)
    stream = [b"\x78\x01", *(p[0] for p in parts), b"\x03\x00" + struct.pack(">I", adler)]
    length = sum(len(p) for p in stream)
    crc = zlib.crc32(b"IDAT")
    for p in stream:
        crc = zlib.crc32(p, crc)
    head = (_PNG_SIG + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0))
            + struct.pack(">I", length) + b"IDAT")
    return [head, *stream, struct.pack(">I", crc) + _chunk(b"IEND", b"")]


def _png_bytes(h: int, w: int, n: int, depth: int, rows, level: int) -> bytes:
    """The PNG of :func:`_png_pieces` as one bytes object."""
    return b"".join(_png_pieces(h, w, n, depth, rows, level))


def _write_pieces(path, pieces: list[bytes]) -> None:
    with open(os.fspath(path), "wb") as f:
        f.writelines(pieces)


def write_png(path: str | os.PathLike, pixels: np.ndarray, level: int = 1) -> None:
    """Write a uint8 or uint16 ``(H, W, C)`` array (C = 1..4, row 0 = top) as PNG.

    The project's one PNG writer (8 and 16 bits; Pillow would truncate 16-bit RGB).
    Every scanline uses the Up filter (good compression on smooth skin at a fast zlib
    ``level``); bands of rows are compressed in parallel (:func:`_png_bytes`).
    """
    a = np.asarray(pixels)
    if a.ndim == 2:
        a = a[..., None]
    h, w, n = a.shape
    if a.dtype == np.uint8:
        depth, row = 8, a.reshape(h, w * n)
    elif a.dtype == np.uint16:
        depth = 16
        row = a.reshape(h, w * n)
    else:
        raise ImageIOError(f"write_png needs uint8 or uint16 pixels, got {a.dtype}")
    if n not in (1, 2, 3, 4):
        raise ImageIOError(f"write_png needs 1 to 4 channels, got {n}")

    def rows(y0, y1):
        r = row[y0:y1]
        return r if depth == 8 else r.astype(">u2").view(np.uint8)

    _write_pieces(path, _png_pieces(h, w, n, depth, rows, level))


def quantise_inplace(img: np.ndarray, bits: int, channels: int) -> np.ndarray:
    """Float ``[0, 1]`` to uint8/uint16 by rounding; ``img`` (float32) is used as scratch.

    In-place passes avoid 200 MB temporaries on a 4096² texture.
    """
    maxv = np.float32(255.0 if bits == 8 else 65535.0)
    np.clip(img, 0.0, 1.0, out=img)
    img *= maxv
    img += np.float32(0.5)
    return img[..., :channels].astype(np.uint8 if bits == 8 else np.uint16)


def _stored_codes(rgb, y0: int, y1: int) -> np.ndarray | None:
    """Rows ``y0:y1`` of a texture as its own 8-bit codes, when it holds them there: a uint8
    array, or a map whose ``byte_rows(y0, y1)`` gives them (a
    :class:`core.surface.tiles.TiledMap` over a uint8 base, where no lesion tile lies)."""
    if isinstance(rgb, np.ndarray):
        return rgb[y0:y1] if rgb.dtype == np.uint8 else None
    byte_rows = getattr(rgb, "byte_rows", None)
    return None if byte_rows is None else byte_rows(y0, y1)


def _texture_rows(rgb, bits: int, n: int):
    """``rows(y0, y1)`` of a texture quantised per band: no full-size integer copy. Rows
    held as 8-bit codes are written as they are for 8 bits (the same bytes: quantising
    ``codes_to_float(k)`` gives k back for every code)."""
    w = rgb.shape[1]

    def rows(y0, y1):
        if bits == 8:
            k = _stored_codes(rgb, y0, y1)
            if k is not None:
                return np.ascontiguousarray(k[..., :n]).reshape(y1 - y0, w * n)
        q = quantise_inplace(codes_to_float(rgb[y0:y1]), bits, n).reshape(y1 - y0, w * n)
        return q if bits == 8 else q.astype(">u2").view(np.uint8)

    return rows


def remember_texture_rows(rgb: np.ndarray, fmt: str, alpha: bool = False,
                          stop: threading.Event | None = None) -> None:
    """Compress a texture's PNG bands into the segment memo without writing a file.

    Run on the *base colour* in a background thread while the lesions grow: the rows the
    lesions leave unchanged are then already compressed when :func:`write_texture` writes
    the result (same ``fmt`` and ``alpha``), so the one click's PNG costs the changed rows
    only. One band at a time, in this thread; ``stop`` set ends it early. Nothing for EXR.
    """
    if fmt not in ("PNG8", "PNG16"):
        return
    n = 4 if (alpha and rgb.shape[2] == 4) else 3
    bits = 16 if fmt == "PNG16" else 8
    h = rgb.shape[0]
    rows = _texture_rows(rgb, bits, n)
    keys = {}
    _begin_pass()
    try:
        for y0 in range(0, h, PNG_BAND_ROWS):
            if stop is not None and stop.is_set():
                return
            seg, adler, size, key = _png_band_keyed(rows, y0, h, 1)
            keys[y0] = (key, adler, size)
    finally:
        _end_pass()
        _remember_bands(rgb, bits, n, keys)


#: the bands of the last texture remembered: (weak reference to it, its shape and dtype,
#: bits, channels, band start → (memo key, Adler-32, filtered size))
_remembered: tuple | None = None


def _remember_bands(rgb: np.ndarray, bits: int, n: int, keys: dict) -> None:
    global _remembered
    try:
        ref = weakref.ref(rgb)
    except TypeError:                   # not weakly referable: nothing remembered
        return
    with _segments_lock:
        _remembered = (ref, rgb.shape, rgb.dtype, bits, n, keys)


def _background_bands(rgb, bits: int, n: int) -> dict | None:
    """For a map held as a remembered base plus changed tiles (``background`` and
    ``touched_rows``, as :class:`core.surface.tiles.TiledMap`): the remembered base's keys of
    the bands whose rows, and the row above them, no tile touches — their filtered bytes
    are the base's. None otherwise. The base must not have changed since it was remembered
    (the pipeline never modifies its inputs)."""
    bg, touched = getattr(rgb, "background", None), getattr(rgb, "touched_rows", None)
    with _segments_lock:
        rem = _remembered
    if bg is None or touched is None or rem is None:
        return None
    ref, shape, dtype, rbits, rn, keys = rem
    if ref() is not bg or bg.shape != shape or bg.dtype != dtype or (rbits, rn) != (bits, n):
        return None
    starts = np.fromiter(keys, np.int64, len(keys))
    flags = touched(np.maximum(starts - 1, 0), np.minimum(starts + PNG_BAND_ROWS, rgb.shape[0]))
    return {y0: k for (y0, k), t in zip(keys.items(), flags.tolist()) if not t}


@contextlib.contextmanager
def texture_rows_parked() -> Iterator[None]:
    """While the ``with`` block runs, the segment memo waits in an anonymous temporary file
    (deleted when closed) instead of the process's memory; afterwards it is back as it was
    (what was added meanwhile kept too, the byte bound kept). Same bytes are written.

    For the moment a click needs the most memory (the add-on's float buffer of Blender's
    pixels, 256 MB at 4K): the memo, ~22 MB at 4K and ~120 MB at 8K between clicks, then
    costs a 20 ms round trip through the file system instead of adding to the peak. Freed
    segments return to the system only when the heap is trimmed (the add-on does).
    """
    global _segments_bytes
    with _segments_lock:
        parked = list(_segments.items())
        _segments.clear()
        _segments_bytes = 0
    if not parked:
        yield
        return
    f = tempfile.TemporaryFile()
    index = []
    try:
        for key, (seg, adler, last) in parked:
            f.write(seg)
            index.append((key, len(seg), adler, last))
        parked.clear()
        del seg
        yield
    finally:
        f.seek(0)
        back = OrderedDict((key, [f.read(n), adler, last]) for key, n, adler, last in index)
        f.close()
        with _segments_lock:
            for key, v in _segments.items():      # added meanwhile: newer, so after
                back.pop(key, None)
                back[key] = v
            _segments.clear()
            _segments.update(back)
            _segments_bytes = sum(len(v[0]) for v in _segments.values())
            while _segments_bytes > PNG_MEMO_BYTES and _segments:
                _segments_bytes -= len(_segments.popitem(last=False)[1][0])


def write_texture(path: str | os.PathLike, rgb: np.ndarray, fmt: str, alpha: bool = False) -> None:
    """Write a texture (row 0 = top): ``fmt`` is "PNG8", "PNG16" or "EXR".

    ``rgb`` is (H, W, 3) or (H, W, 4) float32, or uint8 8-bit codes standing for
    :func:`core.io.codes.codes_to_float` of them (a TiledMap over such a base); the fourth
    channel is written as alpha only when ``alpha`` is True. PNG values are written as given
    (already in the file's encoding), quantised band by band (``rgb`` is left as it was;
    8-bit codes go to a PNG8 as they are); EXR gets scene-linear float32 R, G, B (, A).
    """
    if fmt not in ("PNG8", "PNG16", "EXR"):
        raise ImageIOError(f"fmt = {fmt!r}; allowed: 'PNG8', 'PNG16', 'EXR'")
    n = 4 if (alpha and rgb.shape[2] == 4) else 3
    if fmt == "EXR":
        if isinstance(rgb, np.ndarray) and rgb.dtype == np.uint8:
            rgb = codes_to_float(rgb)
        write_exr(path, {c: rgb[..., i] for i, c in enumerate("RGBA"[:n])})
        return
    bits = 16 if fmt == "PNG16" else 8
    try:
        _write_pieces(path, _png_pieces(*rgb.shape[:2], n, bits, _texture_rows(rgb, bits, n), 1,
                                        _background_bands(rgb, bits, n)))
    except OSError as exc:
        raise ImageIOError(f"cannot write {os.fspath(path)!r}: {exc}") from exc

