"""Float maps on disk: OpenEXR read and write at the edge of the pipeline.

The simulation (thesis §4.3) and the renderer (thesis §5.2) produce float32
fields; this module is the only place that turns them into files. Row 0 of every
array here is the *top* row of the image, as OpenEXR stores it.

ZIP files (the default) are written here, tiled, without the OpenEXR library
(:func:`_write_tiled_zip`, layout of the OpenEXR file-format document, "Technical
Introduction" and "OpenEXR File Layout"): a density map is one constant (M_d) away from
the lesions, so almost every 64² tile is constant, and a constant tile's compressed bytes
depend only on its values — they are computed once and repeated. Work then grows with the
lesions' area, not with the texture. Other compressions go through the OpenEXR bindings.
"""
from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor

import numpy as np

__all__ = ["write_exr", "read_exr", "ExrError", "TILE"]

#: tile edge of the ZIP files written here (texels)
TILE = 64
_ZIP_LEVEL = 1          # fastest; on density maps also smaller than OpenEXR's default 4
_POOL_MIN_TILES = 8     # fewer changed tiles in a tile row: compress them in this thread


class ExrError(ValueError):
    """An EXR file could not be read or written; the message says why."""


def write_exr(path: str | os.PathLike, channels: Mapping[str, np.ndarray], *,
              half: bool = False, compression: str = "ZIP") -> None:
    """Write named 2-D float channels of one shape to an OpenEXR file.

    Parameters
    ----------
    path : str or PathLike
        Destination file; its folder must exist and be writable.
    channels : mapping of str to ndarray (H, W)
        Channel name to array; every array must have the same 2-D shape.
        Values are stored as float32 (or half with ``half=True``).
    half : bool
        Store 16-bit half floats instead of 32-bit floats.
    compression : str
        An OpenEXR compression name without the suffix: ``"ZIP"`` (tiled, written
        here; cost grows with the non-constant area), ``"PIZ"``, ``"NO"`` ... (scanline
        files through the OpenEXR bindings).
    """
    if not channels:
        raise ExrError("write_exr needs at least one channel")
    shapes = {np.shape(a) for a in channels.values()}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2:
        raise ExrError(f"EXR channels must be 2-D arrays of one shape, got shapes {sorted(shapes)}")
    folder = os.path.dirname(os.path.abspath(os.fspath(path)))
    if not os.path.isdir(folder):
        raise ExrError(f"cannot write {os.fspath(path)!r}: folder {folder!r} does not exist")
    if compression.upper() == "ZIP":
        if 0 in next(iter(shapes)):
            raise ExrError(f"EXR channels must not be empty, got shape {next(iter(shapes))}")
        try:
            pieces = _tiled_zip_pieces(channels, half)
            with open(os.fspath(path), "wb") as f:
                f.writelines(pieces)
        except OSError as exc:
            raise ExrError(f"cannot write EXR {os.fspath(path)!r}: {exc}") from exc
        return
    import OpenEXR

    dtype = np.float16 if half else np.float32
    data = {name: np.ascontiguousarray(np.asarray(a, dtype=dtype)) for name, a in channels.items()}
    comp = getattr(OpenEXR, f"{compression.upper()}_COMPRESSION", None)
    if comp is None:
        raise ExrError(f"unknown EXR compression {compression!r}")
    header = {"compression": comp, "type": OpenEXR.scanlineimage}
    try:
        with OpenEXR.File(header, data) as f:
            f.write(os.fspath(path))
    except Exception as exc:  # OpenEXR raises plain RuntimeError/OSError
        raise ExrError(f"cannot write EXR {os.fspath(path)!r}: {exc}") from exc


# --------------------------------------------------------------------------- tiled ZIP writer

def _attr(name: str, kind: str, value: bytes) -> bytes:
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value


