"""Full-size output maps held as a background plus the tiles the lesions changed.

A texture's output maps (:mod:`core.surface.outputs`) differ from their healthy values only
near the lesions: at 4096² with 30 lentigines about 2 % of the texels. Held densely they were
most of a click's memory (the colour map's copy of the base 192 MB, density and ids 64 MB
each, the mask 16 MB, their float32 copies for the EXR; docs/performance.md). A
:class:`TiledMap` is the same map as the base image it is computed from (or a constant)
plus dense tiles of :data:`TILE`² texels wherever a texel was written, so memory and work
follow the changed area. Reading a window (``m[r0:r1, c0:c1]``, a row band ``m[y0:y1]``)
gives a new dense array, exactly what the dense map would hold there; assigning a window
writes it (the padding of :func:`core.surface.composite.pad_maps`); ``np.asarray(m)`` is the
whole dense map, and NumPy functions and operators see that dense map, so a TiledMap stands
in for the array it replaces (bit for bit: same values, same dtype). The writers
(:func:`core.io.images.write_texture`, :func:`core.io.exr.write_exr`) read it a band of rows
at a time and never hold a full-size copy.

Not in the thesis: the storage of its outputs (§5.3) only.
"""
from __future__ import annotations

import numpy as np

from ..io.codes import codes_to_float

__all__ = ["TILE", "TiledMap", "count_nonzero"]

#: tile edge in texels (the tile of the data EXR, :data:`core.io.exr.TILE`)
TILE = 64


