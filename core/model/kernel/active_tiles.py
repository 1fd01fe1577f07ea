"""Active tiles: the parts of the grid that differ from healthy skin, and the boxes stepped.

Cost follows the lesions (issue #3): the grid is cut into TILE×TILE tiles and only
tiles that differ from healthy skin (thesis §4.3: healthy skin is a fixed point of
the update), dilated by one tile, are stepped, as rectangular boxes separated by at
least one healthy tile so that each box's ring is healthy.

:class:`ActiveTiles` tracks the active tiles of one job and plans its boxes; the
stepper reports the tiles still active after each interval (:func:`mark_tiles`).
"""
from __future__ import annotations

import numpy as np

from .layout import TILE

__all__ = ["ActiveTiles", "SLACK", "mark_tiles", "nonzero_elements"]

SLACK = 1   # tiles a new box is grown by on each side where there is room (see fit_boxes)


def _tile_any(a: np.ndarray) -> np.ndarray:
    """Tiles of ``a`` holding a non-zero element (bitwise ORs of integer flags stay integer:
    no cast to bool of the whole box, about twice as fast as logical_or per interval)."""
    rs, cs = np.arange(0, a.shape[0], TILE), np.arange(0, a.shape[1], TILE)
    if a.dtype == bool or a.dtype.kind not in "iu":
        return np.logical_or.reduceat(np.logical_or.reduceat(a, rs, axis=0), cs, axis=1)
    return np.bitwise_or.reduceat(np.bitwise_or.reduceat(a, rs, axis=0), cs, axis=1) != 0


