"""Biophysical colour model: a lesion as a change of epidermal melanin (beyond the thesis).

The thesis' M is a melanosome concentration (§4.3); here it scales the
epidermal melanin of a two-layer skin model (:mod:`.skin_optics`: published
melanin and hemoglobin spectra, Kubelka–Munk layers, CIE 1931 2° under D65),
so a lesion keeps its physical meaning on every skin tone.

Per texel (Jimenez et al. 2010 do the same for facial colour):

1. **Inversion.** The skin colour is looked up in a table of the model over
   (melanin f_mel ∈ [0, 0.5], blood f_blood ∈ [0.005, 0.10]): the nearest
   model colour in CIELAB (ΔE*ab) gives the texel's melanin and hemoglobin.
   The table (160 × 64 nodes) and its inverse (a 40³ grid over √(linear
   sRGB): a k-d tree on a coarse table, three Gauss–Newton steps on the
   interpolated one; trilinear interpolation per texel) are built once,
   lazily, and cached in memory.
2. **Residual.** Whatever the two chromophores do not explain (texture,
   lighting, carotene, the camera) is kept as the CIELAB difference between
   the texel and the model's colour at its (f_mel, f_blood).
3. **Lesion.** Melanin becomes f′ (below) and the texel is re-rendered with
   its residual: ``Lab′ = Lab + F(f′, f_blood) − F(f_mel, f_blood)``, F the
   model's CIELAB (the science notes: adding the difference of two model
   colours to a photo's Lab keeps its texture and lighting). Blood is kept.
   Texels with M between hypo.M_d and hyper.M_d (healthy) are copied bit
   for bit, as in :mod:`.cielab`.

The melanin ratio ρ from M (thesis §5.3's M_n, :func:`.cielab.normalised_density`):

* **hyper** (M > M_d): ``ρ = 1 + (ρ_max − 1)·M_n^{l_e}`` and the melanin
  ``f′ = ρ·f / (1 + (ρ − 1)·f/f_max)`` (:func:`lesion_melanin`): ≈ ρ·f on
  light skin, saturating at f_max = :data:`MELANIN_MAX` on dark skin.
  ρ_max is the melanin ratio that shifts the reference light skin (L*a*b*
  65, 7.1, 13.3; Del Bino et al. 2006, the L*_ref of :mod:`.cielab`) by the
  preset's ``hyper.m_l`` in L*, so on light skin a preset keeps the
  lightness change it was tuned for (lentigo m_l = −15 → ρ_max = 3.17, an
  effective 2.6× melanin: the 2–3× of the science notes' lentigo estimate)
  while a*, b* and every other skin tone follow from the optics (``m_a``
  and ``a_e`` are not used). The same melanin ratio on every skin: dark skin
  darkens as much in melanin, less in L*.
* **hypo** (M < M_d): ``f′ = ρ·f``, ``ρ = 1 − M_n^{l_e}`` with ``M_n = (M_d − M)/M_d``:
  melanocytes lost, melanin lost; M = 0 leaves the melanin-free skin of the
  same blood (the hypo ``m_l``/``m_a`` are not used: the physical end point
  is set by the skin itself, so white spots are as visible on dark skin as
  its melanin makes them).

The result is clipped to [0, 1] (sRGB-encoded) or ≥ 0 (linear). The volume
fractions of the inversion (and of the lesion) are returned by
:func:`melanin_hemoglobin_maps`.

References
----------
Jimenez J. et al., "A practical appearance model for dynamic facial color",
ACM TOG 29(6) (2010) — chromophore maps from albedo through a look-up table.
Donner C. et al., ACM TOG 27(5) (2008) — layered, heterogeneous skin.
Del Bino S. et al., Br J Dermatol 155:1153 (2006) — L*a*b* of skin colour groups.
"""
from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np

from ...io.codes import codes_to_float
from ..colour_params import ColourMapping
from .cielab import (REFERENCE_L, check_density_inputs, check_encoding, lab_to_rgb,
                     normalised_density, rgb_to_lab)
from .skin_optics import SkinLayers, reflectance_to_linear_srgb, skin_reflectance

__all__ = ["REFERENCE_LAB", "MELANIN_MAX", "BLOOD_RANGE", "SkinTable", "skin_table",
           "write_skin_table", "invert", "invert_image", "lesion_melanin_of", "model_linear_rgb", "lesion_melanin",
           "melanin_ratio_max", "melanin_ratio", "apply_density", "melanin_hemoglobin_maps"]

