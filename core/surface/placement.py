"""Where lesions start on a character: sun exposure, vertex-group weights, given points.

Solar lentigines ("age spots", thesis ch. 3) appear on chronically sun-exposed skin: face,
backs of the hands, forearms. The thesis places the mutated element by hand (§4.3, Fig. 4.1);
on a character we draw seed sites on the surface, seeded and deterministic, with an optional
minimum spacing, from a per-vertex weight.

How sun exposure is judged (:func:`sun_exposure`) — for a standing human in Blender's frame
(Z up, facing −Y, the MakeHuman/MPFB default; other frames via ``up`` / ``forward``):

* height fraction ``h`` of each vertex within the bounding box along ``up``;
* lateral distance ``d`` from the body's vertical mid-line (bounding-box centre);
* **head**: ``h ≥ 0.87`` (a head is ~1/7.5 of body height), blended in over 0.86–0.88;
* **forearms and hands**: above mid-height (``h ≥ 0.45``, which leaves out legs and feet) and
  farther out than 58 % of the arm reach (the largest ``d`` above mid-height), blended over
  0.52–0.62 of the reach; this finds the distal arms in A- and T-poses;
* within these regions the weight is how much the skin faces the sky or the front:
  ``max(n·up, n·forward, 0.6·|n·side|)`` for the head (face, scalp, temples, ears; not the
  back of the head) and ``max(n·up, n·forward, n·outward)`` for the arms (backs of hands and
  dorsal forearms, not palms or the inner arm);
* elsewhere ``elsewhere`` (default 0: skin usually covered by clothes);
* no weight on the lips and the nail-bearing fingertips (:func:`lips_and_nails`): solar
  lentigines grow on sun-exposed epidermis, not on the vermilion nor on nail plates.
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .texels import MeshArrays, triangle_areas_mm2, vertex_normals

__all__ = ["SurfaceSites", "sun_exposure", "lips_and_nails", "body_region_of_points", "placement_weights", "eligible_area_mm2",
           "sample_sites", "sites_from_points", "closest_points_on_triangles", "PlacedSites",
           "PLACEMENT_METHODS", "place_sites", "place_sun", "place_weights", "place_all",
           "place_points"]


@dataclass(frozen=True)
class SurfaceSites:
    """Seed sites on the surface.

    Attributes
    ----------
    points_mm : (n, 3) float64 surface points in mm.
    normals : (n, 3) float64 unit surface normals there.
    triangles : (n,) int32 triangle each point lies on.
    """

    points_mm: np.ndarray
    normals: np.ndarray
    triangles: np.ndarray

    def __len__(self) -> int:
        return int(self.points_mm.shape[0])


def _smoothstep(x: np.ndarray, a: float, b: float) -> np.ndarray:
    t = np.clip((x - a) / (b - a), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _unit(v, name: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if v.shape != (3,) or not np.isfinite(n) or n == 0:
        raise ValueError(f"{name} must be a non-zero 3-vector, got {v!r}")
    return v / n


def _frame(up, forward) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    up = _unit(up, "up"); fwd = _unit(forward, "forward")
    fwd = _unit(fwd - up * (fwd @ up), "forward (not parallel to up)")
    return up, fwd, np.cross(fwd, up)


def sun_exposure(mesh: MeshArrays, up=(0.0, 0.0, 1.0), forward=(0.0, -1.0, 0.0),
                 elsewhere: float = 0.0, regions: bool = True,
                 exclude_lips_nails: bool = True, exclusion: np.ndarray | None = None) -> np.ndarray:
    """(V,) sun-exposure weight in [0, 1] for a standing human (see the module docstring).

    Parameters
    ----------
    mesh : MeshArrays of a standing human.
    up, forward : 3-vectors
        World directions of the body's up and facing direction (Blender: +Z, −Y).
    elsewhere : float in [0, 1]
        Weight of skin outside head and distal arms.
    regions : bool
        False drops the body-region test and keeps only the orientation weight
        ``max(n·up, n·forward)`` everywhere (for meshes that are not a whole standing body:
        a head, a hand, a bust).
    exclude_lips_nails : bool
        With ``regions``, multiply by ``1 − lips_and_nails(mesh)``: no weight on the lips
        (vermilion and mouth) nor the fingertips that carry the nails (:func:`lips_and_nails`).
    exclusion : (V,) float32, optional
        ``lips_and_nails(mesh, up, forward)`` if already computed (the surface pipeline also
        fades the lesions over it); computed here when None.
    """
    if not 0.0 <= float(elsewhere) <= 1.0:
        raise ValueError(f"elsewhere must be in [0, 1], got {elsewhere!r}")
    up, fwd, side = _frame(up, forward)
    p = mesh.positions_mm
    n = vertex_normals(mesh)
    if not regions:
        return np.clip(np.maximum(n @ up, n @ fwd), 0.0, 1.0).astype(np.float32)
    z, h, lat, centre, d, r = _body_coordinates(p, up, side)
    upper = h >= 0.45
    head = _smoothstep(h, 0.86, 0.88)
    arms = _smoothstep(r, 0.52, 0.62) * upper * (1.0 - head)
    nu, nf, ns = n @ up, n @ fwd, n @ side
    outward = ns * np.sign(lat - centre)
    face_w = np.clip(np.maximum.reduce([nu, nf, 0.6 * np.abs(ns)]), 0.0, 1.0)
    arm_w = np.clip(np.maximum.reduce([nu, nf, outward]), 0.0, 1.0)
    w = head * face_w + arms * arm_w
    rest = np.clip(1.0 - head - arms, 0.0, 1.0)
    w = np.clip(w + rest * float(elsewhere), 0.0, 1.0)
    if exclude_lips_nails:
        w = w * (1.0 - (lips_and_nails(mesh, up, forward) if exclusion is None else exclusion))
    return w.astype(np.float32)


def _body_coordinates(p: np.ndarray, up: np.ndarray, side: np.ndarray) -> tuple:
    """The body-region coordinates of :func:`sun_exposure` (module docstring), per vertex.

    Returns ``(z, h, lat, centre, d, r)``: height along ``up``, height fraction in the
    bounding box, lateral coordinate, the body's mid-line, distance from it, and that
    distance as a fraction of the arm reach (the largest distance above mid-height).
    """
    z = p @ up
    h = (z - z.min()) / max(np.ptp(z), 1e-9)
    lat = p @ side
    centre = 0.5 * (lat.min() + lat.max())
    d = np.abs(lat - centre)
    upper = h >= 0.45
    reach = d[upper].max() if upper.any() else d.max()
    return z, h, lat, centre, d, d / max(reach, 1e-9)


def _edges(mesh: MeshArrays) -> np.ndarray:
    t = mesh.triangles
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def _graph(p: np.ndarray, e: np.ndarray):
    from scipy.sparse import coo_matrix

    length = np.maximum(np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1), 1e-9)
    return coo_matrix((length, (e[:, 0], e[:, 1])), shape=(len(p),) * 2).tocsr()


def _fingertips(p: np.ndarray, e: np.ndarray, arm: np.ndarray, proximal: np.ndarray,
                prominence_mm: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Finger and thumb ends: the protrusions of the arm region.

    ``g`` is the geodesic (mesh-edge) distance from the arm's proximal cut; along a finger its
    level sets are cross-sections. A tip is a local maximum of ``g`` whose superlevel region
    ``g ≥ g_tip − prominence_mm`` holds nothing higher: the end of a protrusion at least
    ``prominence_mm`` long, which drops knuckle-level maxima and the noise of the edge metric.

    Returns the vertex ids of each such end (that superlevel region) and ``g`` (−1 off the arm).
    """
    from scipy.sparse.csgraph import connected_components, dijkstra

    e = e[arm[e[:, 0]] & arm[e[:, 1]]]
    src = np.flatnonzero(proximal & arm)
    if e.shape[0] == 0 or src.size == 0:
        return [], np.full(len(p), -1.0)
    g = dijkstra(_graph(p, e), directed=False, indices=src, min_only=True)
    g = np.where(np.isfinite(g) & arm, g, -1.0)
    nb = np.full(len(p), -1.0)
    np.maximum.at(nb, e[:, 0], g[e[:, 1]]); np.maximum.at(nb, e[:, 1], g[e[:, 0]])
    ends = []
    for v in np.flatnonzero((g >= 0) & (g >= nb)):
        keep = g >= g[v] - prominence_mm
        sub = e[keep[e[:, 0]] & keep[e[:, 1]]]
        _, lab = connected_components(_graph(p, sub), directed=False)
        end = np.flatnonzero((lab == lab[v]) & keep)
        if not (g[end] > g[v]).any():
            ends.append(end)
    return ends, g


