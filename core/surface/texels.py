"""Mesh arrays and texel maps: which surface point every texel of a UV atlas shows.

The surface pipeline (thesis §5.2, "mapping the scale of the simulation results", carried from
a flat photograph to a UV-mapped character) needs, for each texel, the 3-D point of skin it
shows, its normal and how many millimetres of skin it covers. Texels are found by rasterising
triangles in UV space; everything is vectorised over triangles and texels.

Conventions (docs/ARCHITECTURE.md): row 0 is the **top** row of the image, so texel
``(row, col)`` of an ``(H, W)`` image has its centre at ``u = (col + 0.5) / W``,
``v = 1 - (row + 0.5) / H``. Positions are in millimetres in the object's world frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io.codes import codes_to_float

UDIM_MESSAGE = "UV maps spanning UDIM tiles are not supported yet"

__all__ = ["MeshArrays", "TexelSamples", "TexelMap", "UDIM_MESSAGE", "triangle_areas_mm2",
           "vertex_normals", "uv_islands", "rasterize", "build_texel_map", "uv_overlap_fraction",
           "uv_islands_overlap", "make_atlas", "sample_uv", "transfer_base_colour", "udim_tiles"]


@dataclass(frozen=True)
class MeshArrays:
    """A triangulated mesh as arrays, in millimetres (thesis §5.2 needs real sizes).

    Attributes
    ----------
    positions_mm : (V, 3) float64
        Vertex positions in mm, object→world scale and scene unit already applied.
    triangles : (T, 3) int32
        Vertex indices of each triangle.
    tri_uvs : (T, 3, 2) float32
        UV of each triangle corner (Blender loop UVs), all inside the 0–1 tile.
    vertex_weights : (V,) float32 or None
        Optional placement weights (e.g. a vertex group), ≥ 0.

    Raises
    ------
    ValueError
        On wrong shapes, no faces, NaN/inf, out-of-range indices or UVs outside [0, 1]
        (UDIM tiles).
    """

    positions_mm: np.ndarray
    triangles: np.ndarray
    tri_uvs: np.ndarray
    vertex_weights: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = np.asarray(self.positions_mm, dtype=np.float64)
        t = np.asarray(self.triangles)
        uv = np.asarray(self.tri_uvs, dtype=np.float32)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
            raise ValueError(f"positions_mm must have shape (V, 3) with V >= 1, got {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError("positions_mm contains NaN or infinite values; all must be finite")
        if t.ndim != 2 or t.shape[1] != 3:
            raise ValueError(f"triangles must have shape (T, 3), got {t.shape}")
        if t.shape[0] == 0:
            raise ValueError("triangles is empty: the mesh has no faces (need at least 1)")
        if not np.issubdtype(t.dtype, np.integer):
            raise ValueError(f"triangles must be integer vertex indices, got dtype {t.dtype}")
        if t.min() < 0 or t.max() >= p.shape[0]:
            raise ValueError(f"triangles indices must lie in [0, {p.shape[0] - 1}], "
                             f"got [{t.min()}, {t.max()}]")
        if uv.shape != (t.shape[0], 3, 2):
            raise ValueError(f"tri_uvs must have shape (T, 3, 2) = ({t.shape[0]}, 3, 2), got {uv.shape}")
        if not np.isfinite(uv).all():
            raise ValueError("tri_uvs contains NaN or infinite values; all must be finite")
        if uv.min() < 0.0 or uv.max() > 1.0:
            raise ValueError(f"tri_uvs must lie in [0, 1] (found [{uv.min():.3f}, {uv.max():.3f}]): "
                             f"{UDIM_MESSAGE}")
        object.__setattr__(self, "positions_mm", p)
        object.__setattr__(self, "triangles", t.astype(np.int32, copy=False))
        object.__setattr__(self, "tri_uvs", uv)
        if self.vertex_weights is not None:
            w = np.asarray(self.vertex_weights, dtype=np.float32)
            if w.shape != (p.shape[0],):
                raise ValueError(f"vertex_weights must have shape (V,) = ({p.shape[0]},), got {w.shape}")
            if not np.isfinite(w).all() or w.min() < 0:
                raise ValueError("vertex_weights must be finite and >= 0")
            object.__setattr__(self, "vertex_weights", w)

    @property
    def corners_mm(self) -> np.ndarray:
        """(T, 3, 3) positions of each triangle's corners."""
        return self.positions_mm[self.triangles]


