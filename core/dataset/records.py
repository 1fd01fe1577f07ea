"""Per-lesion records of a texture run: what each lesion is, where, how large, how it looks.

Measured on the maps the run wrote, so a record describes the lesion a viewer sees:

* area in mm² = Σ over the lesion's texels of (mm per texel)², the local texel size coming
  from each triangle's 3-D area against its UV area (thesis §5.2's scale, applied per texel);
  diameter = the equal-area diameter 2·√(A/π) (as :mod:`core.model.growth` measures);
* the 3-D centre in mm = the area-weighted mean of the texels' surface points, and the body
  region of that point (:func:`core.surface.placement.body_region_of_points`);
* the UV bounding box (u right, v up, as Blender's UVs) and the texel box;
* mean ΔL*, Δa*, Δb* of the lesion's texels against the same texels before (CIELAB through
  colour-science, :mod:`core.render.colour_models.cielab`);
* the five shape indices of thesis §4.5 on the lesion's texel mask
  (:func:`core.validation.metrics.shape_indices`; in texture space, so UV stretch enters).

What the run knows and the maps do not (preset, seed, target diameter, age in steps,
growth stage) comes in ``meta`` and is copied into the record. The UDIM tile the texture
is (``udim_tile``: the record gets it and its UV box in UDIM coordinates) and the material
of each triangle (``tri_material``: the record names the one under most of the lesion's
texels) come as arguments. :func:`merge_parts` joins the records of one lesion that lies on
several textures (a material or tile border) into one for the rendered views.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..io.codes import codes_to_float
from ..render.colour_models.cielab import rgb_to_lab
from ..surface.placement import body_region_of_points
from ..surface.texels import MeshArrays, rasterize
from ..validation.metrics import MIN_AREA, shape_indices

__all__ = ["LesionRecord", "lesion_records", "merge_parts", "udim_offset"]


@dataclass
class LesionRecord:
    """One lesion of a texture (JSON-ready with :meth:`to_dict`).

    Attributes
    ----------
    id : int, the lesion's value in the ``lesion_id`` channel (stable for a seed).
    kind : str, lesion type (``lentigo``, ``melanoma``, ``igh``, …).
    area_mm2, diameter_mm : measured size on the skin (equal-area diameter).
    centre_mm : (x, y, z) of the lesion's centre on the surface, object space in mm.
    body_region : region of that centre (head, upper_limb, trunk, lower_limb).
    uv_bbox : [u_min, v_min, u_max, v_max] in UV units; texel_bbox [row0, col0, row1, col1)
        half-open, row 0 = top.
    texels : number of texels.
    delta_lab : mean [ΔL*, Δa*, Δb*] against the skin before.
    shape : the five indices of thesis §4.5 (None when the lesion has under MIN_AREA texels).
    meta : what the run passed (preset, seed, target_diameter_mm, age_steps, material, tile …).
    """

    id: int
    kind: str
    area_mm2: float
    diameter_mm: float
    centre_mm: list
    body_region: str
    uv_bbox: list
    texel_bbox: list
    texels: int
    delta_lab: list
    shape: dict | None
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(d.pop("meta"))
        return d


def _boxes(ids: np.ndarray, present: np.ndarray) -> dict[int, tuple[int, int, int, int]]:
    """Half-open texel box of each id, from one sorted pass over the lesion texels."""
    rows, cols = np.nonzero(ids > 0)
    vals = ids[rows, cols]
    order = np.argsort(vals, kind="stable")
    vals, rows, cols = vals[order], rows[order], cols[order]
    starts = np.searchsorted(vals, present)
    ends = np.searchsorted(vals, present, side="right")
    return {int(i): (int(rows[s:e].min()), int(rows[s:e].max()) + 1, int(cols[s:e].min()),
                     int(cols[s:e].max()) + 1) for i, s, e in zip(present, starts, ends)}


def udim_offset(tile: int) -> tuple[int, int]:
    """(u, v) offset of UDIM ``tile`` (1001 + u + 10·v; Blender's tile numbering).

    Raises
    ------
    ValueError
        If ``tile`` is not 1001..1999 with u in 0..9.
    """
    t = int(tile)
    if not 1001 <= t <= 1999:
        raise ValueError(f"UDIM tile {tile!r}: allowed 1001 to 1999")
    return (t - 1001) % 10, (t - 1001) // 10


def lesion_records(mesh: MeshArrays, lesion_id: np.ndarray, base_rgb: np.ndarray,
                   rgb: np.ndarray, encoding: str = "srgb",
                   meta: Mapping[int, Mapping] | None = None,
                   kind: str = "lentigo", udim_tile: int | None = None,
                   tri_material: Sequence[str] | None = None,
                   skip_off_surface: bool = False) -> list[LesionRecord]:
    """Records of every lesion in ``lesion_id`` (0 = skin), ordered by id.

    Parameters
    ----------
    mesh : MeshArrays whose UVs the texture follows (mm).
    lesion_id : (H, W) int, the run's lesion id channel (row 0 = top).
    base_rgb, rgb : (H, W, ≥3) float in [0, 1] (or uint8 8-bit codes,
        :func:`core.io.codes.codes_to_float`), the texture before and after.
    encoding : {"srgb", "linear"} of both textures.
    meta : lesion id → extra fields (e.g. ``{"kind": "igh", "seed": 3, "age_steps": 400}``).
    kind : lesion type when ``meta`` does not name one.
    udim_tile : the UDIM tile this texture is (its UVs in ``mesh`` shifted into 0–1): the
        record gets ``udim_tile`` and ``uv_bbox_udim`` (the UV box in the mesh's own tiled
        UV coordinates); None: neither.
    tri_material : (T,) material name of each triangle of ``mesh``: the record's
        ``material`` is the one under most of the lesion's texels and ``materials`` every
        one it touches (sorted by texels); None: ``meta`` names the material, if anything.
    skip_off_surface : give no record to an id none of whose texels lies on a triangle (only
        in the islands' padding: not on the skin; e.g. the visible part of a faint lesion).
    """
    ids = np.asarray(lesion_id)
    if ids.ndim != 2:
        raise ValueError(f"lesion_id must be 2-D, got shape {ids.shape}")
    H, W = ids.shape
    base = np.asarray(base_rgb)[..., :3]
    after = np.asarray(rgb)[..., :3]
    if base.shape[:2] != (H, W) or after.shape[:2] != (H, W):
        raise ValueError(f"base_rgb {base.shape} and rgb {after.shape} must cover the lesion_id "
                         f"map {ids.shape}")
    meta = {} if meta is None else meta
    if tri_material is not None and len(tri_material) != len(mesh.triangles):
        raise ValueError(f"tri_material has {len(tri_material)} names for "
                         f"{len(mesh.triangles)} triangles")
    mat_names, mat_index = (None, None) if tri_material is None else np.unique(
        np.asarray(tri_material, dtype=str), return_inverse=True)
    du, dv = (0, 0) if udim_tile is None else udim_offset(udim_tile)
    present = np.unique(ids[ids > 0])
    out = []
    for lid, (r0, r1, c0, c1) in _boxes(ids, present).items():
        inside = ids[r0:r1, c0:c1] == lid
        samples = rasterize(mesh, (H, W), window=(r0, r1, c0, c1))
        keep = ids[samples.rows, samples.cols] == lid
        if skip_off_surface and not keep.any():
            continue
        mm = samples.mm_per_texel[keep].astype(np.float64)
        area = float((mm ** 2).sum())
        if area > 0:
            centre = (samples.points_mm[keep] * (mm ** 2)[:, None]).sum(axis=0) / area
        else:
            centre = np.zeros(3)
        region = body_region_of_points(mesh, centre[None])[0]
        lab0 = rgb_to_lab(codes_to_float(base[r0:r1, c0:c1][inside], np.float64), encoding)
        lab1 = rgb_to_lab(codes_to_float(after[r0:r1, c0:c1][inside], np.float64), encoding)
        dlab = (lab1 - lab0).mean(axis=0)
        shape = None
        if inside.sum() >= MIN_AREA:
            try:
                shape = shape_indices(np.pad(inside, 2)).to_dict()
            except ValueError:
                shape = None
        m = dict(meta.get(lid, {}))
        if udim_tile is not None:
            m["udim_tile"] = int(udim_tile)
            m["uv_bbox_udim"] = [round(du + c0 / W, 6), round(dv + 1.0 - r1 / H, 6),
                                 round(du + c1 / W, 6), round(dv + 1.0 - r0 / H, 6)]
        if mat_index is not None and keep.any():
            n = np.bincount(mat_index[samples.triangle[keep]], minlength=len(mat_names))
            order = [int(k) for k in np.argsort(-n, kind="stable") if n[k] > 0]
            m["material"] = str(mat_names[order[0]])
            m["materials"] = [str(mat_names[k]) for k in order]
        out.append(LesionRecord(
            id=lid, kind=str(m.pop("kind", kind)), area_mm2=round(area, 4),
            diameter_mm=round(2.0 * float(np.sqrt(area / np.pi)), 4),
            centre_mm=[round(float(x), 3) for x in centre], body_region=region,
            uv_bbox=[round(c0 / W, 6), round(1.0 - r1 / H, 6), round(c1 / W, 6), round(1.0 - r0 / H, 6)],
            texel_bbox=[r0, c0, r1, c1], texels=int(inside.sum()),
            delta_lab=[round(float(x), 3) for x in dlab], shape=shape, meta=m))
    return out


def merge_parts(records: Sequence[Mapping], key: str = "instance_id") -> dict[int, dict]:
    """One record per lesion from per-texture records (dicts of :meth:`LesionRecord.to_dict`)
    that share ``key``: a lesion crossing a material, UDIM tile or object border has one
    record per texture it lies on (thesis §5.2: one lesion, one mm scale on every target).

    A lesion on one texture keeps its record as is. Otherwise the record of the part with
    the most texels is the base, and ``area_mm2`` and ``texels`` are the sums, the diameter
    the equal-area diameter of the sum, ``centre_mm`` the area-weighted and ``delta_lab`` the
    texel-weighted mean; ``parts`` lists each part's material, UDIM tile, UV box, texels and
    area. ``shape`` is the largest part's (the shape indices need one connected mask).
    """
    groups: dict[int, list[Mapping]] = {}
    for r in records:
        groups.setdefault(int(r[key]), []).append(r)
    out = {}
    for k, rs in groups.items():
        if len(rs) == 1:
            out[k] = dict(rs[0])
            continue
        rs = sorted(rs, key=lambda r: -int(r["texels"]))
        area = np.array([float(r["area_mm2"]) for r in rs])
        tex = np.array([int(r["texels"]) for r in rs], np.float64)
        d = dict(rs[0])
        total = float(area.sum())
        d["area_mm2"] = round(total, 4)
        d["diameter_mm"] = round(2.0 * float(np.sqrt(total / np.pi)), 4)
        d["texels"] = int(tex.sum())
        w = area / total if total > 0 else np.full(len(rs), 1.0 / len(rs))
        d["centre_mm"] = [round(float(x), 3) for x in
                          (np.array([r["centre_mm"] for r in rs]) * w[:, None]).sum(axis=0)]
        d["delta_lab"] = [round(float(x), 3) for x in
                          (np.array([r["delta_lab"] for r in rs]) * (tex / tex.sum())[:, None]).sum(axis=0)]
        d["parts"] = [{"object": r.get("object"), "material": r.get("material"),
                       "udim_tile": r.get("udim_tile"), "uv_bbox": r["uv_bbox"],
                       "texels": int(r["texels"]), "area_mm2": r["area_mm2"]} for r in rs]
        out[k] = d
    return out