#: the last few :func:`lips_and_nails` results, keyed by the mesh's bytes and the frame: a
#: user trying seeds on one character re-reads the same mesh every click (≈ 0.09 s each)
_EXCLUSION_MEMO: OrderedDict[tuple, np.ndarray] = OrderedDict()
_EXCLUSION_MEMO_SIZE = 4


def lips_and_nails(mesh: MeshArrays, up=(0.0, 0.0, 1.0), forward=(0.0, -1.0, 0.0)) -> np.ndarray:
    """(V,) float32 in [0, 1]: 1 on the lips and on the nail-bearing fingertips, 0 elsewhere
    (:func:`_lips_and_nails`). A pure function of the positions, triangles and frame, so a
    mesh with the same bytes gets the remembered result (a new array each call)."""
    p, t = np.ascontiguousarray(mesh.positions_mm), np.ascontiguousarray(mesh.triangles)
    h = hashlib.sha1(p.view(np.uint8).reshape(-1))
    h.update(t.view(np.uint8).reshape(-1))
    key = (h.digest(), p.dtype.str, p.shape, t.dtype.str, t.shape,
           tuple(np.asarray(up, float).tolist()), tuple(np.asarray(forward, float).tolist()))
    hit = _EXCLUSION_MEMO.get(key)
    if hit is None:
        hit = _EXCLUSION_MEMO[key] = _lips_and_nails(mesh, up, forward)
        while len(_EXCLUSION_MEMO) > _EXCLUSION_MEMO_SIZE:
            _EXCLUSION_MEMO.popitem(last=False)
    _EXCLUSION_MEMO.move_to_end(key)
    return hit.copy()