class TiledMap(np.lib.mixins.NDArrayOperatorsMixin):
    """An (H, W) or (H, W, C) map: a background with dense tiles where texels were written.

    Parameters
    ----------
    shape : (H, W) or (H, W, C)
    dtype : the map's dtype (what the dense map would have).
    fill : scalar background where ``background`` is None (M_d, 0, False).
    background : array of ``shape`` or None
        The values of every texel no tile holds, cast to ``dtype`` when read (the base
        colour for the colour map). A uint8 background of a float map holds 8-bit codes and
        is read as :func:`core.io.codes.codes_to_float` of them (a byte image's base colour,
        a quarter of the float32 memory). Kept by reference: it must not change while the
        map is used (the pipeline never modifies its inputs).

    Attributes
    ----------
    tiles : dict tile index → (th, tw[, C]) array; tile index = ty · ntx + tx, tile (ty, tx)
        covering rows ty·TILE … and columns tx·TILE … (edge tiles are smaller).
    """

    def __init__(self, shape, dtype, fill=0, background: np.ndarray | None = None,
                 tile: int = TILE):
        self.shape = tuple(int(s) for s in shape)
        if len(self.shape) not in (2, 3):
            raise ValueError(f"a TiledMap is (H, W) or (H, W, C), got shape {self.shape}")
        self.dtype = np.dtype(dtype)
        self.fill = np.array(fill, self.dtype)[()]
        if background is not None and np.shape(background) != self.shape:
            raise ValueError(f"background has shape {np.shape(background)}, the map {self.shape}")
        self.background = background
        self.tile = int(tile)
        self.nty = -(-self.shape[0] // self.tile)
        self.ntx = -(-self.shape[1] // self.tile)
        self.tiles: dict[int, np.ndarray] = {}

    # ---------------------------------------------------------------- array-like basics
    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def __len__(self) -> int:
        return self.shape[0]

    def __repr__(self) -> str:
        return (f"TiledMap(shape={self.shape}, dtype={self.dtype}, tiles={len(self.tiles)} of "
                f"{self.nty * self.ntx})")

    def __getattr__(self, name: str):
        # ndarray methods (sum, max, astype, ...) on the dense map; only once constructed
        if name.startswith("_") or "tiles" not in self.__dict__ or not hasattr(np.ndarray, name):
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(np.asarray(self), name)

    def __array__(self, dtype=None, copy=None):
        out = self._background(0, self.shape[0], 0, self.shape[1])
        for k, t in self.tiles.items():
            r0, c0 = (k // self.ntx) * self.tile, (k % self.ntx) * self.tile
            out[r0:r0 + t.shape[0], c0:c0 + t.shape[1]] = t
        return out if dtype is None else out.astype(dtype, copy=False)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if any(isinstance(o, TiledMap) for o in kwargs.get("out", ())):
            return NotImplemented          # in-place operators: Python falls back to a = a op b
        inputs = tuple(np.asarray(x) if isinstance(x, TiledMap) else x for x in inputs)
        return getattr(ufunc, method)(*inputs, **kwargs)

    def copy(self) -> "TiledMap":
        """A copy with its own tiles (the background is shared, never written)."""
        out = TiledMap(self.shape, self.dtype, self.fill, self.background, self.tile)
        out.tiles = {k: t.copy() for k, t in self.tiles.items()}
        return out

    # ---------------------------------------------------------------- tiles
    def tile_bounds(self, k: int) -> tuple[int, int, int, int]:
        """(r0, r1, c0, c1) of tile ``k``."""
        r0, c0 = (k // self.ntx) * self.tile, (k % self.ntx) * self.tile
        return r0, min(self.shape[0], r0 + self.tile), c0, min(self.shape[1], c0 + self.tile)

    def _background(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """A new dense array: the background of the window."""
        if self.background is None:
            return np.full((r1 - r0, c1 - c0) + self.shape[2:], self.fill, self.dtype)
        if self._codes():
            return codes_to_float(self.background[r0:r1, c0:c1], self.dtype)
        return np.array(self.background[r0:r1, c0:c1], dtype=self.dtype, copy=True)

    def _codes(self) -> bool:
        """Whether the background holds 8-bit codes of a float map."""
        return self.dtype.kind == "f" and getattr(self.background, "dtype", None) == np.uint8

    def byte_rows(self, y0: int, y1: int) -> np.ndarray | None:
        """Rows ``y0:y1`` as the background's own 8-bit codes (a view) when the background
        holds codes and no tile lies in those rows, else None: the PNG writer
        (:func:`core.io.images.write_texture`) then writes them without quantising."""
        if not self._codes() or self.touched_rows(y0, y1):
            return None
        return self.background[y0:y1]

    def _tile(self, k: int) -> np.ndarray:
        t = self.tiles.get(k)
        if t is None:
            t = self.tiles[k] = self._background(*self.tile_bounds(k))
        return t

    def scatter(self, rows: np.ndarray, cols: np.ndarray, values: np.ndarray,
                channels: slice | None = None) -> None:
        """``m[rows, cols(, channels)] = values`` for (K,) texel coordinates (no repeats);
        values (K,) or (K, c). Work follows the texels: one pass per touched tile."""
        rows = np.asarray(rows, np.int64).ravel()
        cols = np.asarray(cols, np.int64).ravel()
        if not rows.size:
            return
        values = np.asarray(values)
        tid = (rows // self.tile) * self.ntx + cols // self.tile
        order = np.argsort(tid, kind="stable")
        ts = tid[order]
        cuts = np.flatnonzero(ts[1:] != ts[:-1]) + 1
        starts, ends = np.r_[0, cuts], np.r_[cuts, ts.size]
        for k, s, e in zip(ts[starts].tolist(), starts.tolist(), ends.tolist()):
            idx = order[s:e]
            t = self._tile(k)
            r0, _, c0, _ = self.tile_bounds(k)
            if channels is None:
                t[rows[idx] - r0, cols[idx] - c0] = values[idx]
            else:
                t[rows[idx] - r0, cols[idx] - c0, channels] = values[idx]

    def touched_rows(self, y0, y1):
        """Whether any tile holds texels of rows ``y0:y1`` (else they are the background);
        ``y0``, ``y1`` ints (a bool) or int arrays of row ranges (a bool array)."""
        held = np.zeros(self.nty + 1, np.int64)
        held[np.unique(np.fromiter(self.tiles, np.int64, len(self.tiles)) // self.ntx) + 1] = 1
        held = np.cumsum(held)            # held[t]: tile rows before t that hold a tile
        t0 = np.clip(np.asarray(y0) // self.tile, 0, self.nty)
        t1 = np.clip(-(-np.asarray(y1) // self.tile), 0, self.nty)
        out = held[t1] > held[t0]
        return bool(out) if out.ndim == 0 else out

    def constant_tiles(self, ty: int) -> np.ndarray | None:
        """(ntx,) bool of tile row ``ty``: True where the tile is the constant ``fill`` (no
        tile held, no background array); None when the background is an array."""
        if self.background is not None:
            return None
        out = np.ones(self.ntx, bool)
        keys = np.fromiter(self.tiles, np.int64, len(self.tiles))
        out[keys[keys // self.ntx == ty] % self.ntx] = False
        return out

    # ---------------------------------------------------------------- windows
    def _window(self, key):
        """(r0, r1, c0, c1, rest) of a key of row/column slices (step 1), else None."""
        if not isinstance(key, tuple):
            key = (key,)
        if key and key[-1] is Ellipsis and len(key) > 2:
            key = key[:-1]
        head = key[:2]
        if not head or not all(isinstance(s, slice) and s.step in (None, 1) for s in head):
            return None
        r0, r1, _ = head[0].indices(self.shape[0])
        c0, c1, _ = (head[1] if len(head) > 1 else slice(None)).indices(self.shape[1])
        return r0, max(r0, r1), c0, max(c0, c1), key[2:]

    def read(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """A new dense array of the window rows r0:r1, columns c0:c1."""
        out = self._background(r0, r1, c0, c1)
        if not self.tiles or r1 <= r0 or c1 <= c0:
            return out
        T = self.tile
        for ty in range(r0 // T, -(-r1 // T)):
            for tx in range(c0 // T, -(-c1 // T)):
                t = self.tiles.get(ty * self.ntx + tx)
                if t is None:
                    continue
                a0, a1 = max(r0, ty * T), min(r1, ty * T + t.shape[0])
                b0, b1 = max(c0, tx * T), min(c1, tx * T + t.shape[1])
                out[a0 - r0:a1 - r0, b0 - c0:b1 - c0] = t[a0 - ty * T:a1 - ty * T,
                                                          b0 - tx * T:b1 - tx * T]
        return out

    def __getitem__(self, key):
        w = self._window(key)
        if w is None:
            return np.asarray(self)[key]
        r0, r1, c0, c1, rest = w
        out = self.read(r0, r1, c0, c1)
        return out[(slice(None), slice(None)) + rest] if rest else out

    def __setitem__(self, key, value) -> None:
        w = self._window(key)
        if w is None or w[4]:
            raise TypeError("a TiledMap is assigned by windows m[r0:r1, c0:c1] only; "
                            "np.asarray(m) gives a dense copy to index freely")
        r0, r1, c0, c1, _ = w
        if r1 <= r0 or c1 <= c0:
            return
        value = np.broadcast_to(np.asarray(value), (r1 - r0, c1 - c0) + self.shape[2:])
        T = self.tile
        for ty in range(r0 // T, -(-r1 // T)):
            for tx in range(c0 // T, -(-c1 // T)):
                t = self._tile(ty * self.ntx + tx)
                a0, a1 = max(r0, ty * T), min(r1, ty * T + t.shape[0])
                b0, b1 = max(c0, tx * T), min(c1, tx * T + t.shape[1])
                t[a0 - ty * T:a1 - ty * T, b0 - tx * T:b1 - tx * T] = \
                    value[a0 - r0:a1 - r0, b0 - c0:b1 - c0]


def count_nonzero(m) -> int:
    """``np.count_nonzero(m)`` without a dense copy of a constant-background TiledMap."""
    if not isinstance(m, TiledMap) or m.background is not None:
        return int(np.count_nonzero(m))
    held = sum(int(np.count_nonzero(t)) for t in m.tiles.values())
    area = sum(t.shape[0] * t.shape[1] for t in m.tiles.values())
    per = int(np.prod(m.shape[2:], dtype=np.int64))
    return held + (m.shape[0] * m.shape[1] - area) * per * int(bool(m.fill))