#: light European protected skin (Del Bino 2006; science notes): L*_ref of .cielab
REFERENCE_LAB = (REFERENCE_L, 7.1, 13.3)
#: largest epidermal melanin volume fraction: the table's range and the level lesion
#: melanin saturates at, just above the most pigmented healthy epidermis (43 %,
#: Jacques 1998: 1.3–6.3 % light, 11–16 % moderately, 18–43 % darkly pigmented adults)
MELANIN_MAX = 0.5
#: dermal blood volume fractions the inversion may choose (dermal blood is a few per
#: cent; the bounds keep odd texels, yellow or grey, from being explained by no blood)
BLOOD_RANGE = (0.005, 0.10)
_N_MEL, _N_BLOOD, _N_CUBE, _COARSE = 160, 64, 40, 4
_CHUNK = 1 << 20  # colours per chunk of the whole-image inversion
#: below this many texels :func:`invert_image` inverts exactly (its 80 MB tables would not pay)
_QUANTISE_FROM = 1 << 20

#: cielab.apply_density's options; accepted so either model can be called alike, not used
_CIELAB_OPTIONS = frozenset({"scaling", "reference_L", "b_coupling"})


def _to_linear(rgb: np.ndarray, encoding: str) -> np.ndarray:
    """Linear sRGB of ``rgb`` (IEC 61966-2-1 decoding by colour-science for ``"srgb"``)."""
    if encoding == "linear":
        return rgb
    import colour

    return colour.models.eotf_sRGB(rgb)


def _melanin_of(t: np.ndarray) -> np.ndarray:
    return MELANIN_MAX * np.asarray(t) ** 2


def _t_melanin(melanin: np.ndarray) -> np.ndarray:
    return np.sqrt(np.clip(melanin, 0.0, MELANIN_MAX) / MELANIN_MAX)


_SB = (math.sqrt(BLOOD_RANGE[0]), math.sqrt(BLOOD_RANGE[1]))


def _blood_of(t: np.ndarray) -> np.ndarray:
    return (_SB[0] + (_SB[1] - _SB[0]) * np.asarray(t)) ** 2


def _t_blood(blood: np.ndarray) -> np.ndarray:
    return np.clip((np.sqrt(np.maximum(blood, 0.0)) - _SB[0]) / (_SB[1] - _SB[0]), 0.0, 1.0)


@dataclass(frozen=True)
class SkinTable:
    """The model over a (melanin, blood) grid and its inverse (module docstring).

    Attributes
    ----------
    layers : SkinLayers
    rgb : ndarray (n_mel, n_blood, 3)
        Linear sRGB of the model at table coordinates (t_m, t_b) uniform in
        [0, 1]: ``f_mel = MELANIN_MAX·t_m²``, ``√f_blood`` uniform over
        :data:`BLOOD_RANGE` (square-root spacing: finer at low fractions).
    lab : ndarray (n_mel, n_blood, 3)
        The same colours in CIELAB (D65), interpolated when re-rendering.
    inverse : ndarray (n³, 2)
        (t_m, t_b) of the nearest model colour (ΔE*ab) for every node of a
        grid over √(linear sRGB) ∈ [0, 1]³, n = 40.
    """

    layers: SkinLayers
    rgb: np.ndarray
    lab: np.ndarray
    inverse: np.ndarray

    @property
    def n_cube(self) -> int:
        return round(self.inverse.shape[0] ** (1 / 3))