def _lips_and_nails(mesh: MeshArrays, up=(0.0, 0.0, 1.0), forward=(0.0, -1.0, 0.0)) -> np.ndarray:
    """(V,) float32 in [0, 1]: 1 on the lips and on the nail-bearing fingertips, 0 elsewhere.

    Solar lentigines grow on sun-exposed epidermis, not on the vermilion of the lips nor on
    nail plates. Found from the geometry of a standing human (the reading of
    :func:`sun_exposure`); lengths are given for a 1.67 m body and scale with its height.

    * **Nails**: on the arm region of :func:`sun_exposure` (above mid-height, farther out than
      52 % of the reach), ``g`` = geodesic distance along mesh edges from the arm's proximal
      cut; along a finger its level sets are cross-sections. Finger and thumb tips are the
      ends of its protrusions: local maxima of ``g`` that stand at least 20 mm above any path
      to a higher vertex (:func:`_fingertips`). The last 14 mm of each finger and thumb
      (``g ≥ g_tip − 14 mm``) lose their weight, blended back over 14–19 mm: the nail plate
      and, all around the last phalanx, the pulp (glabrous palmar skin, where solar
      lentigines do not grow either) — not only the dorsal side, a rule that needs no
      per-finger dorsal direction.
    * **Lips**: the mouth is found as the oral pocket: head vertices (height fraction ≥ 0.86)
      facing backwards (``n·forward < −0.5``) yet within 30 mm of the most forward point of the
      head (the nose tip), below it and within 40 mm of the head's mid-line. The lip margins
      are the forward-facing vertices within 5 mm of the pocket; their lateral extent gives the
      mouth corners (half-width ``a``) and their median height the line where the lips meet.
      Weight goes on an ellipse around it, ``1.08 a`` wide each side and ``0.5 a`` up /
      ``0.6 a`` down (the vermilion of the upper / lower lip) for vertices within 45 mm of the
      nose tip in depth, blended out over 1–1.2 × the ellipse radius. A mesh without a mouth
      pocket (sealed lips) gets no lip exclusion.
    """
    from scipy.spatial import cKDTree

    up, fwd, side = _frame(up, forward)
    p = mesh.positions_mm
    out = np.zeros(p.shape[0])
    if p.shape[0] == 0:
        return out.astype(np.float32)
    n = vertex_normals(mesh)
    z, h, lat, centre, d, r = _body_coordinates(p, up, side)
    s = max(np.ptp(z), 1e-9) / 1666.0        # lengths below are for the 1.67 m sample body
    upper = h >= 0.45
    e = _edges(mesh)

    arm = upper & (r >= 0.52) & (h < 0.86)
    ends, g = _fingertips(p, e, arm, r < 0.54, 20.0 * s)
    for end in ends:                          # the last 14 mm of the finger, blended to 19 mm
        out[end] = np.maximum(out[end], 1.0 - _smoothstep(g[end].max() - g[end], 14.0 * s, 19.0 * s))

    head = h >= 0.86
    if head.any():
        depth = p @ fwd
        nose = np.flatnonzero(head)[np.argmax(depth[head])]
        hc = 0.5 * (lat[head].min() + lat[head].max())
        near = head & (depth > depth[nose] - 30.0 * s)
        pocket = near & (n @ fwd < -0.5) & (z < z[nose]) & (np.abs(lat - hc) < 40.0 * s)
        front = near & (n @ fwd > 0.3)
        if pocket.sum() >= 3 and front.any():
            dist, _ = cKDTree(p[pocket]).query(p[front])
            margin = np.flatnonzero(front)[dist < 5.0 * s]
            a = 0.5 * np.ptp(lat[margin]) if margin.size else 0.0
            if margin.size >= 3 and a > 5.0 * s:              # a mouth, not a dimple
                mc = 0.5 * (lat[margin].min() + lat[margin].max())
                zm = float(np.median(z[margin]))
                dz = z - zm
                b = np.where(dz > 0, 0.5 * a, 0.6 * a)
                rad = np.sqrt(((lat - mc) / (1.08 * a)) ** 2 + (dz / b) ** 2)
                lips = (1.0 - _smoothstep(rad, 1.0, 1.2)) * head * (depth > depth[nose] - 45.0 * s)
                out = np.maximum(out, lips)
    return out.astype(np.float32)


