"""Surface pipeline, step 4: each cluster's M resampled onto the texels, through 3-D.

Only the triangles near a cluster (KD-tree on centroids, connected to the seeds' triangles) are
rasterised; every texel whose 3-D point lies in the patch and whose normal agrees with the patch
normal samples M bilinearly (thesis §5.2, "mapping the scale of the simulation results"). A
lesion therefore continues across UV seams, and UV stretch does not change its size in mm.
Where patches overlap, :func:`merge_clusters` keeps the stronger deviation from M_d. A
per-vertex exclusion (the lips and nails, :func:`core.surface.placement.lips_and_nails`) is
carried to the same texels (:func:`texel_exclusion`) for the compositing to fade the lesion over.

Several texture targets (material slots, UDIM tiles: each a subset of the triangles with its
own UVs, :class:`SurfaceGeometry`) share one :class:`SurfaceIndex` and one simulated grid per
cluster; :func:`patch_field` prefilters the grid once for the texels of every target, so a
lesion across the border of two targets has the same M on both sides.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..model.growth import THRESHOLD
from .clusters import Cluster, patch_coords
from .texels import MeshArrays, TexelSamples, interpolate_corners, rasterize, vertex_normals

__all__ = ["SurfaceIndex", "SurfaceGeometry", "PatchTexels", "PatchField", "ClusterTexels",
           "FRONT_LEVEL", "FRONT_FILL", "FRONT_RAMP", "FRONT_REACH", "FRONT_FLOOR", "lesion_regions",
           "front_fields", "front_mask", "front_transfer",
           "patch_texels", "patch_field", "sample_patch", "resample_cluster", "resample_cluster_grids", "merge_clusters",
           "texel_exclusion"]


@dataclass
class SurfaceIndex:
    """The whole mesh's look-ups every cluster needs: normals, a KD-tree of centroids."""

    mesh: MeshArrays
    vnormals: np.ndarray
    centroids: np.ndarray
    tree: object
    tri_radius: np.ndarray        # (T,) centroid-to-corner radius, mm

    @classmethod
    def build(cls, mesh: MeshArrays) -> "SurfaceIndex":
        from scipy.spatial import cKDTree

        corners = mesh.corners_mm
        cen = corners.mean(axis=1)
        rad = np.sqrt(np.max(np.sum((corners - cen[:, None]) ** 2, axis=2), axis=1))
        return cls(mesh, vertex_normals(mesh), cen, cKDTree(cen), rad)

    def connected_candidates(self, centre: np.ndarray, radius: float, seed_tris: np.ndarray) -> np.ndarray:
        """Triangles within ``radius`` (plus one triangle size) of ``centre`` that are connected,
        through shared vertices inside that set, to the seeds' triangles (so a neighbouring
        finger or the far side of a thin part is not picked up). Whole-mesh connectivity:
        the same set whichever texture target the triangles belong to."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        cand = np.asarray(self.tree.query_ball_point(centre, radius + float(self.tri_radius.max())),
                          dtype=np.int64)
        dist = np.linalg.norm(self.centroids[cand] - centre, axis=1)
        cand = cand[dist <= radius + self.tri_radius[cand]]
        cand = np.union1d(cand, seed_tris)
        tv = self.mesh.triangles[cand]                                   # (n, 3)
        verts, vidx = np.unique(tv.ravel(), return_inverse=True)
        n = cand.size
        inc = coo_matrix((np.ones(3 * n, np.int8), (np.repeat(np.arange(n), 3), vidx.ravel())),
                         shape=(n, verts.size)).tocsr()
        adj = inc @ inc.T
        _, lab = connected_components(adj, directed=False)
        keep_labels = np.unique(lab[np.searchsorted(cand, seed_tris)])
        return cand[np.isin(lab, keep_labels)]


@dataclass
class SurfaceGeometry:
    """One texture target's geometry: the mesh index, the target's triangles and UVs, size.

    ``tri_uvs`` is (T, 3, 2) for *all* triangles (those outside the target are never read);
    ``in_target`` (T,) bool, or None when the target is the whole mesh.
    """

    index: SurfaceIndex
    size: tuple[int, int]
    tri_uvs: np.ndarray
    in_target: np.ndarray | None
    uv_px_bbox: np.ndarray        # (T, 4) row0, row1, col0, col1 (inclusive) in texels

    @classmethod
    def build(cls, mesh: MeshArrays, size: tuple[int, int], triangles: np.ndarray | None = None,
              tri_uvs: np.ndarray | None = None, index: SurfaceIndex | None = None) -> "SurfaceGeometry":
        """Geometry of the target ``triangles`` (indices into ``mesh.triangles``; None = all)
        with their UVs ``tri_uvs`` ((len(triangles), 3, 2) in [0, 1]; None =
        ``mesh.tri_uvs`` of those triangles) on a texture of ``size``."""
        index = SurfaceIndex.build(mesh) if index is None else index
        T = mesh.triangles.shape[0]
        in_target = None
        uvs = mesh.tri_uvs
        if triangles is not None or tri_uvs is not None:
            tris = np.arange(T) if triangles is None else np.asarray(triangles, dtype=np.int64)
            if tris.ndim != 1 or (tris.size and (tris.min() < 0 or tris.max() >= T)):
                raise ValueError(f"target triangles must be indices in [0, {T - 1}], got shape {tris.shape}")
            in_target = np.zeros(T, bool)
            in_target[tris] = True
            if tri_uvs is not None:
                t_uv = np.asarray(tri_uvs, dtype=np.float32)
                if t_uv.shape != (tris.size, 3, 2):
                    raise ValueError(f"target tri_uvs must have shape ({tris.size}, 3, 2), got {t_uv.shape}")
                if not np.isfinite(t_uv).all() or t_uv.min() < 0.0 or t_uv.max() > 1.0:
                    raise ValueError("target tri_uvs must lie in [0, 1]: shift a UDIM tile's UVs "
                                     "into the 0–1 square")
                uvs = np.zeros_like(mesh.tri_uvs)
                uvs[tris] = t_uv
        H, W = size
        x = uvs[..., 0].astype(np.float64) * W - 0.5
        y = (1.0 - uvs[..., 1].astype(np.float64)) * H - 0.5
        bbox = np.column_stack([np.floor(y.min(1)), np.ceil(y.max(1)), np.floor(x.min(1)),
                                np.ceil(x.max(1))]).astype(np.int64)
        return cls(index, (int(H), int(W)), uvs, in_target, bbox)

    @property
    def mesh(self) -> MeshArrays:
        return self.index.mesh

    def own(self, tris: np.ndarray) -> np.ndarray:
        """The triangles of ``tris`` that belong to this target."""
        return tris if self.in_target is None else tris[self.in_target[tris]]

    def triangles_in_window(self, window: tuple[int, int, int, int]) -> np.ndarray:
        r0, r1, c0, c1 = window
        b = self.uv_px_bbox
        hit = (b[:, 1] >= r0) & (b[:, 0] < r1) & (b[:, 3] >= c0) & (b[:, 2] < c1)
        if self.in_target is not None:
            hit &= self.in_target
        return np.flatnonzero(hit)

    def rasterize(self, triangles: np.ndarray, **kw) -> TexelSamples:
        """:func:`core.surface.texels.rasterize` of some of this target's triangles."""
        uvs = None if self.in_target is None else self.tri_uvs
        return rasterize(self.mesh, self.size, triangles=triangles, tri_uvs=uvs, **kw)