def triangle_areas_mm2(mesh: MeshArrays) -> np.ndarray:
    """(T,) surface area of each triangle in mm²."""
    c = mesh.corners_mm
    return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)


def _face_normals(mesh: MeshArrays) -> np.ndarray:
    c = mesh.corners_mm
    return np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])  # length = 2·area (area weighting)


def vertex_normals(mesh: MeshArrays) -> np.ndarray:
    """(V, 3) unit vertex normals, area-weighted average of the adjacent face normals."""
    fn = _face_normals(mesh)
    vn = np.zeros_like(mesh.positions_mm)
    for k in range(3):
        np.add.at(vn, mesh.triangles[:, k], fn)
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    return vn / np.maximum(norm, 1e-30)


def uv_islands(mesh: MeshArrays) -> np.ndarray:
    """(T,) int32 UV island id of each triangle.

    Two triangles belong to one island when they share a mesh edge whose two UV corners
    coincide on both sides (no seam). Islands are the connected components of that relation.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    T = mesh.triangles.shape[0]
    q = np.round(mesh.tri_uvs.astype(np.float64) * (1 << 22)).astype(np.int64)  # (T, 3, 2)
    rows = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        va, vb = mesh.triangles[:, a].astype(np.int64), mesh.triangles[:, b].astype(np.int64)
        swap = va > vb
        lo = np.where(swap, vb, va); hi = np.where(swap, va, vb)
        uv_lo = np.where(swap[:, None], q[:, b], q[:, a])
        uv_hi = np.where(swap[:, None], q[:, a], q[:, b])
        rows.append(np.column_stack([lo, hi, uv_lo, uv_hi]))
    keys = np.concatenate(rows)                       # (3T, 6)
    owner = np.tile(np.arange(T), 3)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.ravel()
    order = np.argsort(inv, kind="stable")
    s_inv, s_owner = inv[order], owner[order]
    same = s_inv[1:] == s_inv[:-1]                    # consecutive triangles sharing the key
    i, j = s_owner[:-1][same], s_owner[1:][same]
    graph = coo_matrix((np.ones(i.size, dtype=np.int8), (i, j)), shape=(T, T))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int32)


@dataclass(frozen=True)
class TexelSamples:
    """The texels covered by a set of triangles, as flat arrays (one row per texel).

    Attributes
    ----------
    size : (H, W) of the image the texels belong to.
    rows, cols : (K,) int32 texel coordinates (row 0 = top).
    triangle : (K,) int32 triangle covering each texel's centre.
    bary : (K, 3) float32 barycentric coordinates of the texel centre in that triangle.
    points_mm : (K, 3) float64 3-D surface point shown by the texel.
    normals : (K, 3) float32 interpolated unit normal.
    mm_per_texel : (K,) float32 edge of the texel in mm of skin, from the triangle's 3-D area
        against its area in texels (local, so UV stretch is measured where it happens).
    """

    size: tuple[int, int]
    rows: np.ndarray
    cols: np.ndarray
    triangle: np.ndarray
    bary: np.ndarray
    points_mm: np.ndarray
    normals: np.ndarray
    mm_per_texel: np.ndarray

    @property
    def flat(self) -> np.ndarray:
        """(K,) int64 flat index ``row * W + col``."""
        return self.rows.astype(np.int64) * self.size[1] + self.cols


def _check_size(size) -> tuple[int, int]:
    try:
        H, W = (int(size[0]), int(size[1]))
    except (TypeError, IndexError, ValueError):
        raise ValueError(f"size must be (height, width), got {size!r}") from None
    if not (1 <= H <= 65536 and 1 <= W <= 65536):
        raise ValueError(f"size must be (height, width) with each in [1, 65536], got {size!r}")
    return H, W


def _pixel_corners(tri_uvs: np.ndarray, H: int, W: int) -> tuple[np.ndarray, np.ndarray]:
    """Triangle corners in texel-centre coordinates: x = column, y = row (row 0 top)."""
    uv = tri_uvs.astype(np.float64)
    return uv[..., 0] * W - 0.5, (1.0 - uv[..., 1]) * H - 0.5


def _texel_boxes(xs: np.ndarray, ys: np.ndarray, window: tuple[int, int, int, int]):
    """Per triangle, the inclusive texel box ``(cmin, cmax, rmin, rmax)`` (int64) of the texel
    centres its corners span, clipped to the half-open ``window`` (row0, row1, col0, col1);
    empty boxes come back inverted."""
    r0, r1, c0, c1 = window
    cmin = np.maximum(np.ceil(xs.min(1) - 1e-9), c0).astype(np.int64)
    cmax = np.minimum(np.floor(xs.max(1) + 1e-9), c1 - 1).astype(np.int64)
    rmin = np.maximum(np.ceil(ys.min(1) - 1e-9), r0).astype(np.int64)
    rmax = np.minimum(np.floor(ys.max(1) + 1e-9), r1 - 1).astype(np.int64)
    return cmin, cmax, rmin, rmax


def rasterize(mesh: MeshArrays, size, triangles: np.ndarray | None = None,
              window: tuple[int, int, int, int] | None = None, inside_tol: float = 1e-6,
              unique: bool = True, tri_uvs: np.ndarray | None = None,
              max_chunk: int = 4_000_000, vnormals: np.ndarray | None = None,
              sphere: tuple[np.ndarray, float] | None = None,
              attributes: bool = True) -> TexelSamples:
    """Texels whose centre lies in the given triangles (UV space), vectorised.

    Parameters
    ----------
    mesh : MeshArrays
    size : (H, W) of the texture.
    triangles : (n,) int, optional
        Triangle ids to rasterise; all when None. The surface pipeline passes only the
        triangles near a lesion so that cost follows the lesions, not the atlas.
    window : (row0, row1, col0, col1), optional
        Half-open texel window to clip to.
    inside_tol : float
        A centre counts as inside when every barycentric is ≥ −inside_tol (closes cracks
        on shared edges; use a positive value to test strict interiors).
    unique : bool
        Keep one triangle per texel (the first) when edges share texel centres.
    tri_uvs : (T, 3, 2), optional
        Rasterise with these UVs instead of ``mesh.tri_uvs`` (used for a new atlas).
    vnormals : (V, 3), optional
        Precomputed :func:`vertex_normals` (saves recomputing them per lesion).
    sphere : (centre_mm, radius_mm), optional
        Only visit texels whose 3-D point can lie within this ball: each triangle's texel box
        is clipped to the ellipse the ball cuts from the triangle's plane, so a lesion costs
        its own area in texels, not the area of the triangles it touches.
    attributes : bool
        False skips points, normals and texel sizes (empty arrays): coverage only.

    Returns
    -------
    TexelSamples
    """
    H, W = _check_size(size)
    uvs = mesh.tri_uvs if tri_uvs is None else np.asarray(tri_uvs, dtype=np.float32)
    tids = (np.arange(mesh.triangles.shape[0]) if triangles is None
            else np.asarray(triangles, dtype=np.int64).ravel())
    xs, ys = _pixel_corners(uvs[tids], H, W)
    cmin, cmax, rmin, rmax = _texel_boxes(xs, ys, (0, H, 0, W) if window is None else window)
    if sphere is not None:
        lo_c, hi_c, lo_r, hi_r = _sphere_boxes(mesh.positions_mm[mesh.triangles[tids]], xs, ys,
                                               np.asarray(sphere[0], np.float64), float(sphere[1]))
        cmin = np.maximum(cmin, np.ceil(lo_c).astype(np.int64))
        cmax = np.minimum(cmax, np.floor(hi_c).astype(np.int64))
        rmin = np.maximum(rmin, np.ceil(lo_r).astype(np.int64))
        rmax = np.minimum(rmax, np.floor(hi_r).astype(np.int64))
    bw = np.maximum(cmax - cmin + 1, 0)
    counts = bw * np.maximum(rmax - rmin + 1, 0)
    # edge functions as per-triangle planes l = a·x + b·y + c; zero-UV-area triangles skipped
    x0, x1, x2 = xs.T; y0, y1, y2 = ys.T
    den = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
    counts[np.abs(den) < 1e-12] = 0
    inv = 1.0 / np.where(np.abs(den) < 1e-12, 1.0, den)
    a0, b0 = (y1 - y2) * inv, (x2 - x1) * inv
    a1, b1 = (y2 - y0) * inv, (x0 - x2) * inv
    c0_ = -(a0 * x2 + b0 * y2); c1_ = -(a1 * x2 + b1 * y2)
    out = {k: [] for k in ("rows", "cols", "tri", "bary")}
    # chunk over triangles so candidate arrays stay bounded for the full atlas
    csum = np.cumsum(counts)
    starts = np.searchsorted(csum, np.arange(0, int(csum[-1]) if csum.size else 0, max_chunk), side="right")
    bounds = list(starts) + [tids.size]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b <= a:
            continue
        cnt = counts[a:b]
        n = int(cnt.sum())
        if n == 0:
            continue
        local = np.repeat(np.arange(a, b), cnt)
        k = np.arange(n) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        w_rep = bw[local]
        dr = k // w_rep
        rr = rmin[local] + dr
        cc = cmin[local] + (k - dr * w_rep)
        l0 = a0[local] * cc + b0[local] * rr + c0_[local]
        l1 = a1[local] * cc + b1[local] * rr + c1_[local]
        l2 = 1.0 - l0 - l1
        keep = (l0 >= -inside_tol) & (l1 >= -inside_tol) & (l2 >= -inside_tol)
        out["rows"].append(rr[keep]); out["cols"].append(cc[keep]); out["tri"].append(local[keep])
        out["bary"].append(np.column_stack([l0[keep], l1[keep], l2[keep]]))
    if out["rows"]:
        rows = np.concatenate(out["rows"]); cols = np.concatenate(out["cols"])
        loc = np.concatenate(out["tri"]); bary = np.concatenate(out["bary"])
    else:
        rows = cols = loc = np.zeros(0, np.int64); bary = np.zeros((0, 3))
    if unique and rows.size:
        _, first = np.unique(rows * W + cols, return_index=True)
        rows, cols, loc, bary = rows[first], cols[first], loc[first], bary[first]
    bary = np.clip(bary, 0.0, 1.0)
    _divide_rows(bary, np.maximum(_row_sum(bary), 1e-12))
    tri = tids[loc]
    if not attributes:
        e = np.zeros((0, 3))
        return TexelSamples((H, W), rows.astype(np.int32), cols.astype(np.int32), tri.astype(np.int32),
                            bary.astype(np.float32), e, e.astype(np.float32), np.zeros(0, np.float32))
    if vnormals is not None:
        vn = vnormals
    else:
        vn = vertex_normals(mesh) if rows.size else np.zeros((mesh.positions_mm.shape[0], 3))
    points = interpolate_corners(mesh.positions_mm, mesh.triangles[tri], bary)
    nrm = interpolate_corners(vn, mesh.triangles[tri], bary)
    _divide_rows(nrm, np.maximum(np.sqrt(_row_sum(nrm * nrm)), 1e-30))
    mpt = _mm_per_texel_tri(mesh, uvs, H, W, tids)[loc]
    return TexelSamples((H, W), rows.astype(np.int32), cols.astype(np.int32), tri.astype(np.int32),
                        bary.astype(np.float32), points, nrm.astype(np.float32), mpt.astype(np.float32))


def _row_sum(a: np.ndarray) -> np.ndarray:
    """``a.sum(1)`` of a (K, 3) array as ``(a0 + a1) + a2`` by columns: the order NumPy's
    row reduction adds them in (same bits; ``np.linalg.norm`` is ``sqrt`` of it on squares)."""
    s = a[:, 0] + a[:, 1]
    s += a[:, 2]
    return s


def _divide_rows(a: np.ndarray, d: np.ndarray) -> None:
    """``a /= d[:, None]`` in place, one column at a time: a (K, 3) by (K, 1) broadcast runs
    NumPy's inner loop over 3 elements K times; columns run it once (docs/performance.md)."""
    for c in range(a.shape[1]):
        a[:, c] /= d