def body_region_of_points(mesh: MeshArrays, points_mm, up=(0.0, 0.0, 1.0),
                          forward=(0.0, -1.0, 0.0)) -> list[str]:
    """Body region of each point for :func:`core.render.scale.elements_per_mm` (thesis §5.2).

    Same bounding-box reading of a standing human as :func:`sun_exposure`: ``"head"`` above
    0.87 of the height, ``"upper_limb"`` above mid-height and farther out than 45 % of the arm
    reach (shoulder to hand), ``"lower_limb"`` below 0.47 of the height, else ``"trunk"``.
    """
    up = _unit(up, "up"); fwd = _unit(forward, "forward")
    fwd = _unit(fwd - up * (fwd @ up), "forward (not parallel to up)")
    side = np.cross(fwd, up)
    p = mesh.positions_mm
    z = p @ up
    lat = p @ side
    centre = 0.5 * (lat.min() + lat.max())
    upper = (z - z.min()) / max(np.ptp(z), 1e-9) >= 0.45
    reach = np.abs(lat - centre)[upper].max() if upper.any() else np.abs(lat - centre).max()
    q = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    h = (q @ up - z.min()) / max(np.ptp(z), 1e-9)
    d = np.abs(q @ side - centre) / max(reach, 1e-9)
    out = np.where(h >= 0.87, "head", np.where((h >= 0.45) & (d >= 0.45), "upper_limb",
                                               np.where(h < 0.47, "lower_limb", "trunk")))
    return [str(r) for r in out]


def placement_weights(mesh: MeshArrays, placement: str, exclude_lips_nails: bool = True,
                      exclusion: np.ndarray | None = None) -> np.ndarray:
    """(V,) weights for ``placement`` in {"sun", "weights", "all"}.

    "sun" is :func:`sun_exposure` (without the lips and nails unless ``exclude_lips_nails`` is
    False; ``exclusion``, a precomputed :func:`lips_and_nails`, is passed on); "weights" uses
    ``mesh.vertex_weights`` (a vertex group); "all" is uniform over the skin.
    """
    if placement == "sun":
        return sun_exposure(mesh, exclude_lips_nails=exclude_lips_nails, exclusion=exclusion)
    if placement == "all":
        return np.ones(mesh.positions_mm.shape[0], np.float32)
    if placement == "weights":
        if mesh.vertex_weights is None:
            raise ValueError("placement='weights' needs mesh.vertex_weights (a vertex group)")
        return mesh.vertex_weights
    raise ValueError(f"placement must be one of 'sun', 'weights', 'all', 'points'; got {placement!r}")


def _triangle_weights(mesh: MeshArrays, vertex_w: np.ndarray) -> np.ndarray:
    return triangle_areas_mm2(mesh) * vertex_w[mesh.triangles].mean(axis=1)