def texel_exclusion(mesh: MeshArrays, triangle: np.ndarray, bary: np.ndarray,
                    vertex_exclusion: np.ndarray) -> np.ndarray:
    """(K,) float32 in [0, 1]: a per-vertex exclusion weight at texels, linear in each triangle.

    The same barycentric interpolation the rasteriser uses for the texels' 3-D points and
    normals (:func:`core.surface.texels.rasterize`), so the weight is smooth across triangles
    and seams. Values within 1e-6 of 0 or 1 are snapped there: barycentrics in float32 do not
    sum to exactly 1, and a texel whose three corners are all excluded must get exactly 1.

    Parameters
    ----------
    mesh : MeshArrays
    triangle : (K,) int triangle of each texel; bary : (K, 3) its barycentrics
        (:class:`core.surface.texels.TexelSamples`).
    vertex_exclusion : (V,) float in [0, 1]
        E.g. :func:`core.surface.placement.lips_and_nails`: 1 where lesions must not show.
    """
    ex = np.asarray(vertex_exclusion, dtype=np.float32)
    if ex.shape != (mesh.positions_mm.shape[0],):
        raise ValueError(f"vertex_exclusion must have shape (V,) = ({mesh.positions_mm.shape[0]},), got {ex.shape}")
    tri = np.asarray(triangle, dtype=np.int64)
    if tri.size == 0:
        return np.zeros(0, np.float32)
    val = interpolate_corners(ex[:, None], mesh.triangles[tri], np.asarray(bary, np.float32))[:, 0]
    val = np.clip(val, 0.0, 1.0)
    val[val < 1e-6] = 0.0
    val[val > 1.0 - 1e-6] = 1.0
    return val.astype(np.float32)