def _header(names: list[str], h: int, w: int, ptype: int) -> bytes:
    """Magic, version (tiled) and the header attributes of a one-level ZIP tiled file."""
    chlist = b"".join(n.encode() + b"\0" + struct.pack("<iB3xii", ptype, 0, 1, 1)
                      for n in names) + b"\0"
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    attrs = [("channels", "chlist", chlist), ("compression", "compression", b"\x03"),
             ("dataWindow", "box2i", box), ("displayWindow", "box2i", box),
             ("lineOrder", "lineOrder", b"\x00"), ("pixelAspectRatio", "float",
                                                   struct.pack("<f", 1.0)),
             ("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0)),
             ("screenWindowWidth", "float", struct.pack("<f", 1.0)),
             ("tiles", "tiledesc", struct.pack("<IIB", TILE, TILE, 0))]
    version = 2 | 0x200 | (0x400 if any(len(n) > 31 for n in names) else 0)
    return (b"\x76\x2f\x31\x01" + struct.pack("<i", version)
            + b"".join(_attr(*a) for a in attrs) + b"\0")


def _zip_block(raw: np.ndarray) -> bytes:
    """OpenEXR's ZIP compressor on one block of bytes: split even/odd bytes, delta-code,
    deflate; kept raw when that is not smaller (the reader tells them apart by size)."""
    n = raw.size
    t = np.empty(n, np.uint8)
    half = (n + 1) // 2
    t[:half] = raw[0::2]
    t[half:] = raw[1::2]
    d = t.copy()
    d[1:] -= t[:-1]
    d[1:] += np.uint8(128)
    out = zlib.compress(d.tobytes(), _ZIP_LEVEL)
    return out if len(out) < n else raw.tobytes()


def _held_tiles(channels: Mapping[str, np.ndarray], names: list[str], r: int, tx: int, dt,
                ut) -> tuple[np.ndarray, np.ndarray] | None:
    """For channels held as a constant plus tiles of :data:`TILE`² (``constant_tiles(r)`` and
    ``fill``, as :class:`core.surface.tiles.TiledMap` with no background): the tile columns
    of tile row ``r`` that no channel holds (constant) and each channel's constant bits;
    None when some channel is a plain array."""
    held = np.zeros(tx, bool)
    fills = np.empty(len(names), ut)
    for k, n in enumerate(names):
        a = channels[n]
        if getattr(a, "tile", None) != TILE or not hasattr(a, "constant_tiles"):
            return None
        free = a.constant_tiles(r)
        if free is None:
            return None
        held |= ~free
        fills[k] = np.ascontiguousarray(np.asarray(a.fill)[None], dtype=dt).view(ut)[0]
    return held, fills


def _strip_tiles(channels, names, y0: int, y1: int, w: int, tx: int, dt, ut):
    """(constant per tile column, first bits per channel and column, column → block) of one
    tile row read as whole strips; a block is (th, channels, tw) bytes: each line's
    channels in file order."""
    th, wf = y1 - y0, (w // TILE) * TILE
    strips = [np.ascontiguousarray(np.asarray(channels[n][y0:y1]), dtype=dt).view(ut)
              for n in names]
    const = np.ones(tx, bool)
    firsts = np.empty((len(names), tx), ut)
    for k, s in enumerate(strips):
        if wf:
            full = s[:, :wf].reshape(th, wf // TILE, TILE)
            const[:wf // TILE] &= (full == full[:1, :, :1]).all(axis=(0, 2))
            firsts[k, :wf // TILE] = full[0, :, 0]
        if wf < w:
            const[-1] &= bool((s[:, wf:] == s[0, wf]).all())
            firsts[k, -1] = s[0, wf]
    blocks = {c: np.stack([s[:, c * TILE:(c + 1) * TILE] for s in strips], axis=1)
              .view(np.uint8).reshape(-1) for c in range(tx) if not const[c]}
    return const, firsts, blocks


def _sparse_tiles(channels, names, y0: int, y1: int, w: int, known, dt, ut):
    """:func:`_strip_tiles` reading only the tiles some channel holds (the others are each
    channel's constant): the same constants, bits and blocks."""
    held, fills = known
    const = np.ones(held.size, bool)
    firsts = np.repeat(fills[:, None], held.size, axis=1)
    blocks = {}
    for c in np.flatnonzero(held).tolist():
        c0, c1 = c * TILE, min(w, (c + 1) * TILE)
        tiles = [np.ascontiguousarray(np.asarray(channels[n][y0:y1, c0:c1]), dtype=dt).view(ut)
                 for n in names]
        firsts[:, c] = [t[0, 0] for t in tiles]
        if all((t == t[0, 0]).all() for t in tiles):
            continue
        const[c] = False
        blocks[c] = np.stack(tiles, axis=1).view(np.uint8).reshape(-1)
    return const, firsts, blocks


def _tiled_zip_pieces(channels: Mapping[str, np.ndarray], half: bool) -> list[bytes]:
    """The whole file, as pieces written one after the other (no copy of the tiles). Per
    tile: each line's channels in name order (OpenEXR sorts them).

    Constant tiles are found by comparing bit patterns (so -0.0, 0.0 and NaNs stay as
    given) and share one compressed payload per distinct value set.
    """
    names = sorted(channels, key=lambda s: s.encode())
    dt, ut = (np.dtype("<f2"), np.uint16) if half else (np.dtype("<f4"), np.uint32)
    h, w = np.shape(channels[names[0]])
    ty, tx = -(-h // TILE), -(-w // TILE)
    wf = (w // TILE) * TILE
    head = _header(names, h, w, 1 if half else 2)
    chunks: list[bytes] = []
    const_cache: dict[tuple, bytes] = {}
    pool = ThreadPoolExecutor(max(1, min(4, os.cpu_count() or 1)))
    try:
        for r in range(ty):
            y0, y1 = r * TILE, min(h, (r + 1) * TILE)
            th = y1 - y0
            known = _held_tiles(channels, names, r, tx, dt, ut)
            if known is None:
                const, firsts, blocks = _strip_tiles(channels, names, y0, y1, w, tx, dt, ut)
            else:
                const, firsts, blocks = _sparse_tiles(channels, names, y0, y1, w, known, dt, ut)
            todo = [c for c in range(tx) if not const[c]]
            payload: dict[int, bytes] = {}
            if todo:
                blocks = [blocks[c] for c in todo]
                if len(todo) >= _POOL_MIN_TILES:
                    payload = dict(zip(todo, pool.map(_zip_block, blocks)))
                else:
                    payload = {c: _zip_block(b) for c, b in zip(todo, blocks)}
            for c in range(tx):
                tw = min(w, (c + 1) * TILE) - c * TILE
                if const[c]:
                    key = (tuple(firsts[:, c].tolist()), th, tw)
                    data = const_cache.get(key)
                    if data is None:
                        tile = np.empty((th, len(names), tw), ut)
                        tile[:] = firsts[:, c][None, :, None]
                        data = const_cache[key] = _zip_block(tile.view(np.uint8).reshape(-1))
                else:
                    data = payload[c]
                chunks.append(struct.pack("<iiiii", c, r, 0, 0, len(data)) + data)
    finally:
        pool.shutdown()
    pos = len(head) + 8 * len(chunks)
    offsets = np.empty(len(chunks), "<u8")
    for i, ch in enumerate(chunks):
        offsets[i] = pos
        pos += len(ch)
    return [head, offsets.tobytes(), *chunks]


def read_exr(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every channel of an OpenEXR file as float32 arrays (row 0 = top).

    Multi-channel groups (e.g. ``RGB`` stored interleaved by the bindings) are
    split into their single channels ``R``, ``G``, ``B``.
    """
    import OpenEXR

    p = os.fspath(path)
    if not os.path.isfile(p):
        raise ExrError(f"EXR file {p!r} does not exist")
    try:
        with OpenEXR.File(p, separate_channels=True) as f:
            chans = f.channels()
            out = {name: np.asarray(ch.pixels, dtype=np.float32).copy() for name, ch in chans.items()}
    except Exception as exc:
        raise ExrError(f"cannot read {p!r} as OpenEXR: {exc}") from exc
    return out