def eligible_area_mm2(mesh: MeshArrays, vertex_w: np.ndarray) -> float:
    """Weighted skin area Σ area·w in mm² (for counts given as lesions per dm²)."""
    return float(_triangle_weights(mesh, np.asarray(vertex_w, np.float64)).sum())


def _point_normals(mesh: MeshArrays, tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    vn = vertex_normals(mesh)
    n = np.einsum("kc,kcd->kd", bary, vn[mesh.triangles[tri]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


def canonical_triangles(mesh: MeshArrays) -> tuple[np.ndarray, np.ndarray]:
    """A face-order-free listing of the mesh's triangles: (order (T,), corners (T, 3)).

    ``mesh.triangles[order[:, None], corners]`` lists the triangles sorted by their corner
    positions, each with its corners sorted by position (x, then y, then z). Two meshes with
    the same triangles in another face order or with rotated corners give the same listing,
    so random draws over the listing (:func:`sample_sites`) land on the same surface points.
    Only comparisons of the given coordinates are used: no rounding, no arithmetic.
    """
    c = mesh.positions_mm[mesh.triangles]                        # (T, 3 corners, 3 xyz)
    # sort the 3 corners of each triangle: lexicographic by (x, y, z) with a stable sort per key
    corners = np.tile(np.arange(3), (c.shape[0], 1))
    for axis in (2, 1, 0):
        key = np.take_along_axis(c[:, :, axis], corners, axis=1)
        corners = np.take_along_axis(corners, np.argsort(key, axis=1, kind="stable"), axis=1)
    s = np.take_along_axis(c, corners[:, :, None], axis=1).reshape(c.shape[0], 9)
    order = np.lexsort(s.T[::-1])                                 # first corner's x is the primary key
    return order.astype(np.int64), corners[order]


def sample_sites(mesh: MeshArrays, vertex_w: np.ndarray, count: int, seed: int = 0,
                 min_spacing_mm: float = 0.0, oversample: int = 30) -> SurfaceSites:
    """Draw ``count`` random surface points with density ∝ area × weight.

    The weight is interpolated linearly inside each triangle, so the density vanishes where
    the weight does: no site where the weight is 0 (an excluded lip or nail, a vertex group's
    zero), and fewer towards it.

    Parameters
    ----------
    mesh : MeshArrays
    vertex_w : (V,) weights ≥ 0 (see :func:`placement_weights`).
    count : int in [0, 100000]
    seed : int
        Same seed ⇒ bit-identical sites.
    min_spacing_mm : float ≥ 0
        Minimum 3-D distance between accepted sites (greedy, in draw order). When the skin
        cannot hold ``count`` sites that far apart, fewer are returned.
    """
    if not isinstance(count, (int, np.integer)) or not 0 <= count <= 100_000:
        raise ValueError(f"count must be an integer in [0, 100000], got {count!r}")
    if not np.isfinite(min_spacing_mm) or min_spacing_mm < 0:
        raise ValueError(f"min_spacing_mm must be >= 0, got {min_spacing_mm!r}")
    w = np.asarray(vertex_w, dtype=np.float64)
    if w.shape != (mesh.positions_mm.shape[0],) or not np.isfinite(w).all() or (w < 0).any():
        raise ValueError("vertex_w must have shape (V,) with finite values >= 0")
    # canonical order: triangles sorted by their corner positions, each triangle's corners
    # sorted too, so the same surface draws the same sites whatever order the mesh lists its
    # faces and corners in (Blender's primitives and importers differ between sessions)
    order, corners = canonical_triangles(mesh)
    tris = mesh.triangles[order[:, None], corners]                 # (T, 3) canonical
    cmm = mesh.positions_mm[tris]                                  # (T, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(cmm[:, 1] - cmm[:, 0], cmm[:, 2] - cmm[:, 0]), axis=1)
    wc_all = w[tris]
    tw = area * wc_all.mean(axis=1)
    total = tw.sum()
    if count and total <= 0:
        raise ValueError("no eligible skin: every placement weight is 0 (check the vertex group "
                         "or use placement='all')")
    rng = np.random.default_rng(seed)
    n_draw = count * (oversample if min_spacing_mm > 0 else 1)
    cdf = np.cumsum(tw) / total
    tc = np.minimum(np.searchsorted(cdf, rng.random(n_draw), side="right"), len(tw) - 1)
    # inside the triangle the density follows the interpolated weight Σ w_k λ_k: pick corner k
    # with probability w_k / Σ w, then λ ~ Dirichlet(1 + e_k) (uniform λ weighted by λ_k), so
    # no site lands where the weight is 0 and few land next to a zero-weight corner
    wc = wc_all[tc]
    k = (rng.random(n_draw)[:, None] * wc.sum(1, keepdims=True) >= np.cumsum(wc, 1)).sum(1)
    alpha = 1.0 + (np.arange(3) == np.minimum(k, 2)[:, None])
    g = rng.standard_gamma(alpha)
    bary_c = g / g.sum(1, keepdims=True)
    pts = np.einsum("kc,kcd->kd", bary_c, cmm[tc])
    tri = order[tc]
    bary = np.empty_like(bary_c)                                   # in the mesh's corner order
    np.put_along_axis(bary, corners[tc], bary_c, axis=1)
    if min_spacing_mm > 0 and n_draw:
        keep = []
        acc = np.empty((0, 3))
        for i in range(n_draw):  # greedy rejection; loop over lesion candidates, not texels
            if acc.shape[0] and np.min(np.sum((acc - pts[i]) ** 2, axis=1)) < min_spacing_mm ** 2:
                continue
            keep.append(i); acc = np.vstack([acc, pts[i]])
            if len(keep) == count:
                break
        idx = np.asarray(keep, dtype=np.int64)
    else:
        idx = np.arange(n_draw)
    return SurfaceSites(pts[idx], _point_normals(mesh, tri[idx], bary[idx]), tri[idx].astype(np.int32))


def closest_points_on_triangles(p: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of each triangle to each query (vectorised).

    Parameters
    ----------
    p : (n, 3) query points; corners : (n, 3, 3) one triangle per query.

    Returns
    -------
    points : (n, 3); bary : (n, 3) barycentrics of the closest points.
    """
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    e0, e1 = b - a, c - a
    d00 = np.sum(e0 * e0, 1); d01 = np.sum(e0 * e1, 1); d11 = np.sum(e1 * e1, 1)
    d20 = np.sum((p - a) * e0, 1); d21 = np.sum((p - a) * e1, 1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-30)
    v = (d11 * d20 - d01 * d21) / den; w = (d00 * d21 - d01 * d20) / den
    bary = np.column_stack([1 - v - w, v, w])
    inside = (bary >= 0).all(1)
    best = np.einsum("kc,kcd->kd", bary, corners)
    dist = np.where(inside, np.sum((best - p) ** 2, 1), np.inf)
    for i, j in ((0, 1), (1, 2), (2, 0)):  # else clamp onto the nearest edge
        s, e = corners[:, i], corners[:, j]
        t = np.clip(np.sum((p - s) * (e - s), 1) / np.maximum(np.sum((e - s) ** 2, 1), 1e-30), 0, 1)
        q = s + t[:, None] * (e - s)
        dq = np.sum((q - p) ** 2, 1)
        better = dq < dist
        best[better] = q[better]; dist[better] = dq[better]
        bb = np.zeros_like(bary); bb[:, i] = 1 - t; bb[:, j] = t
        bary[better] = bb[better]
    return best, bary


def sites_from_points(mesh: MeshArrays, points_mm, candidates: int = 16) -> SurfaceSites:
    """Snap given points (e.g. the 3-D cursor, in mm) onto the nearest surface point.

    The nearest triangle is searched among the ``candidates`` triangles whose centroids are
    nearest (KD-tree), which is exact for reasonable meshes.
    """
    from scipy.spatial import cKDTree

    q = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3) if len(points_mm) else np.zeros((0, 3))
    if not np.isfinite(q).all():
        raise ValueError("points_mm must be finite (x, y, z) triples in mm")
    if q.shape[0] == 0:
        return SurfaceSites(q, q.copy(), np.zeros(0, np.int32))
    corners = mesh.corners_mm
    tree = cKDTree(corners.mean(axis=1))
    k = min(candidates, corners.shape[0])
    _, cand = tree.query(q, k=k)
    cand = np.asarray(cand).reshape(q.shape[0], k)
    rep = np.repeat(q, k, axis=0)
    pts, bary = closest_points_on_triangles(rep, corners[cand.ravel()])
    d = np.sum((pts - rep) ** 2, 1).reshape(-1, k)
    pick = np.argmin(d, axis=1)
    rows = np.arange(q.shape[0]) * k + pick
    tri = cand.ravel()[rows]
    return SurfaceSites(pts[rows], _point_normals(mesh, tri, bary[rows]), tri.astype(np.int32))


# --- placement rules: a registry in colour-science's style --------------------------------

@dataclass
class PlacedSites:
    """What a placement rule returns (pipeline stage 1).

    Attributes
    ----------
    sites : SurfaceSites
    requested : int, lesions asked for (``count``, or from ``density_per_dm2``).
    eligible_mm2 : float, Σ area × weight of the skin drawn from (NaN for given points).
    exclusion : (V,) float in [0, 1] or None, skin the lesions fade to nothing over
        (:func:`lips_and_nails`), None when nothing is excluded.
    warnings : list of str.
    """

    sites: SurfaceSites
    requested: int
    eligible_mm2: float
    exclusion: np.ndarray | None = None
    warnings: list = None

    def __post_init__(self):
        if self.warnings is None:
            self.warnings = []
        if self.exclusion is not None and not np.any(self.exclusion):
            self.exclusion = None


def _random_sites(mesh: MeshArrays, w: np.ndarray, settings, exclusion=None,
                  warnings=None, eligible: float | None = None) -> PlacedSites:
    warnings = [] if warnings is None else warnings
    eligible = eligible_area_mm2(mesh, w) if eligible is None else eligible
    count = settings.count
    if settings.density_per_dm2 is not None:
        count = int(round(settings.density_per_dm2 * eligible / 1e4))
    sites = sample_sites(mesh, w, count, seed=settings.seed, min_spacing_mm=settings.min_spacing_mm)
    if len(sites) < count:
        warnings.append(f"placed {len(sites)} of {count} lesions: not enough eligible skin "
                        f"for min_spacing_mm = {settings.min_spacing_mm}")
    return PlacedSites(sites, int(count), eligible, exclusion, warnings)


def place_sun(mesh: MeshArrays, settings) -> PlacedSites:
    """Sun-exposed skin of a standing body (:func:`sun_exposure`), without the lips and
    nails unless ``settings.exclude_lips_nails`` is False; a mesh that is not a whole body
    (a head, a hand) is judged by skin orientation alone, with a warning."""
    exclusion = lips_and_nails(mesh) if settings.exclude_lips_nails else None
    w = placement_weights(mesh, "sun", exclude_lips_nails=settings.exclude_lips_nails,
                          exclusion=exclusion)
    eligible = eligible_area_mm2(mesh, w)
    warnings = []
    if eligible < 0.005 * eligible_area_mm2(mesh, np.ones_like(w)):
        # not a whole standing body: judge by orientation alone; the body reading that
        # finds lips and nails does not apply
        w = sun_exposure(mesh, regions=False)
        eligible = eligible_area_mm2(mesh, w)
        exclusion = None
        warnings.append("mesh does not look like a standing body: sun exposure judged "
                        "by skin orientation only (facing up or forward)")
    return _random_sites(mesh, w, settings, exclusion, warnings, eligible)


def place_weights(mesh: MeshArrays, settings) -> PlacedSites:
    """Random, weighted by ``mesh.vertex_weights`` (a vertex group)."""
    return _random_sites(mesh, placement_weights(mesh, "weights"), settings)


def place_all(mesh: MeshArrays, settings) -> PlacedSites:
    """Random, uniform over the whole mesh."""
    return _random_sites(mesh, placement_weights(mesh, "all"), settings)


def place_points(mesh: MeshArrays, settings) -> PlacedSites:
    """One lesion at each of ``settings.points_mm`` (snapped to the surface)."""
    sites = sites_from_points(mesh, settings.points_mm)
    return PlacedSites(sites, len(sites), float("nan"))


#: name → placement rule ``function(mesh, settings: LesionSettings) -> PlacedSites``.
#: Adding a rule is one entry here; ``LesionSettings.placement`` accepts the names.
PLACEMENT_METHODS = {
    "sun": place_sun,
    "weights": place_weights,
    "all": place_all,
    "points": place_points,
}


def place_sites(mesh: MeshArrays, settings, method: str | None = None) -> PlacedSites:
    """Seed sites by the placement rule ``method`` (default ``settings.placement``)."""
    method = settings.placement if method is None else method
    try:
        fn = PLACEMENT_METHODS[method]
    except (KeyError, TypeError):
        raise ValueError(f"placement {method!r} is unknown; registered: "
                         f"{', '.join(PLACEMENT_METHODS)}") from None
    return fn(mesh, settings)