@dataclass
class PatchTexels:
    """The texels of one target that a cluster's patch covers (3-D point in the patch,
    normal agreeing with the patch normal), in rasterisation order."""

    flat: np.ndarray            # (K,) int64 flat texel index
    points_mm: np.ndarray       # (K, 3)
    mm_per_texel: np.ndarray    # (K,)
    triangle: np.ndarray        # (K,)
    bary: np.ndarray            # (K, 3)


def patch_texels(geo: SurfaceGeometry, cl: Cluster, normal_agreement: float,
                 candidates: np.ndarray | None = None) -> PatchTexels:
    """Texels of ``geo``'s target inside the cluster's patch (thesis §5.2).

    ``candidates``: the cluster's :meth:`SurfaceIndex.connected_candidates`, when already
    computed for another target.
    """
    if candidates is None:
        candidates = geo.index.connected_candidates(cl.centre, cl.radius_mm, cl.seed_tris)
    tris = geo.own(candidates)
    s: TexelSamples = geo.rasterize(tris, vnormals=geo.index.vnormals,
                                    sphere=(cl.centre, cl.radius_mm))
    d = s.points_mm - cl.centre
    r3 = np.linalg.norm(d, axis=1)
    keep = (r3 <= cl.radius_mm) & (s.normals @ cl.normal >= normal_agreement)
    return PatchTexels(s.flat[keep], s.points_mm[keep], s.mm_per_texel[keep], s.triangle[keep],
                       s.bary[keep])


#: The lesion's border drawn at this fraction of the local plateau of |M − M_d| (thesis
#: §4.5.1 segments at "higher than a specified threshold"; about half of M's excursion is
#: where the melanocyte front F is, below it the melanosome halo of D_m; docs/model.md,
#: "Sharp border"). The lesion's size is measured there too (:func:`front_mask`), so the
#: drawn lesion is the size asked for (:class:`core.surface.simulate.SizeStop`).
FRONT_LEVEL = 0.4
#: Just inside the front the drawn |M − M_d| is at least this fraction of the local plateau:
#: the accumulation ramp of M right behind the front is folded into the step ...
FRONT_FILL = 0.9
#: ... over this many elements inside the front, or one texel where a texel is wider (the
#: floor fades out linearly there, so deeper in M is the simulation's own, variegation and
#: all).
FRONT_RAMP = 1.0
#: Radius in elements of the local plateau (maximum filter): the width of M's ramp across
#: the front (halo ≈ 1.4 elements outside, accumulation ≈ 1–2 inside).
FRONT_REACH = 4
#: The local plateau is never below this fraction of its region's peak, so the far halo of
#: a lesion (tiny M, tiny local maximum) is not read as a front of its own.
FRONT_FLOOR = 0.35