def _nearest_coordinates(rgb_table: np.ndarray, target_lab: np.ndarray) -> np.ndarray:
    """(t_m, t_b) minimising ΔE*ab to ``target_lab`` (N, 3) over the bilinear table.

    A k-d tree on every 4th table node gives the start; three damped
    Gauss–Newton steps on the interpolated table refine it (a step is kept
    only where it brings the colour closer).
    """
    from scipy.spatial import cKDTree

    nm, nb = rgb_table.shape[:2]
    im, ib = np.arange(0, nm, _COARSE), np.arange(0, nb, _COARSE)
    coarse = rgb_to_lab(rgb_table[np.ix_(im, ib)].reshape(-1, 3), "linear")
    _, idx = cKDTree(coarse).query(target_lab)
    t = np.stack([im[idx // len(ib)] / (nm - 1), ib[idx % len(ib)] / (nb - 1)], axis=-1)

    def lab_at(tt):
        return rgb_to_lab(_bilinear(rgb_table, tt[:, 0], tt[:, 1]), "linear")

    h = 1e-3
    cur = lab_at(t)
    err = ((cur - target_lab) ** 2).sum(-1)
    for _ in range(3):
        jm = (lab_at(t + [h, 0.0]) - cur) / h
        jb = (lab_at(t + [0.0, h]) - cur) / h
        J = np.stack([jm, jb], axis=-1)  # (N, 3, 2)
        r = target_lab - cur
        JtJ = np.einsum("nki,nkj->nij", J, J) + 1e-6 * np.eye(2)
        step = np.linalg.solve(JtJ, np.einsum("nki,nk->ni", J, r)[..., None])[..., 0]
        step = np.clip(step, -0.1, 0.1)
        cand = np.clip(t + step, 0.0, 1.0)
        new = lab_at(cand)
        new_err = ((new - target_lab) ** 2).sum(-1)
        better = new_err < err
        t[better], cur[better], err[better] = cand[better], new[better], new_err[better]
    return t


def skin_table(layers: SkinLayers = SkinLayers()) -> SkinTable:
    """The table of :class:`SkinTable`, built once per ``layers`` and cached in memory.

    For the default layers the inverse grid (the costly part; timings in docs/colour.md) is read from the
    file shipped with the package, :data:`TABLE_FILE` (:func:`write_skin_table`), when its
    model colours are the ones this code computes; otherwise it is built."""
    return _skin_table(layers.validate())


#: the inverse grid of the default layers, precomputed (:func:`write_skin_table`)
TABLE_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "skin_table.npz")


def _model_table(layers: SkinLayers) -> np.ndarray:
    tm, tb = np.meshgrid(np.linspace(0.0, 1.0, _N_MEL), np.linspace(0.0, 1.0, _N_BLOOD),
                         indexing="ij")
    return reflectance_to_linear_srgb(skin_reflectance(_melanin_of(tm), _blood_of(tb), layers))


def _build_inverse(rgb: np.ndarray) -> np.ndarray:
    q = np.linspace(0.0, 1.0, _N_CUBE)
    grid = np.stack(np.meshgrid(q, q, q, indexing="ij"), axis=-1).reshape(-1, 3) ** 2
    return _nearest_coordinates(rgb, rgb_to_lab(grid, "linear"))


def _shipped_inverse(layers: SkinLayers, rgb: np.ndarray) -> np.ndarray | None:
    """The inverse of :data:`TABLE_FILE` if it was made for these layers' model colours
    (same grid sizes, model colours equal to 10⁻¹² after any change of the optics), else None."""
    if layers != SkinLayers() or not os.path.isfile(TABLE_FILE):
        return None
    with np.load(TABLE_FILE) as f:
        sizes = tuple(int(v) for v in f["sizes"])
        if (sizes != (_N_MEL, _N_BLOOD, _N_CUBE, _COARSE) or f["rgb"].shape != rgb.shape
                or not np.allclose(f["rgb"], rgb, rtol=0.0, atol=1e-12)):
            return None
        return np.array(f["inverse"], np.float64)


def write_skin_table(path: str | os.PathLike = TABLE_FILE) -> None:
    """Build the default layers' table afresh and save its inverse grid (with the model
    colours it inverts and the grid sizes) to ``path``: run after changing the optics or
    the inversion (a test compares the shipped file with a fresh build)."""
    rgb = _model_table(SkinLayers())
    np.savez_compressed(path, rgb=rgb, inverse=_build_inverse(rgb),
                        sizes=np.array([_N_MEL, _N_BLOOD, _N_CUBE, _COARSE]))


@functools.lru_cache(maxsize=4)
def _skin_table(layers: SkinLayers) -> SkinTable:
    rgb = _model_table(layers)
    inverse = _shipped_inverse(layers, rgb)
    if inverse is None:
        inverse = _build_inverse(rgb)
    lab = rgb_to_lab(rgb, "linear")
    for a in (rgb, lab, inverse):
        a.setflags(write=False)
    return SkinTable(layers, rgb, lab, inverse)


def _interp(grid: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """Multilinear interpolation of ``grid`` at fractional node coordinates (d, N), clamped
    to the grid (``scipy.ndimage.map_coordinates``, order 1)."""
    from scipy.ndimage import map_coordinates

    return map_coordinates(grid, coords, order=1, mode="nearest", prefilter=False)


def _invert_t(table: SkinTable, lin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t_m, t_b) of linear sRGB colours (N, 3): trilinear in the inverse grid."""
    n = table.n_cube
    coords = (np.sqrt(np.clip(lin, 0.0, 1.0)) * (n - 1)).T
    inv = table.inverse.reshape(n, n, n, 2)
    return _interp(inv[..., 0], coords), _interp(inv[..., 1], coords)


def _bilinear(table: np.ndarray, tm: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """Table values (linear sRGB or CIELAB) at coordinates (t_m, t_b) ∈ [0, 1]: bilinear."""
    nm, nb = table.shape[:2]
    coords = np.stack([np.clip(tm, 0.0, 1.0) * (nm - 1), np.clip(tb, 0.0, 1.0) * (nb - 1)])
    return np.stack([_interp(table[..., k], coords) for k in range(table.shape[-1])], axis=-1)


def invert(rgb: np.ndarray, encoding: str = "srgb", layers: SkinLayers = SkinLayers()
           ) -> tuple[np.ndarray, np.ndarray]:
    """Melanin and blood volume fractions that explain skin colours (nearest model colour in CIELAB).

    Parameters
    ----------
    rgb : array (..., 3)
        Skin colour in [0, 1], sRGB-encoded or linear.
    encoding : {"srgb", "linear"}

    Returns
    -------
    melanin, blood : float32 ndarrays (...)
        Epidermal melanin volume fraction f_mel in [0, :data:`MELANIN_MAX`]
        and dermal blood volume fraction f_blood in :data:`BLOOD_RANGE`
        (dimensionless). Computed in chunks of 2²⁰ colours, so a whole 4096²
        texture needs no more than a few tens of MB of temporaries.
    """
    check_encoding(encoding)
    rgb = np.asarray(rgb)
    table = skin_table(layers)
    flat = rgb.reshape(-1, 3)
    melanin = np.empty(flat.shape[0], np.float32)
    blood = np.empty(flat.shape[0], np.float32)
    for k in range(0, flat.shape[0], _CHUNK):
        lin = _to_linear(flat[k:k + _CHUNK].astype(np.float64), encoding)
        tm, tb = _invert_t(table, lin)
        melanin[k:k + _CHUNK] = _melanin_of(tm)
        blood[k:k + _CHUNK] = _blood_of(tb)
    return melanin.reshape(rgb.shape[:-1]), blood.reshape(rgb.shape[:-1])


def _codes_8bit(flat: np.ndarray, encoding: str) -> np.ndarray:
    """(N,) uint32 code ``r·2¹⁶ + g·2⁸ + b`` of the nearest 8-bit colour of each texel:
    sRGB-encoded values as they are, linear ones through their square root (a gamma of 2,
    close to sRGB's, so dark colours keep a fine step)."""
    codes = np.empty(flat.shape[0], np.uint32)
    for k in range(0, flat.shape[0], 4 * _CHUNK):
        c = codes_to_float(flat[k:k + 4 * _CHUNK])     # a copy: the input is untouched
        if encoding == "linear":
            np.sqrt(np.maximum(c, 0.0, out=c), out=c)
        np.clip(c, 0.0, 1.0, out=c)
        c *= 255.0
        c += 0.5
        q = c.astype(np.uint32)
        codes[k:k + 4 * _CHUNK] = (q[:, 0] << 16) | (q[:, 1] << 8) | q[:, 2]
    return codes


def invert_image(rgb: np.ndarray, encoding: str = "srgb", layers: SkinLayers = SkinLayers()
                 ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`invert` of a whole texture, once per distinct 8-bit colour.

    Each texel is rounded to the nearest 8-bit colour (sRGB-encoded values; linear ones
    through √, :func:`_codes_8bit`), each distinct colour is inverted exactly
    (:func:`invert`) and the result is gathered back through a 2²⁴-entry table. An 8-bit
    texture (PNG, JPEG: values k/255) is therefore inverted exactly, at the cost of its
    distinct colours, not of its texels; a float texture gets the inversion of a colour
    at most half an 8-bit step away (docs/colour.md: the measured error). Inputs of fewer
    than 2²⁰ texels are inverted exactly.

    Parameters and returns as :func:`invert`. Memory: 80 MB of tables plus 4 bytes a texel.
    """
    check_encoding(encoding)
    rgb = np.asarray(rgb)
    flat = rgb.reshape(-1, 3)
    if flat.shape[0] < _QUANTISE_FROM:
        return invert(codes_to_float(rgb) if rgb.dtype == np.uint8 else rgb, encoding, layers)
    codes = _codes_8bit(flat, encoding)
    present = np.zeros(1 << 24, bool)
    present[codes] = True
    used = np.flatnonzero(present).astype(np.uint32)
    del present
    # float32 k/255: the very values an 8-bit texture holds once loaded as float32
    colours = (np.stack([(used >> 16) & 255, (used >> 8) & 255, used & 255], -1)
               .astype(np.float32) / np.float32(255.0))
    if encoding == "linear":
        colours **= 2
    mel_u, blood_u = invert(colours, encoding, layers)
    index = np.zeros(1 << 24, np.int32)
    index[used] = np.arange(used.size, dtype=np.int32)
    melanin = np.empty(flat.shape[0], np.float32)
    blood = np.empty(flat.shape[0], np.float32)
    for k in range(0, flat.shape[0], 4 * _CHUNK):
        i = index[codes[k:k + 4 * _CHUNK]]
        melanin[k:k + 4 * _CHUNK] = mel_u[i]
        blood[k:k + 4 * _CHUNK] = blood_u[i]
    return melanin.reshape(rgb.shape[:-1]), blood.reshape(rgb.shape[:-1])


def lesion_melanin_of(rgb_new: np.ndarray, rgb_skin: np.ndarray, encoding: str = "srgb",
                      layers: SkinLayers = SkinLayers()) -> tuple[np.ndarray, np.ndarray]:
    """Melanin and blood of lesion texels, read from their colour before and after.

    The skin colour is inverted (:func:`invert`: f_mel, f_blood, residual, module
    docstring); the lesion is taken to change melanin only (the thesis' lesions are
    melanocytic), so its melanin is the f′ whose model lightness at the skin's blood, plus
    the skin's residual, is the new colour's: ``L*(F(f′, f_blood)) + (L*_skin −
    L*(F(f_mel, f_blood))) = L*_new``. L* falls monotonically with melanin at any blood,
    so f′ is found by bisection (40 halvings of the table's melanin axis, bilinear in the
    table). For a texel recoloured by :func:`apply_density` this gives back its
    :func:`lesion_melanin` (the re-rendered L* is the skin's plus the model's change); for
    another model (or a lesion scaled by a strength) it is the melanin that explains the
    lesion's lightness. Beyond the table (f′ > :data:`MELANIN_MAX`, or lighter than no
    melanin) f′ is clamped to its range.

    Parameters
    ----------
    rgb_new, rgb_skin : array (N, 3)
        Colour of the texels with and without the lesion, ``encoding``.

    Returns
    -------
    melanin, blood : float32 (N,), volume fractions (blood: the skin's).
    """
    check_encoding(encoding)
    table = skin_table(layers)
    new = _to_linear(np.asarray(rgb_new, np.float64).reshape(-1, 3), encoding)
    skin = _to_linear(np.asarray(rgb_skin, np.float64).reshape(-1, 3), encoding)
    tm, tb = _invert_t(table, skin)
    L_table = table.lab[..., :1]

    def model_L(t_m):
        return _bilinear(L_table, t_m, tb)[:, 0]

    target = rgb_to_lab(new, "linear")[:, 0] - (rgb_to_lab(skin, "linear")[:, 0] - model_L(tm))
    lo, hi = np.zeros_like(tm), np.ones_like(tm)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lighter = model_L(mid) > target      # still too light: more melanin
        lo, hi = np.where(lighter, mid, lo), np.where(lighter, hi, mid)
    return (_melanin_of(0.5 * (lo + hi)).astype(np.float32), _blood_of(tb).astype(np.float32))


def model_linear_rgb(melanin: np.ndarray, blood: np.ndarray,
                     layers: SkinLayers = SkinLayers()) -> np.ndarray:
    """Linear sRGB of the model at given volume fractions (bilinear in the cached table;
    fractions outside the table's range are clipped to it)."""
    m, b = np.broadcast_arrays(np.asarray(melanin, np.float64), np.asarray(blood, np.float64))
    out = _bilinear(skin_table(layers).rgb, _t_melanin(m).ravel(), _t_blood(b).ravel())
    return out.reshape(m.shape + (3,))


def lesion_melanin(melanin: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Melanin of a lesion texel: ``ρ·f`` for ρ ≤ 1; for ρ > 1 the added melanin saturates
    at :data:`MELANIN_MAX`: ``ρ·f / (1 + (ρ − 1)·f/f_max)`` (≈ ρ·f on light skin, f_max
    when ρ → ∞; a texel at f_max stays there)."""
    f = np.asarray(melanin, np.float64)
    rho = np.asarray(rho, np.float64)
    hyper = rho * f / (1.0 + (rho - 1.0) * f / MELANIN_MAX)
    return np.where(rho > 1.0, hyper, rho * f)


def melanin_ratio_max(m_l: float, layers: SkinLayers = SkinLayers()) -> float:
    """ρ_max: the melanin ratio that changes L* of the reference skin by ``m_l`` (m_l < 0).

    Solved by bisection on the model (reference skin :data:`REFERENCE_LAB`
    inverted, melanin scaled, re-rendered with its residual). ``m_l ≥ 0``
    gives 1 (no added melanin); a darkening beyond what
    :data:`MELANIN_MAX` allows gives 1000 (melanin at saturation).
    """
    m_l = float(m_l)
    if not math.isfinite(m_l):
        raise ValueError(f"hyper.m_l = {m_l!r} must be finite")
    return _melanin_ratio_max(m_l, layers)


@functools.lru_cache(maxsize=64)
def _melanin_ratio_max(m_l: float, layers: SkinLayers) -> float:
    if m_l >= 0.0:
        return 1.0
    lab = np.asarray(REFERENCE_LAB, np.float64)[None, :]
    lin = lab_to_rgb(lab, "linear")
    table = skin_table(layers)

    def lightness(rho: float) -> float:
        return float(_recolour(table, lin, lab, np.array([rho]))[0, 0])

    target = REFERENCE_LAB[0] + m_l
    lo, hi = 1.0, 1e3
    if lightness(hi) >= target:
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lightness(mid) > target else (lo, mid)
    return 0.5 * (lo + hi)


def melanin_ratio(M: np.ndarray, colour: ColourMapping, M_max: float | None = None,
                  rho_max: float | None = None, layers: SkinLayers = SkinLayers()) -> np.ndarray:
    """ρ per texel: the factor on epidermal melanin (module docstring).

    Parameters
    ----------
    M : array
        Melanosome concentration.
    colour : ColourMapping
        Its ``hyper.M_d``/``hypo.M_d``, ``hyper.m_l`` (→ ρ_max) and the
        exponents ``l_e`` are used.
    M_max : float, optional
        Normaliser of hyperpigmentation (:func:`.cielab.normalised_density`).
    rho_max : float, optional
        ρ at M_n = 1 for hyperpigmentation; default :func:`melanin_ratio_max`
        of ``colour.hyper.m_l``.

    Returns
    -------
    ndarray float64
        1 where M is healthy, > 1 hyper, in [0, 1) hypo.
    """
    mn, hyper = normalised_density(M, colour, M_max)
    mn = mn.astype(np.float64)
    if rho_max is None:
        rho_max = melanin_ratio_max(colour.hyper.m_l, layers)
    if not (math.isfinite(rho_max) and rho_max >= 1.0):
        raise ValueError(f"rho_max = {rho_max!r} must be a finite number ≥ 1")
    rho = np.where(hyper, 1.0 + (rho_max - 1.0) * mn ** colour.hyper.l_e,
                   1.0 - mn ** colour.hypo.l_e)
    healthy = ~hyper & (np.asarray(M) >= colour.hypo.M_d)
    return np.where(healthy, 1.0, rho)


def _recolour(table: SkinTable, lin: np.ndarray, lab: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """New CIELAB of texels (N, 3) whose melanin is scaled by ρ (N,): invert, change the
    melanin, re-render, add back the residual ``lab − model(f_mel, f_blood)``."""
    tm, tb = _invert_t(table, lin)
    tm_new = _t_melanin(lesion_melanin(_melanin_of(tm), rho))
    return lab + (_bilinear(table.lab, tm_new, tb) - _bilinear(table.lab, tm, tb))


def _check_options(kw: dict) -> None:
    unknown = sorted(set(kw) - _CIELAB_OPTIONS)
    if unknown:
        raise TypeError(f"biophysical colour model: unknown option {unknown[0]!r}; its options "
                        "are rho_max and layers (cielab's scaling, reference_L, b_coupling are "
                        "accepted and have no effect)")


def _lesion_pixels(M: np.ndarray, colour: ColourMapping) -> np.ndarray:
    return (M > colour.hyper.M_d) | (M < colour.hypo.M_d)


def apply_density(rgb: np.ndarray, M: np.ndarray, colour: ColourMapping, encoding: str,
                  M_max: float | None = None, *, rho_max: float | None = None,
                  layers: SkinLayers = SkinLayers(), **kw) -> np.ndarray:
    """Recolour skin by its melanosome concentration through epidermal melanin (module docstring).

    The signature of :func:`.cielab.apply_density`.

    Parameters
    ----------
    rgb : ndarray (H, W, 3)
        Skin colour in [0, 1], sRGB-encoded or linear.
    M : ndarray (H, W)
        Melanosome concentration at the same pixels.
    colour : ColourMapping
        M_d of both directions, ``hyper.m_l`` (→ ρ_max) and the exponents.
    encoding : {"srgb", "linear"}
    M_max : float, optional
        Normaliser of hyperpigmentation; default the largest M of the lesion pixels.
    rho_max : float, optional
        Melanin ratio at M_n = 1 (default from ``hyper.m_l``, :func:`melanin_ratio_max`).
    layers : SkinLayers
        Optical parameters of the skin model.
    **kw
        ``scaling``, ``reference_L``, ``b_coupling`` of :mod:`.cielab` are
        accepted and ignored; any other keyword is a TypeError.

    Returns
    -------
    ndarray (H, W, 3)
        Same dtype as ``rgb``; healthy pixels copied bit for bit.
    """
    _check_options(kw)
    rgb, M = check_density_inputs(rgb, M, encoding)
    out = np.array(rgb, copy=True)
    mask = _lesion_pixels(M, colour)
    if not mask.any():
        return out
    if M_max is None and (M > colour.hyper.M_d).any():
        M_max = float(M[mask].max())
    pix = out[mask].astype(np.float64)
    rho = melanin_ratio(M[mask], colour, M_max, rho_max, layers)
    lin = _to_linear(pix, encoding)
    new = lab_to_rgb(_recolour(skin_table(layers), lin, rgb_to_lab(lin, "linear"), rho), encoding)
    new = np.clip(new, 0.0, 1.0) if encoding == "srgb" else np.maximum(new, 0.0)
    out[mask] = new.astype(rgb.dtype)
    return out


def melanin_hemoglobin_maps(rgb: np.ndarray, M: np.ndarray, colour: ColourMapping, encoding: str,
                            M_max: float | None = None, *, rho_max: float | None = None,
                            layers: SkinLayers = SkinLayers()) -> dict[str, np.ndarray]:
    """Chromophore maps of the skin under a lesion: what :func:`apply_density` renders.

    Parameters are those of :func:`apply_density` (``rgb`` the skin *before*
    the lesion).

    Returns
    -------
    dict
        ``"melanin"`` : float32 (H, W), epidermal melanin volume fraction
        f_mel (melanosome-interior melanin per epidermal volume, 0–0.5; light
        skin ≈ 0.02–0.06, dark ≈ 0.2–0.45; Jacques 1998): the inverted skin's
        value, changed to :func:`lesion_melanin` on lesion texels.
        ``"hemoglobin"`` : float32 (H, W), dermal blood volume fraction
        f_blood (whole blood of 150 g Hb/L per dermal volume, 0.005–0.10;
        typically 0.01–0.05), unchanged by the lesion. Healthy and lesion
        texels alike; the healthy skin is inverted per 8-bit colour
        (:func:`invert_image`), the lesion texels exactly (:func:`invert`).
    """
    rgb, M = check_density_inputs(rgb, M, encoding)
    melanin, blood = invert_image(rgb, encoding, layers)
    mask = _lesion_pixels(M, colour)
    if mask.any():
        if M_max is None and (M > colour.hyper.M_d).any():
            M_max = float(M[mask].max())
        rho = melanin_ratio(M[mask], colour, M_max, rho_max, layers)
        mel_exact, blood[mask] = invert(rgb[mask], encoding, layers)   # lesions: exact
        melanin[mask] = lesion_melanin(mel_exact, rho)
    return {"melanin": melanin, "hemoglobin": blood}
