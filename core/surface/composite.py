"""Surface pipeline, steps 5–6: colour the lesion texels and pad the islands around them.

Colour (thesis §5.3): the colour model of ``LesionSettings.colour_model``
(:data:`core.render.colour_models.COLOUR_MODELS`, "cielab" by default) on the affected texels
only, with one M_max for all lesions of all texture targets (:func:`common_M_max`);
``strength`` scales the change and ``darkness_variation`` gives each visible lesion its own
shade (:func:`lesion_shades`); over excluded skin (the lips and nails) the change fades to
nothing (:func:`fade_excluded`). The result, :class:`CompositedTexels`, is what the output
maps (:mod:`core.surface.outputs`) are computed from. Padding (:func:`pad_maps`, with
:func:`core.surface.padding.pad_islands`) runs in small windows around the changed texels
only, so cost follows the lesions; it is one loop over the output maps.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io.codes import codes_to_float
from .padding import pad_islands
from .resample import SurfaceGeometry
from .settings import LesionSettings

__all__ = ["SHADE_FULL_MM", "lesion_shades", "fade_excluded", "MergedTexels", "CompositedTexels",
           "common_M_max", "colour_texels", "pad_maps"]


SHADE_FULL_MM = 8.0     # lesions at least this wide draw their shade evenly from [1 − v, 1]


def lesion_shades(diameters_mm: np.ndarray, variation: float, seed: int) -> np.ndarray:
    """Per-lesion factor of the colour change: neighbouring age spots differ in darkness.

    The thesis colours every lesion by one mapping (§5.3) and varies the shade only *inside* a
    lesion, through G_f (§4.4, Fig. 4.2); its M_n is normalised by the largest M of the
    output, so lesions whose melanosome concentration saturates (every grown lentigo reaches
    E·L_f/P_md) all come out equally dark. Solar lentigines on one person range from faint tan
    to medium brown, the small (young) ones usually paler. Each lesion therefore gets
    ``f = 1 − v·u``, with ``u = U(0, 1)^a`` drawn from a generator seeded by ``seed`` (one
    draw per lesion, in lesion-id order) and ``a = clip(d / 8 mm, 1/4, 1)``: lesions of 8 mm
    and more draw f uniformly from [1 − v, 1]; smaller ones are pushed towards 1 − v (mean
    of u: 1/(1 + a), so 0.73 at 3 mm against 0.5 at 8 mm).

    Parameters
    ----------
    diameters_mm : (n,) float
        Equal-area diameter of each visible lesion in mm (≥ 0).
    variation : float in [0, 1]
        v; 0 gives factors of exactly 1.
    seed : int
        Random seed (``LesionSettings.seed``).

    Returns
    -------
    (n,) float32 factors in [1 − v, 1].
    """
    d = np.asarray(diameters_mm, dtype=np.float64)
    v = float(variation)
    if v == 0.0 or d.size == 0:
        return np.ones(d.shape, np.float32)
    u = np.random.default_rng([int(seed), 0x5ADE]).random(d.size)
    u = u ** np.clip(d / SHADE_FULL_MM, 0.25, 1.0)
    return (1.0 - v * u).astype(np.float32)


def fade_excluded(base_px: np.ndarray, new_px: np.ndarray, mval: np.ndarray,
                  exclusion: np.ndarray, M_d: float) -> tuple[np.ndarray, np.ndarray]:
    """Fade a lesion's colour change and its M deviation to nothing over excluded skin.

    Solar lentigines do not grow on the vermilion of the lips nor on nail plates
    (:func:`core.surface.placement.lips_and_nails`); seeds are kept off them, but a spot of up
    to 20 mm seeded next to them would still spread onto them. With ``e`` the exclusion at a
    texel, colour and density are faded by the same factor ``1 − e``::

        rgb = base + (1 − e)·(new − base),    M = M_d + (1 − e)·(M − M_d)

    so the density output stays the one the colour came from. Texels with ``e = 0`` are
    returned bit for bit unchanged; with ``e = 1`` exactly ``base`` and ``M_d``. Not in the
    thesis (its lesions are placed by hand, §4.3).

    Parameters
    ----------
    base_px, new_px : (K, 3) float32 colour of each texel before / after the lesion, in the
        image's encoding.
    mval : (K,) float32 M of each texel (thesis §4.3).
    exclusion : (K,) float in [0, 1]
        ``e`` (:func:`core.surface.resample.texel_exclusion`).
    M_d : float
        Healthy M.

    Returns
    -------
    (new_px, mval) : new float32 arrays; the inputs are not modified.
    """
    e = np.asarray(exclusion, dtype=np.float32)
    if e.shape != np.shape(mval) or not np.all((e >= 0) & (e <= 1)):
        raise ValueError(f"exclusion must have the shape of mval {np.shape(mval)} with values in [0, 1]")
    new_px = np.array(new_px, dtype=np.float32, copy=True)
    mval = np.array(mval, dtype=np.float32, copy=True)
    part = np.flatnonzero(e > 0)              # only these change: elsewhere bit for bit the same
    if part.size:
        keep = (np.float32(1.0) - e[part])
        base = np.asarray(base_px, np.float32)[part]
        new_px[part] = base + keep[:, None] * (new_px[part] - base)
        mval[part] = np.float32(M_d) + keep * (mval[part] - np.float32(M_d))
    return new_px, mval


@dataclass
class MergedTexels:
    """One target's lesion texels after merging the clusters (:func:`core.surface.resample.
    merge_clusters`): sorted unique flat indices, M, lesion id and exclusion (or None)."""

    flat: np.ndarray
    mval: np.ndarray
    ids: np.ndarray
    exclusion: np.ndarray | None = None


@dataclass
class CompositedTexels:
    """The coloured texels of one target: everything the output maps are computed from.

    Attributes
    ----------
    base : (H, W, C) base colour of the target, float or uint8 codes (never modified).
    rows, cols : (K,) texels that show a lesion (fully excluded texels dropped).
    base_px, new_px : (K, 3) float32 colour before / after, in the target's encoding.
    mval : (K,) float32 M; ids : (K,) int32 lesion ids (1..n).
    M_d : healthy M.
    encoding : "srgb" or "linear", the encoding of ``base`` (the chromophore maps need it).
    """

    base: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    base_px: np.ndarray
    new_px: np.ndarray
    mval: np.ndarray
    ids: np.ndarray
    M_d: float
    encoding: str = "srgb"

    @property
    def shape(self) -> tuple[int, int]:
        return self.base.shape[:2]


def common_M_max(texel_sets, M_d: float) -> float | None:
    """The M_max of thesis §5.3 for all lesions of all targets: the largest M above M_d
    (None without a hyperpigmented texel). One value, so a lesion spanning two texture
    targets gets the same colour on both sides."""
    vals = [float(t.mval.max()) for t in texel_sets if t.mval.size and (t.mval > M_d).any()]
    return max(vals) if vals else None


def colour_texels(base: np.ndarray, merged: MergedTexels, sizes: np.ndarray, colour,
                  encoding: str, settings: LesionSettings, M_d: float,
                  M_max: float | None) -> CompositedTexels:
    """Colour one target's lesion texels (thesis §5.3); the base image is not modified.

    Parameters
    ----------
    base : (H, W, C) base colour, floats in [0, 1] or uint8 8-bit codes (C = 3 or 4;
        :class:`core.surface.pipeline.TextureTarget`).
    merged : MergedTexels of the target.
    sizes : (n,) equal-area diameter in mm of each visible lesion, in id order.
    colour : ColourMapping of the simulator (Table 5.1).
    encoding : {"srgb", "linear"}
    settings : LesionSettings — ``colour_model`` (resolved by the pipeline; "preset" left
        unresolved is "cielab"), ``strength``, ``darkness_variation`` and ``seed`` are used.
    M_d : float, healthy M.
    M_max : the normaliser shared by all targets (:func:`common_M_max`).

    Over excluded texels (``merged.exclusion``) the lesion fades (:func:`fade_excluded`);
    fully excluded texels keep base colour, M_d and id 0. M_max is taken before the fade,
    so colours away from the excluded skin do not move.
    """
    from ..render.colour_models import apply_colour_model

    st = settings
    W = base.shape[1]
    flat, mval, ids = merged.flat, merged.mval, merged.ids
    rows, cols = flat // W, flat % W
    base_px = codes_to_float(base[rows, cols, :3])     # uint8 codes: floats only here
    if not flat.size:
        empty = np.zeros((0, 3), np.float32)
        return CompositedTexels(base, rows, cols, empty, empty, mval, ids.astype(np.int32), M_d,
                                encoding)
    new_px = apply_colour_model(base_px[:, None, :], mval[:, None], colour, encoding,
                                M_max=M_max, method=st.with_colour_model(None).colour_model
                                )[:, 0, :]
    # one shade factor per visible lesion (index = lesion id; 0 = none)
    shade = np.concatenate([[1.0], lesion_shades(sizes, st.darkness_variation, st.seed)])
    gain = np.float32(st.strength) * shade.astype(np.float32)[ids]
    if np.any(gain != 1.0):
        new_px = base_px + gain[:, None] * (new_px - base_px)
        new_px = np.clip(new_px, 0.0, 1.0 if encoding == "srgb" else None)
    new_px = new_px.astype(np.float32)
    if merged.exclusion is not None:
        new_px, mval = fade_excluded(base_px, new_px, mval, merged.exclusion, M_d)
        show = np.asarray(merged.exclusion) < 1.0      # fully excluded: no lesion there at all
        rows, cols, ids = rows[show], cols[show], ids[show]
        base_px, new_px, mval = base_px[show], new_px[show], mval[show]
    return CompositedTexels(base, rows, cols, base_px, new_px, mval, ids.astype(np.int32), M_d,
                            encoding)


def pad_maps(geo: SurfaceGeometry, maps: dict, flat: np.ndarray, margin: int) -> None:
    """Pad island borders near the changed texels, in place, for every output map.

    One small window per group of texels that are close in the atlas (a lesion across a
    seam forms two groups far apart). In each window every map but ``"footprint"`` is padded
    (:func:`core.surface.padding.pad_islands`) from the texels the lesions changed
    (``maps["footprint"]``), then the footprint grows by the texels whose colour (``"rgb"``)
    the padding changed.
    """
    from scipy import ndimage

    H, W = geo.size
    footprint, rgb = maps["footprint"], maps["rgb"]
    rows_all, cols_all = flat // W, flat % W
    tile = max(16, 2 * margin)
    tr, tc = rows_all // tile, cols_all // tile
    occ = np.zeros((H // tile + 1, W // tile + 1), bool)
    occ[tr, tc] = True
    lab, n_groups = ndimage.label(occ, structure=np.ones((3, 3), bool))
    group = lab[tr, tc]
    order = np.argsort(group, kind="stable")
    bounds = np.searchsorted(group[order], np.arange(1, n_groups + 2))
    for g in range(n_groups):          # loop over texel groups (≈ lesions × islands)
        idx = order[bounds[g]:bounds[g + 1]]
        r, c = rows_all[idx], cols_all[idx]
        r0, r1 = max(0, int(r.min()) - margin - 1), min(H, int(r.max()) + margin + 2)
        c0, c1 = max(0, int(c.min()) - margin - 1), min(W, int(c.max()) + margin + 2)
        where = footprint[r0:r1, c0:c1]
        if not where.any():
            continue
        s = geo.rasterize(geo.triangles_in_window((r0, r1, c0, c1)), window=(r0, r1, c0, c1),
                          unique=False, attributes=False)
        cov = np.zeros((r1 - r0, c1 - c0), bool)
        cov[s.rows - r0, s.cols - c0] = True
        before = rgb[r0:r1, c0:c1].copy()
        # spread only what a lesion changed: empty texels nearest to healthy skin keep the
        # base image's own margin (so the mask means "changed by a lesion")
        for name, m in maps.items():   # one loop over the output maps
            if name != "footprint":
                m[r0:r1, c0:c1] = pad_islands(m[r0:r1, c0:c1], cov, margin, where=where,
                                              from_where=True)
        footprint[r0:r1, c0:c1] |= np.any(rgb[r0:r1, c0:c1] != before, axis=2)