@dataclass
class PatchField:
    """A cluster's grid ready to sample: deviation from M_d, prefiltered and faded at the rim.

    Attributes
    ----------
    dev : (n, n) float32, M − M_d.
    labels : (n, n) int, region label of every element (nearest region; 0 only without any).
    region_mm : (labels.max() + 1,) equal-area diameter in mm of each region's drawn lesion
        (:func:`front_mask`; at :data:`core.model.growth.THRESHOLD` alone without the
        front grids).
    clipped : bool, the lesion reached the patch rim (faded there).
    mm_per_texel : float, median texel size the grid was prefiltered for.
    plateau : (n, n) float32 or None, local plateau of |dev| (:data:`FRONT_REACH`), for the
        sharp border of :func:`front_transfer`; None draws M as it is.
    front : (n, n) float32 or None, |dev| / plateau (1 inside, 0 far out).
    front_slope : (n, n) float32 or None, |∇ front| per element.
    front_depth : (n, n) float32 or None, distance in elements inside the front.
    """

    dev: np.ndarray
    labels: np.ndarray
    region_mm: np.ndarray
    clipped: bool
    mm_per_texel: float
    plateau: np.ndarray | None = None
    front: np.ndarray | None = None
    front_slope: np.ndarray | None = None
    front_depth: np.ndarray | None = None


def lesion_regions(dev: np.ndarray, M_d: float) -> np.ndarray:
    """(n, n) int region label of every element of a grid's deviation ``dev`` = M − M_d.

    Regions are the connected parts of |dev| > 2 % of M_d (8-connected: seeds that merged
    form one, thesis §4.4); every element takes the label of the nearest region, so fringe
    texels get an id too (0 only when nothing deviates).
    """
    from scipy import ndimage

    a = np.abs(dev)
    labels, n_lab = ndimage.label(a > 0.02 * M_d, structure=np.ones((3, 3), bool))
    if n_lab == 0:
        labels = (a > 1e-3 * M_d).astype(np.int32)
    if labels.any():
        _, (ri, ci) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
        labels = labels[ri, ci]
    return labels