def mark_tiles(active: np.ndarray, r0: int, c0: int, a: np.ndarray) -> None:
    """OR into ``active`` the tiles holding a non-zero element of ``a``, the elements of a
    tile-aligned box whose first element is (r0, c0)."""
    t = _tile_any(a)
    active[r0 // TILE:r0 // TILE + t.shape[0], c0 // TILE:c0 // TILE + t.shape[1]] |= t


def nonzero_elements(fields, shape: tuple[int, int], box=None) -> np.ndarray:
    """Elements of ``box`` (default: the grid) where some padded deviation field is not 0."""
    H, W = shape
    r0, r1, c0, c1 = box or (0, H, 0, W)
    nz = np.zeros((r1 - r0, c1 - c0), bool)
    for G in fields.values():
        nz |= G[r0 + 1:r1 + 1, c0 + 1:c1 + 1] != 0
    return nz


class ActiveTiles:
    """The active tiles of a grid and the boxes planned from them (issue #3).

    ``active`` holds the tiles that differ from healthy skin after the last interval
    (set it with :meth:`update`); ``forced`` (an (H, W) bool array) the elements where
    healthy skin is not a fixed point, whose tiles are always active.
    """

    def __init__(self, shape: tuple[int, int], periodic: bool, forced: np.ndarray) -> None:
        H, W = shape
        self.shape, self._periodic = (H, W), periodic
        self.tiles_shape = (-(-H // TILE), -(-W // TILE))
        self.forced_tiles = self.tiles_of(forced)
        self.active = self.forced_tiles.copy()
        self._last_plan = None

    def tiles_of(self, a: np.ndarray) -> np.ndarray:
        """Tiles holding any True element of a sparse (H, W) mask (cost follows the Trues)."""
        t = np.zeros(self.tiles_shape, bool)
        idx = np.flatnonzero(a)
        if idx.size:
            W = a.shape[1]
            t[(idx // W) // TILE, (idx % W) // TILE] = True
        return t

    def update(self, active: np.ndarray) -> None:
        """The tiles found active after an interval (the forced ones are added)."""
        self.active = active | self.forced_tiles

    def _dilate(self, t: np.ndarray) -> np.ndarray:
        """Tiles within one tile (8-neighbourhood) of ``t``, wrapping on a periodic grid
        (slices, not np.roll: this runs every interval on a small array)."""
        out = t.copy()
        for axis in (0, 1):
            src = out.copy()
            o, s = (out, src) if axis == 0 else (out.T, src.T)
            o[1:] |= s[:-1]
            o[:-1] |= s[1:]
            if self._periodic:
                o[0] |= s[-1]
                o[-1] |= s[0]
        return out

    def plan(self, extra_tiles: np.ndarray | None, mode: str) -> list | None:
        """Boxes to step for the next interval, or None for dense stepping.

        ``extra_tiles``: tiles that this interval's mutation events reach; ``mode``:
        "dense" (always None), "sparse" (always boxes) or "auto" (dense when the boxes
        would cover more than 45 % of the grid).
        """
        if mode == "dense":
            return None
        if extra_tiles is None and self._last_plan is not None and self._last_plan[1] == mode and \
                np.array_equal(self._last_plan[0], self.active):
            return self._last_plan[2]
        key = self.active.copy()
        active = self._dilate(self.active) | self.forced_tiles
        if extra_tiles is not None:
            active |= self._dilate(extra_tiles)
        if not active.any():
            return []
        if self._periodic and (active[0].any() or active[-1].any() or active[:, 0].any()
                               or active[:, -1].any()):
            if extra_tiles is None:
                self._last_plan = (key, mode, None)
            return None  # a box touching a periodic border would need a wrapped ring
        boxes = None if (mode == "auto" and active.mean() > 0.45) else self._boxes_from_tiles(active)
        if extra_tiles is None:
            self._last_plan = (key, mode, boxes)
        return boxes

    def _boxes_from_tiles(self, active: np.ndarray) -> list[tuple[int, int, int, int]]:
        """Split the active tiles into boxes separated by at least one inactive tile row
        or column (recursive XY cut), so that the ring around each box is healthy."""
        H, W = self.shape
        out: list[tuple[int, int, int, int]] = []

        def cut(r0, r1, c0, c1, axis):
            sub = active[r0:r1, c0:c1]
            rows, cols = np.flatnonzero(sub.any(axis=1)), np.flatnonzero(sub.any(axis=0))
            if rows.size == 0:
                return
            r0, r1, c0, c1 = r0 + rows[0], r0 + rows[-1] + 1, c0 + cols[0], c0 + cols[-1] + 1
            for ax in (axis, 1 - axis):
                idx = np.flatnonzero(active[r0:r1, c0:c1].any(axis=1 - ax))
                gaps = np.flatnonzero(np.diff(idx) > 1)
                if gaps.size:
                    g = gaps[0]
                    if ax == 0:
                        cut(r0, r0 + idx[g] + 1, c0, c1, 1)
                        cut(r0 + idx[g + 1], r1, c0, c1, 1)
                    else:
                        cut(r0, r1, c0, c0 + idx[g] + 1, 0)
                        cut(r0, r1, c0 + idx[g + 1], c1, 0)
                    return
            out.append((r0 * TILE, min(r1 * TILE, H), c0 * TILE, min(c1 * TILE, W)))

        cut(0, active.shape[0], 0, active.shape[1], 0)
        return sorted(out)

    def fit_boxes(self, boxes: list, old: list) -> list:
        """The boxes to step for the planned ``boxes``: an old box that holds a planned one is
        kept; a new one is grown by ``SLACK`` tiles on each side where that keeps it clear of
        the grid's edge (periodic grids) and one tile away from every other box.

        A box's elements outside the planned one are healthy and stay so (healthy skin is a
        fixed point of the update, thesis §4.3), so the result does not change; a growing
        lesion's box is rebuilt (its update compiled, its coefficients computed) about
        ``SLACK + 1`` times less often.
        """
        H, W = self.shape
        # a periodic grid's first and last tile rows and columns stay out of every box
        lo = TILE if self._periodic else 0
        hi_r, hi_c = ((H - 1) // TILE * TILE, (W - 1) // TILE * TILE) if self._periodic else (H, W)

        def clear(b, others):     # b and each other box at least one tile apart
            return all(b[0] >= o[1] + TILE or o[0] >= b[1] + TILE or b[2] >= o[3] + TILE or o[2] >= b[3] + TILE
                       for o in others)

        out: list = []
        for i, b in enumerate(boxes):
            rest = out + boxes[i + 1:]
            hold = [o for o in old if o[0] <= b[0] and o[1] >= b[1] and o[2] <= b[2] and o[3] >= b[3]]
            if hold and clear(hold[0], rest):
                out.append(hold[0])
                continue
            s = SLACK * TILE
            g = (max(b[0] - s, min(lo, b[0])), min(b[1] + s, max(hi_r, b[1])),
                 max(b[2] - s, min(lo, b[2])), min(b[3] + s, max(hi_c, b[3])))
            out.append(g if clear(g, rest) else b)
        return out