def interpolate_corners(values: np.ndarray, corners: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Σ_c bary[:, c] · values[corners[:, c]] without a (K, 3, D) temporary.

    Computed per output column (long inner loops, see :func:`_divide_rows`); every element is
    the same ``(b0·v0 + b1·v1) + b2·v2`` as the row-wise form, bit for bit.
    """
    v = np.asarray(values)
    out = np.empty((bary.shape[0], v.shape[1]), np.result_type(bary, v))
    c0, c1, c2 = corners[:, 0], corners[:, 1], corners[:, 2]
    b0, b1, b2 = bary[:, 0], bary[:, 1], bary[:, 2]
    for d in range(v.shape[1]):
        col = v[:, d]
        o = b0 * col[c0]
        o += b1 * col[c1]
        o += b2 * col[c2]
        out[:, d] = o
    return out


def _sphere_boxes(corners: np.ndarray, xs: np.ndarray, ys: np.ndarray, centre: np.ndarray,
                  radius: float):
    """Per triangle, the texel box of the ellipse where a ball meets the triangle's plane.

    A triangle maps texel coordinates affinely to 3-D: ``P(x) = P0 + J (x − x0)``. Points with
    ``|P(x) − c| ≤ R`` form the ellipse ``(x − q)ᵀ G (x − q) ≤ R² − h²`` with ``G = JᵀJ``, ``q``
    the texel of c's projection and ``h`` its distance to the plane; its half-widths are
    ``ρ·sqrt(G⁻¹_xx)`` and ``ρ·sqrt(G⁻¹_yy)``. Empty boxes (ball misses the plane) come back
    inverted.
    """
    X = np.stack([np.stack([xs[:, 1] - xs[:, 0], xs[:, 2] - xs[:, 0]], -1),
                  np.stack([ys[:, 1] - ys[:, 0], ys[:, 2] - ys[:, 0]], -1)], 1)   # (n, 2, 2)
    P = np.stack([corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]], -1)  # (n, 3, 2)
    det = X[:, 0, 0] * X[:, 1, 1] - X[:, 0, 1] * X[:, 1, 0]
    ok = np.abs(det) > 1e-12
    det = np.where(ok, det, 1.0)
    Xi = np.stack([np.stack([X[:, 1, 1], -X[:, 0, 1]], -1), np.stack([-X[:, 1, 0], X[:, 0, 0]], -1)], 1) / det[:, None, None]
    J = P @ Xi                                                    # (n, 3, 2) mm per texel
    G = np.swapaxes(J, 1, 2) @ J                                  # (n, 2, 2)
    gdet = G[:, 0, 0] * G[:, 1, 1] - G[:, 0, 1] ** 2
    ok &= gdet > 1e-18
    gdet = np.where(ok, gdet, 1.0)
    Gi = np.stack([np.stack([G[:, 1, 1], -G[:, 0, 1]], -1), np.stack([-G[:, 1, 0], G[:, 0, 0]], -1)], 1) / gdet[:, None, None]
    rhs = np.einsum("nki,nk->ni", J, centre - corners[:, 0])
    dq = np.einsum("nij,nj->ni", Gi, rhs)
    foot = corners[:, 0] + np.einsum("nki,ni->nk", J, dq)
    h2 = np.sum((foot - centre) ** 2, axis=1)
    rho = np.sqrt(np.maximum(radius * radius - h2, 0.0))
    ok &= h2 <= radius * radius
    qx, qy = xs[:, 0] + dq[:, 0], ys[:, 0] + dq[:, 1]
    ex = rho * np.sqrt(np.maximum(Gi[:, 0, 0], 0.0)) + 1.0
    ey = rho * np.sqrt(np.maximum(Gi[:, 1, 1], 0.0)) + 1.0
    big = 1e12
    lo_c = np.where(ok, qx - ex, big); hi_c = np.where(ok, qx + ex, -big)
    lo_r = np.where(ok, qy - ey, big); hi_r = np.where(ok, qy + ey, -big)
    return lo_c, hi_c, lo_r, hi_r


def _mm_per_texel_tri(mesh: MeshArrays, uvs: np.ndarray, H: int, W: int, tids: np.ndarray) -> np.ndarray:
    """Local texel edge in mm for each listed triangle: sqrt(3-D area / area in texels)."""
    c = mesh.positions_mm[mesh.triangles[tids]]
    a3 = 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)
    xs, ys = _pixel_corners(uvs[tids], H, W)
    a2 = 0.5 * np.abs((xs[:, 1] - xs[:, 0]) * (ys[:, 2] - ys[:, 0]) - (xs[:, 2] - xs[:, 0]) * (ys[:, 1] - ys[:, 0]))
    return np.sqrt(a3 / np.maximum(a2, 1e-30))


@dataclass(frozen=True)
class TexelMap:
    """Dense per-texel maps of a whole atlas (``build_texel_map``).

    Attributes
    ----------
    triangle : (H, W) int32, −1 where no triangle covers the texel centre.
    bary : (H, W, 3) float32 barycentrics (0 where empty).
    points_mm : (H, W, 3) float32 surface point in mm (0 where empty).
    normals : (H, W, 3) float32 unit normal (0 where empty).
    island : (H, W) int32 UV island id, −1 where empty.
    mm_per_texel : (H, W) float32 local texel edge in mm, 0 where empty.

    At 4096² this is ~0.8 GB: the lesion pipeline never builds it (it rasterises only the
    triangles near each lesion); it is for inspection, tests and small atlases.
    """

    triangle: np.ndarray
    bary: np.ndarray
    points_mm: np.ndarray
    normals: np.ndarray
    island: np.ndarray
    mm_per_texel: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        """(H, W) bool, texels inside some UV island."""
        return self.triangle >= 0


def build_texel_map(mesh: MeshArrays, size) -> TexelMap:
    """Per-texel triangle, barycentrics, 3-D point (mm), normal, island and mm per texel.

    Thesis §5.2 maps a simulation in mm to pixels through a known scale; on a character the
    scale is local: ``mm_per_texel = sqrt(A_3D / A_texels)`` per triangle.

    Parameters
    ----------
    mesh : MeshArrays
    size : (H, W) of the texture, each in [1, 65536].
    """
    H, W = _check_size(size)
    s = rasterize(mesh, (H, W), unique=False)
    flat = s.flat
    tri = np.full(H * W, -1, np.int32); tri[flat] = s.triangle
    bary = np.zeros((H * W, 3), np.float32); bary[flat] = s.bary
    pts = np.zeros((H * W, 3), np.float32); pts[flat] = s.points_mm
    nrm = np.zeros((H * W, 3), np.float32); nrm[flat] = s.normals
    mpt = np.zeros(H * W, np.float32); mpt[flat] = s.mm_per_texel
    isl = np.full(H * W, -1, np.int32); isl[flat] = uv_islands(mesh)[s.triangle]
    return TexelMap(tri.reshape(H, W), bary.reshape(H, W, 3), pts.reshape(H, W, 3),
                    nrm.reshape(H, W, 3), isl.reshape(H, W), mpt.reshape(H, W))


def _overlap_counts(mesh: MeshArrays, resolution: int, budget: int = 1 << 22):
    """Count, batch of triangles by batch, the triangles whose strict interior holds each texel
    centre of a ``resolution``² grid.

    Yields ``(counts, rest)`` after each batch: ``counts`` (R², int64) so far and ``rest``, the
    texel boxes of the triangles not yet counted (an upper bound on the texels they can still
    cover; 0 after the last batch). A batch holds about ``budget`` candidate texels, so memory
    stays bounded however many triangles stack on one texel.
    """
    if not 16 <= int(resolution) <= 8192:
        raise ValueError(f"resolution must be in [16, 8192], got {resolution!r}")
    R = int(resolution)
    xs, ys = _pixel_corners(mesh.tri_uvs, R, R)
    cmin, cmax, rmin, rmax = _texel_boxes(xs, ys, (0, R, 0, R))
    boxes = np.maximum(cmax - cmin + 1, 0) * np.maximum(rmax - rmin + 1, 0)
    csum = np.cumsum(boxes)
    total = int(csum[-1])
    ends = np.searchsorted(csum, np.arange(budget, total, budget), side="left") + 1
    bounds = np.unique(np.concatenate([[0], ends, [boxes.size]]))
    counts = np.zeros(R * R, np.int64)
    for a, b in zip(bounds[:-1], bounds[1:]):
        s = rasterize(mesh, (R, R), triangles=np.arange(a, b), inside_tol=-1e-5, unique=False,
                      attributes=False)
        counts += np.bincount(s.flat, minlength=R * R)
        yield counts, total - int(csum[b - 1])


def uv_overlap_fraction(mesh: MeshArrays, resolution: int = 1024) -> float:
    """Share of covered texels whose centre lies strictly inside two or more triangles."""
    for counts, _ in _overlap_counts(mesh, resolution):
        pass
    covered = np.count_nonzero(counts)
    return float(np.count_nonzero(counts >= 2)) / covered if covered else 0.0


def uv_islands_overlap(mesh: MeshArrays, resolution: int = 1024, tolerance: float = 1e-4) -> bool:
    """True when UV islands overlap (stacked/mirrored UVs), so one texel would show two places:
    ``uv_overlap_fraction(mesh, resolution) > tolerance``.

    Stops after the first batch of triangles that makes the answer certain: texels in two
    triangles only grow, and the covered texels can grow at most by the boxes of the triangles
    still to count, so ``stacked / (covered + rest) > tolerance`` already implies the final
    share does. Heavily stacked UVs (every face on one square) end after one batch.

    The add-on then builds a fresh atlas with :func:`make_atlas`.
    """
    R2 = int(resolution) ** 2
    for counts, rest in _overlap_counts(mesh, resolution):
        covered = np.count_nonzero(counts)
        stacked = np.count_nonzero(counts >= 2)
        share = stacked / min(covered + rest, R2) if covered else 0.0
        if rest == 0 or share > tolerance:            # all counted, or certain already
            return share > tolerance
    return False                                      # not reached: the last batch has rest 0


def make_atlas(mesh: MeshArrays, polygons: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A new non-overlapping UV atlas made by xatlas.

    Parameters
    ----------
    mesh : MeshArrays (its UVs are ignored).
    polygons : (T,) int, optional
        The polygon (Blender face) each triangle comes from. Blender keeps one UV per face
        corner, so the triangles of a quad or n-gon must agree on the corners they share:
        polygons that xatlas cut in two are laid out as charts of their own
        (:func:`.atlas.keep_polygons_whole`). Without it every triangle is its own face.

    Returns
    -------
    tri_uvs : (T, 3, 2) float32
        New UV of every triangle corner, same triangle order as ``mesh.triangles``.
    vertex_mapping : (T, 3) int32
        For each triangle corner, the index of its atlas vertex: corners with the same index
        have the same UV (xatlas' own ``indices``, extended for re-charted polygons).
    """
    import xatlas

    from .atlas import keep_polygons_whole

    atlas = xatlas.Atlas()
    atlas.add_mesh(mesh.positions_mm.astype(np.float32), mesh.triangles.astype(np.uint32))
    atlas.generate()
    vmapping, indices, uvs = atlas.get_mesh(0)
    indices = np.asarray(indices, dtype=np.int64)
    if indices.shape != mesh.triangles.shape or not np.array_equal(
            np.asarray(vmapping)[indices], mesh.triangles):
        raise ValueError("xatlas changed the triangle list; mesh.triangles must be a clean "
                         "triangulation without degenerate faces")
    tri_uvs = np.asarray(uvs, dtype=np.float32)[indices]
    if polygons is not None:
        polygons = np.asarray(polygons)
        if polygons.shape != (len(mesh.triangles),):
            raise ValueError(f"polygons must have shape ({len(mesh.triangles)},), "
                             f"got {polygons.shape}")
        size = (int(atlas.width), int(atlas.height))
        px, ids, (W, H) = keep_polygons_whole(mesh.positions_mm, mesh.triangles, polygons,
                                              tri_uvs.astype(np.float64) * size, indices, size)
        if ids is not indices:
            tri_uvs = (px / (W, H)).astype(np.float32)
            indices = ids
    return np.clip(tri_uvs, 0.0, 1.0), indices.astype(np.int32)


def sample_uv(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an (H, W[, C]) image at UV coordinates (row 0 = top = v 1).

    Texel centres sit at ``((col + 0.5)/W, 1 − (row + 0.5)/H)``; lookups beyond the outer
    texel centres clamp to the edge. :func:`core.render.scale.sample_bilinear` at the
    clamped texel coordinates. Returns float32 (n[, C]).
    """
    from ..render.scale import sample_bilinear

    img = np.asarray(image)
    H, W = img.shape[:2]
    x = np.clip(np.asarray(u, np.float64) * W - 0.5, 0, W - 1)
    y = np.clip((1.0 - np.asarray(v, np.float64)) * H - 0.5, 0, H - 1)
    return sample_bilinear(img, y, x, 0.0)


def transfer_base_colour(mesh: MeshArrays, base_rgb: np.ndarray, new_tri_uvs: np.ndarray,
                         size=None, margin: int = 16) -> np.ndarray:
    """Re-bake a base-colour texture from the mesh's current UVs onto a new atlas.

    Each texel of the new atlas samples the old texture (bilinear) at the same surface point
    (same triangle, same barycentrics); empty texels are then padded ``margin`` texels out.

    Parameters
    ----------
    mesh : MeshArrays with the *old* UVs.
    base_rgb : (H, W, C) float image painted on the old UVs (or uint8 8-bit codes,
        :func:`core.io.codes.codes_to_float`; a float copy is made).
    new_tri_uvs : (T, 3, 2) from :func:`make_atlas`.
    size : (H, W) of the new texture; defaults to the old one's.
    margin : texels of padding beyond the new islands (0–64).
    """
    from .padding import pad_islands

    img = np.asarray(base_rgb)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"base_rgb must have shape (H, W, 3) or (H, W, 4), got {img.shape}")
    if img.dtype == np.uint8:          # 8-bit codes: sampled as the floats they stand for
        img = codes_to_float(img)
    new = np.asarray(new_tri_uvs, dtype=np.float32)
    if new.shape != mesh.tri_uvs.shape:
        raise ValueError(f"new_tri_uvs must have shape {mesh.tri_uvs.shape}, got {new.shape}")
    H, W = _check_size(size if size is not None else img.shape[:2])
    s = rasterize(mesh, (H, W), tri_uvs=new, unique=False, attributes=False)
    b = s.bary.astype(np.float64)
    old_uv = sum(b[:, c:c + 1] * mesh.tri_uvs[s.triangle, c].astype(np.float64) for c in range(3))
    out = np.zeros((H, W, img.shape[2]), dtype=img.dtype if img.dtype.kind == "f" else np.float32)
    out[s.rows, s.cols] = sample_uv(img, old_uv[:, 0], old_uv[:, 1])
    covered = np.zeros((H, W), bool); covered[s.rows, s.cols] = True
    return pad_islands(out, covered, margin)


def udim_tiles(tri_uvs: np.ndarray, tolerance: float = 1e-6) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Split UVs that span UDIM tiles into per-tile triangle sets with UVs in 0–1.

    Tile ``1001 + i + 10·j`` holds the triangles whose UVs lie in ``[i, i + 1] × [j, j + 1]``
    (i in 0..9, j ≥ 0); its UVs are returned shifted by ``(−i, −j)``. Each entry is one
    texture target of :func:`core.surface.pipeline.texture_lesions_targets`
    (``TextureTarget(image_of_tile, encoding, triangles, uvs)``).

    Parameters
    ----------
    tri_uvs : (T, 3, 2) float, the mesh's loop UVs as in Blender (any tile).
    tolerance : a corner this close to a tile border counts as on it.

    Returns
    -------
    dict tile number → (triangle indices (n,) int64, UVs (n, 3, 2) float32 in [0, 1]),
    in tile order.

    Raises
    ------
    ValueError
        A triangle crosses a tile border, or UVs are negative, not finite or beyond u = 10.
    """
    uv = np.asarray(tri_uvs, dtype=np.float64)
    if uv.ndim != 3 or uv.shape[1:] != (3, 2):
        raise ValueError(f"tri_uvs must have shape (T, 3, 2), got {uv.shape}")
    if not np.isfinite(uv).all() or uv.min() < -tolerance or uv[..., 0].max() > 10 + tolerance:
        raise ValueError("tri_uvs must be finite, >= 0 and u <= 10 (UDIM tiles 1001–1010 per row)")
    tile = np.floor(uv.mean(axis=1)).astype(np.int64)                   # (T, 2) by centroid
    local = uv - tile[:, None, :]
    bad = np.flatnonzero(((local < -tolerance) | (local > 1 + tolerance)).any(axis=(1, 2)))
    if bad.size:
        raise ValueError(f"{bad.size} triangles cross a UDIM tile border (first: triangle "
                         f"{int(bad[0])}); split them along the border in the UV map")
    number = 1001 + tile[:, 0] + 10 * tile[:, 1]
    out = {}
    for n in np.unique(number):
        sel = np.flatnonzero(number == n)
        out[int(n)] = (sel, np.clip(local[sel], 0.0, 1.0).astype(np.float32))
    return out