def front_fields(dev: np.ndarray, labels: np.ndarray, reach: int = FRONT_REACH,
                 floor: float = FRONT_FLOOR, level: float = FRONT_LEVEL,
                 slope_and_depth: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(plateau, front, |∇ front|, depth) of a grid's |dev| for :func:`front_transfer`.

    plateau: maximum of |dev| within ``reach`` elements (a disk), at least
    ``floor`` × the peak of the element's region (``labels``); front = |dev| / plateau in
    [0, 1], and 1 on elements below ``level`` that the front encloses (a lighter spot
    inside is lesion); its gradient magnitude per element (central differences); depth:
    distance in elements inside the front (front ≥ ``level``; 1 on its first elements), 0
    outside. ``slope_and_depth=False`` gives None for those two (the outline needs neither).
    """
    from scipy import ndimage

    a = np.abs(dev).astype(np.float32)
    r = int(reach)
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    P = ndimage.maximum_filter(a, footprint=yy * yy + xx * xx <= r * r + r, mode="constant",
                               cval=0.0)
    if labels.any():
        peak = ndimage.maximum(a, labels, index=np.arange(int(labels.max()) + 1))
        P = np.maximum(P, np.float32(floor) * np.asarray(peak, np.float32)[labels])
    P = np.maximum(P, a)
    front = np.where(P > 0, a / np.where(P > 0, P, 1.0), 0.0).astype(np.float32)
    # elements the front encloses are lesion however light (slow-growing G_f elements not
    # yet filled: variegation inside, not holes of healthy skin)
    inside = ndimage.binary_fill_holes(front >= level)
    front[inside & (front < level)] = 1.0
    if not slope_and_depth:                 # (the outline only: front_mask)
        return P.astype(np.float32), front, None, None
    gy, gx = np.gradient(front)
    depth = ndimage.distance_transform_edt(inside).astype(np.float32)
    return P.astype(np.float32), front, np.hypot(gy, gx).astype(np.float32), depth


def front_mask(dev: np.ndarray, M_d: float, labels: np.ndarray | None = None,
               level: float = FRONT_LEVEL) -> np.ndarray:
    """The drawn lesion of a grid: inside the melanocyte front and beyond M_d ± 10 %.

    ``dev`` = M − M_d; elements whose |dev| reaches ``level`` × its local plateau
    (:func:`front_fields`: where the F front is, thesis §4.5.1, Fig. 4.5) and exceeds
    :data:`core.model.growth.THRESHOLD` × M_d (so healthy skin's rounding and a faint
    halo are never lesion). :func:`front_transfer` draws the border on this outline, and
    the lesion's size (:class:`core.surface.simulate.SizeStop`, :attr:`PatchField.region_mm`)
    is measured on it: the visible lesion is the size asked for.
    """
    dev = np.asarray(dev, np.float32)
    if labels is None:
        # every region (|dev| > 2 % of M_d) lies in its bounding box, so the labels, the
        # plateau and the enclosed elements of the box plus a margin of the plateau's reach
        # are those of the whole grid there; outside nothing is lesion (a size check on an
        # early snapshot of a patch sized for the grown lesion is mostly healthy skin)
        box = _region_box(dev, M_d, FRONT_REACH + 2)
        if box is not None and (box[1] - box[0]) * (box[3] - box[2]) < dev.size:
            r0, r1, c0, c1 = box
            out = np.zeros(dev.shape, bool)
            out[r0:r1, c0:c1] = front_mask(dev[r0:r1, c0:c1], M_d, level=level)
            return out
        labels = lesion_regions(dev, M_d)
    _, front, _, _ = front_fields(dev, labels, level=level, slope_and_depth=False)
    return (front >= level) & (np.abs(dev) > THRESHOLD * M_d)


def _region_box(dev: np.ndarray, M_d: float, margin: int) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1) of the elements with |dev| > 2 % of M_d, grown by ``margin`` and
    clipped to the grid; None when there are none."""
    a = np.abs(dev) > 0.02 * M_d
    rows, cols = np.flatnonzero(a.any(axis=1)), np.flatnonzero(a.any(axis=0))
    if rows.size == 0:
        return None
    n0, n1 = dev.shape
    return (max(int(rows[0]) - margin, 0), min(int(rows[-1]) + margin + 1, n0),
            max(int(cols[0]) - margin, 0), min(int(cols[-1]) + margin + 1, n1))


def front_transfer(a: np.ndarray, plateau: np.ndarray, front: np.ndarray, slope_px: np.ndarray,
                   depth: np.ndarray, level: float = FRONT_LEVEL, fill: float = FRONT_FILL,
                   ramp: float = FRONT_RAMP) -> np.ndarray:
    """|M − M_d| drawn with a sharp border: the colour follows the melanocyte front.

    The simulated M rises over ~3 elements across the border (melanosome diffusion D_m makes
    a halo outside the F front, accumulation a ramp inside), which on the add-on's coarse
    elements is 0.5–1.5 mm: an airbrushed edge, where real lentigines are sharply demarcated.
    The front is where M reaches ``level`` × its local plateau (the F front; thesis §4.5.1,
    Fig. 4.5: the lesion is what lies above a threshold). Outside it the value is 0; across
    it it steps over one texel (``slope_px``: |∇ front| per texel; a linear ramp of one texel
    is the box-filtered, anti-aliased step) to at least ``fill`` × the plateau, a floor that
    fades out over ``ramp`` elements of ``depth`` inside the front (:func:`sample_patch`: one
    element or one texel, the wider; the accumulation ramp right behind the front is folded
    into the step; deeper inside M is as simulated, variegation and all). The outline is the level set of the bilinear M, so it keeps the
    element-by-element irregularity of the front.

    Parameters: per texel, ``a`` = |M − M_d|, and ``plateau``, ``front`` (a / plateau),
    ``slope_px`` and ``depth`` sampled from :func:`front_fields`' grids. Returns the new
    |M − M_d|.
    """
    s = np.clip(0.5 + (front - level) / np.maximum(slope_px, 1e-6), 0.0, 1.0)
    w = np.clip(1.0 - (depth - 1.0) / np.maximum(ramp, 1e-6), 0.0, 1.0) if fill > 0 else 0.0
    return (s * (a + w * np.maximum(fill * plateau - a, 0.0))).astype(np.float32)


def patch_field(cl: Cluster, M: np.ndarray, M_d: float, mm_per_texel: float,
                sharp: bool = True) -> PatchField:
    """Prepare a cluster's simulated M for sampling at texels of ``mm_per_texel`` mm.

    Texels wider than an element would alias: M is prefiltered (Gaussian, σ = 0.4 texel);
    with ``sharp`` the grids of :func:`front_fields` are added, for :func:`sample_patch` to
    draw the border at the front (:func:`front_transfer`);
    the last 15 % of the patch radius fades to M_d so a grid edge never shows as a cut;
    visible lesions are the connected regions of the field (:func:`lesion_regions`).
    """
    from scipy.ndimage import gaussian_filter

    e = 1.0 / cl.spec.mm_per_element
    sigma = 0.4 * mm_per_texel * e
    dev = M.astype(np.float32) - np.float32(M_d)
    if sigma > 0.5:
        dev = gaussian_filter(dev, sigma, mode="constant", cval=0.0)
    n = M.shape[0]
    yy, xx = np.mgrid[0:n, 0:n]
    c = (n - 1) / 2.0
    rr = np.hypot(yy - c, xx - c) / (cl.radius_mm * e)
    ring = rr >= 0.85
    peak = float(np.abs(dev).max())
    clipped = bool(peak > 0 and np.abs(dev[ring]).max() > 0.05 * peak)
    dev *= np.clip((1.0 - rr) / 0.15, 0.0, 1.0).astype(np.float32)
    labels = lesion_regions(dev, M_d)
    lesion = np.abs(dev) > THRESHOLD * M_d            # core.model.growth's threshold (M_d ± 10 %)
    fronts = None
    if sharp:
        fronts = front_fields(dev, labels)
        lesion &= fronts[1] >= FRONT_LEVEL            # the drawn lesion (front_mask)
    # equal-area diameter (mm) of each region's drawn lesion
    area = np.bincount(labels[lesion], minlength=int(labels.max()) + 1)
    region_mm = 2.0 * np.sqrt(area / math.pi) * cl.spec.mm_per_element
    if fronts is None:
        return PatchField(dev, labels, region_mm, clipped, float(mm_per_texel))
    return PatchField(dev, labels, region_mm, clipped, float(mm_per_texel), *fronts)


@dataclass
class ClusterTexels:
    """One cluster's lesion texels in one target: flat index, M, grid region label and,
    with an exclusion, :func:`texel_exclusion` (else None)."""

    flat: np.ndarray
    mval: np.ndarray
    local_id: np.ndarray
    exclusion: np.ndarray | None

    @classmethod
    def empty(cls, with_exclusion: bool) -> "ClusterTexels":
        return cls(np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.int64),
                   np.zeros(0, np.float32) if with_exclusion else None)


