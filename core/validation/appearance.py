"""How a rendered lesion looks against its skin: edge sharpness, variegation, shades, darkness.

Measures on CIELAB lightness images (the lesion's L* and the same skin without the lesion), so
they apply alike to a simulation rendered on flat skin and to a texture of the add-on. Used by
``benchmarks/realism.py`` and the tests; docs/validation.md, "Appearance", gives the targets
and their sources:

* :func:`edge_ramp` — the 10–90 % distance of the lightness change across the border
  (clinically "sharply demarcated"),
* :func:`interior_sigma` / :func:`ring_sigma` — variegation inside against the texture of the
  skin around it,
* :func:`shade_count` — distinguishable shades inside (melanoma: "≥ 3 colours", ABCD rule),
* :func:`centre_delta` — the lightness change at the lesion's darkest core.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage as ndi

from .metrics import largest_region

__all__ = ["edge_ramp", "interior_sigma", "ring_sigma", "shade_count", "centre_delta",
           "render_on_skin", "LIGHT_SKIN_LAB"]

LIGHT_SKIN_LAB = (65.0, 7.1, 13.3)   # European protected skin (Del Bino 2006; science notes)

SHADE_STEP = 3.0   # ΔL* between distinguishable shades (≈ ΔE00 2.5 on light skin, 2–3 × JND)


def _delta(change: np.ndarray) -> np.ndarray:
    d = np.abs(np.asarray(change, dtype=np.float64))
    if d.ndim != 2 or d.size == 0:
        raise ValueError(f"change: expected a non-empty 2-D array, got shape {d.shape}")
    return d


def edge_ramp(change: np.ndarray, mask: np.ndarray | None = None, upsample: int = 4) -> float:
    """10–90 % width of the border in pixels: plateau / median slope at the half-way contour.

    ``change`` is the lesion's lightness change |ΔL*| (or any colour distance) per pixel. The
    plateau p is the median change over the lesion's inner half (``mask`` eroded to half its
    equivalent radius; ``mask`` defaults to change > 0.5·p₀ with p₀ the 95th percentile of the
    change), so a variegated interior does not count as border; the slope is |∇ change| on
    the border of the region where the change exceeds 0.5·p. For a blurred step (an
    error-function edge, what diffusion and resampling make) p / slope is its 10–90 % width
    (2.56 σ; p / peak slope is 2.51 σ); a linear ramp of width w reads w (its 10–90 % distance
    is 0.8 w).

    The slope is taken on the image reconstructed bilinearly at ``upsample``× (gradient over
    1/``upsample`` pixel), not by central differences on the pixels: central differences
    spread any edge over 2 pixels, so they read ≥ 2 pixels for every edge sharper than that
    and 0.5 pixel too wide at σ = 1 pixel (3.07 for 2.56). On the bilinear reconstruction a
    step between two pixels is a 1-pixel linear ramp and reads 1 pixel (the floor: a pixel
    image cannot show a sharper edge); σ = 0.5, 1, 2 pixels read within 10 % of 2.56 σ
    (tests/core/validation/test_appearance.py).

    Raises ``ValueError`` for an empty change or a lesion without interior.
    """
    d = _delta(change)
    if mask is None:
        p0 = float(np.percentile(d[d > 0], 95)) if np.any(d > 0) else 0.0
        if p0 <= 0:
            raise ValueError("change: no lesion (the change is zero everywhere)")
        mask = largest_region(d > 0.5 * p0)
    mask = np.asarray(mask, bool)
    r_eq = np.sqrt(mask.sum() / np.pi)
    core = ndi.binary_erosion(mask, iterations=max(1, int(r_eq / 2)))
    if not core.any():
        raise ValueError("mask: the lesion has no interior to take its plateau from")
    p = float(np.median(d[core]))
    near = ndi.binary_dilation(mask, iterations=max(3, int(r_eq)))   # this lesion only
    u = max(1, int(upsample))
    # bilinear reconstruction at u×: sample (i + 0.5)/u − 0.5 in pixel coordinates
    ax = [(np.arange(n * u) + 0.5) / u - 0.5 for n in d.shape]
    yy, xx = np.meshgrid(*ax, indexing="ij")
    du = ndi.map_coordinates(d, [yy, xx], order=1, mode="nearest")
    near_u = np.repeat(np.repeat(near, u, axis=0), u, axis=1)
    mid = largest_region((du > 0.5 * p) & near_u)
    edge = mid & ~ndi.binary_erosion(mid)
    gy, gx = np.gradient(du)
    slope = float(np.median(np.hypot(gy, gx)[edge])) * u
    if slope <= 0:
        raise ValueError("change: flat at the border; no edge to measure")
    return p / slope


def interior_sigma(L: np.ndarray, mask: np.ndarray, erode: int = 2) -> float:
    """Standard deviation of L* inside the lesion, ``erode`` pixels away from its border."""
    inner = ndi.binary_erosion(np.asarray(mask, bool), iterations=erode)
    if inner.sum() < 4:
        raise ValueError("mask: fewer than 4 interior pixels after erosion")
    return float(np.std(np.asarray(L, np.float64)[inner]))


def ring_sigma(L: np.ndarray, mask: np.ndarray, gap: int = 2, width: int = 6,
               valid: np.ndarray | None = None) -> float:
    """Standard deviation of L* in a ring ``gap``..``gap + width`` pixels outside the lesion."""
    m = np.asarray(mask, bool)
    ring = ndi.binary_dilation(m, iterations=gap + width) & ~ndi.binary_dilation(m, iterations=gap)
    if valid is not None:
        ring &= np.asarray(valid, bool)
    if ring.sum() < 4:
        raise ValueError("mask: no skin around the lesion to compare with")
    return float(np.std(np.asarray(L, np.float64)[ring]))


def shade_count(L: np.ndarray, mask: np.ndarray, step: float = SHADE_STEP,
                min_share: float = 0.05, erode: int = 1) -> int:
    """Distinguishable shades inside: L* bins of ``step`` holding ≥ ``min_share`` of the interior.

    Bins are anchored at the interior's lightest pixel; a lesion of one even colour scores 1.
    """
    inner = ndi.binary_erosion(np.asarray(mask, bool), iterations=erode)
    if inner.sum() < 4:
        raise ValueError("mask: fewer than 4 interior pixels after erosion")
    v = np.asarray(L, np.float64)[inner]
    bins = np.floor((v.max() - v) / step).astype(int)
    share = np.bincount(bins) / v.size
    return int(np.count_nonzero(share >= min_share))


def centre_delta(change: np.ndarray, mask: np.ndarray, core_share: float = 0.1) -> float:
    """Mean signed change over the ``core_share`` of lesion pixels that changed most."""
    c = np.asarray(change, np.float64)[np.asarray(mask, bool)]
    if c.size == 0:
        raise ValueError("mask: no lesion pixel")
    k = max(1, int(round(core_share * c.size)))
    order = np.argsort(-np.abs(c))
    return float(c[order[:k]].mean())


def render_on_skin(M: np.ndarray, colour, M_max: float | None = None,
                   skin_lab: tuple[float, float, float] = LIGHT_SKIN_LAB) -> np.ndarray:
    """CIELAB of flat skin ``skin_lab`` recoloured by an M field (thesis §5.3, the renderer's
    defaults); ``M_max`` is the normaliser (one for many lesions, as the surface pipeline)."""
    from ..render.colour_models.cielab import composite_lab, normalised_density

    M = np.asarray(M)
    mn, hyper = normalised_density(M, colour, M_max)
    return composite_lab(np.broadcast_to(np.asarray(skin_lab, np.float64), M.shape + (3,)), mn,
                         hyper, colour)