def sample_patch(geo: SurfaceGeometry, cl: Cluster, field: PatchField, tex: PatchTexels,
                 M_d: float, vertex_exclusion: np.ndarray | None = None) -> ClusterTexels:
    """M at the patch texels (bilinear, thesis §5.2), healthy texels dropped (below 0.1 %
    of M_d the texel stays exactly M_d). With the front grids of a sharp :class:`PatchField`
    the border is drawn at the front, anti-aliased over one texel (:func:`front_transfer`)."""
    from ..render.scale import sample_bilinear

    if tex.flat.size == 0:
        return ClusterTexels.empty(vertex_exclusion is not None)
    e = 1.0 / cl.spec.mm_per_element
    n = field.dev.shape[0]
    c = (n - 1) / 2.0
    uv = patch_coords(tex.points_mm, cl.centre, cl.t1, cl.t2)
    rows = c - uv[:, 1] * e
    cols = c + uv[:, 0] * e
    val = sample_bilinear(field.dev, rows, cols, 0.0)
    if field.front is not None:
        a = np.abs(val)
        P = sample_bilinear(field.plateau, rows, cols, 0.0)
        fr = sample_bilinear(field.front, rows, cols, 0.0)
        px = tex.mm_per_texel * e                       # elements per texel
        g = sample_bilinear(field.front_slope, rows, cols, 0.0) * px
        dp = sample_bilinear(field.front_depth, rows, cols, 0.0)
        val = (np.where(val < 0, -1.0, 1.0)
               * front_transfer(a, P, fr, g, dp, ramp=np.maximum(FRONT_RAMP, px))).astype(np.float32)
    lesion = np.abs(val) > 1e-3 * M_d
    rr_i = np.clip(np.rint(rows[lesion]).astype(np.int64), 0, n - 1)
    cc_i = np.clip(np.rint(cols[lesion]).astype(np.int64), 0, n - 1)
    excl = None
    if vertex_exclusion is not None:
        excl = texel_exclusion(geo.mesh, tex.triangle[lesion], tex.bary[lesion], vertex_exclusion)
    return ClusterTexels(tex.flat[lesion], (np.float32(M_d) + val[lesion]).astype(np.float32),
                         field.labels[rr_i, cc_i].astype(np.int64), excl)


def resample_cluster(geos: list[SurfaceGeometry], cl: Cluster, M: np.ndarray, M_d: float,
                     normal_agreement: float, vertex_exclusion: np.ndarray | None = None
                     ) -> tuple[PatchField | None, list[ClusterTexels]]:
    """Pipeline stage 4 for one cluster: its M at the texels of every target.

    The grid is prefiltered once for the median texel size over all targets' patch texels
    (:func:`patch_field`), so targets that meet show the same M at their border. Returns
    ``(field, texels per target)``; ``field`` is None when no target has a texel in the patch.
    """
    return resample_cluster_grids(geos, cl, [M], M_d, normal_agreement, vertex_exclusion)[0]


def resample_cluster_grids(geos: list[SurfaceGeometry], cl: Cluster, Ms: Sequence[np.ndarray],
                           M_d: float, normal_agreement: float,
                           vertex_exclusion: np.ndarray | None = None
                           ) -> list[tuple[PatchField | None, list[ClusterTexels]]]:
    """:func:`resample_cluster` for several grids of one cluster (the growth stages of one
    run, thesis §4.4): the patch's texels are found once, each grid is prepared and sampled
    there. One ``(field, texels per target)`` per grid."""
    cand = geos[0].index.connected_candidates(cl.centre, cl.radius_mm, cl.seed_tris) if geos else None
    texels = [patch_texels(g, cl, normal_agreement, cand) for g in geos]
    sizes = [t.mm_per_texel for t in texels if t.flat.size]
    if not sizes:
        return [(None, [ClusterTexels.empty(vertex_exclusion is not None) for _ in geos])
                for _ in Ms]
    tmm = float(np.median(np.concatenate(sizes)))
    out = []
    for M in Ms:
        field = patch_field(cl, M, M_d, tmm)
        out.append((field, [sample_patch(g, cl, field, t, M_d, vertex_exclusion)
                            for g, t in zip(geos, texels)]))
    return out


def merge_clusters(flat_parts: list, m_parts: list, id_parts: list, M_d: float,
                   exclusion_parts: list | None = None):
    """One value per texel from the clusters' resampled texels: where patches overlap, the
    stronger deviation from M_d wins.

    Returns ``(flat, mval, ids)``: sorted unique flat texel indices, their M and lesion ids;
    with ``exclusion_parts`` (the clusters' :func:`texel_exclusion`), ``(flat, mval, ids,
    exclusion)``.
    """
    flat = np.concatenate(flat_parts) if flat_parts else np.zeros(0, np.int64)
    mval = np.concatenate(m_parts) if m_parts else np.zeros(0, np.float32)
    ids = np.concatenate(id_parts) if id_parts else np.zeros(0, np.int32)
    excl = None
    if exclusion_parts is not None:
        excl = np.concatenate(exclusion_parts) if exclusion_parts else np.zeros(0, np.float32)
    if flat.size:
        order = np.lexsort((-np.abs(mval - M_d), flat))
        flat, mval, ids = flat[order], mval[order], ids[order]
        first = np.ones(flat.size, bool); first[1:] = flat[1:] != flat[:-1]
        flat, mval, ids = flat[first], mval[first], ids[first]
        if excl is not None:
            excl = excl[order][first]
    return (flat, mval, ids) if excl is None else (flat, mval, ids, excl)
