"""Colour mapping: melanosome concentration → skin colour in CIELAB (thesis §5.3, Table 5.1).

A pixel's L* and a* are shifted by an amount that grows with the normalised
melanosome concentration M_n (b* kept as in the thesis, or coupled to the L*
shift, below). Pixels at the healthy value M_d are
returned bit-identical, and only the other pixels are converted, so the cost
follows the lesion area.

Decisions (documented in docs/renderer.md):

* **Variation reading.** The thesis prints ``r_l = o_l + (m_l − o_l)·M_n^{l_e}``
  but Table 5.1 calls m_l, m_a the *maximum variation*; read literally L*
  leaves [0, 100]. We use ``r_l = o_l + k·m_l·M_n^{l_e}`` and
  ``r_a = o_a + k·m_a·M_n^{a_e}``, then clamp L* to [0, 100] and the RGB
  result to the gamut (``[0, 1]`` for sRGB-encoded values, ``≥ 0`` for linear).
* **Lightness scaling k.** ``"literal"``: k = 1, the thesis' numbers on every
  skin. ``"relative"`` (default): the shift scales with the lightness that is
  available in its direction, relative to light European skin (L*_ref = 65,
  Del Bino 2006 protected skin): darkening with ``k = o_l / L*_ref`` (a lesion
  keeps the same *ratio* of lightness, as melanin absorbs a fraction of the
  light), lightening with ``k = (100 − o_l) / (100 − L*_ref)`` (depigmented
  skin moves towards the melanin-free colour, which is far from dark skin).
  On L*_ref skin both equal Table 5.1; −40 L* on L* = 35 becomes −21.5 instead
  of black, +20 L* becomes +37. k is capped at ``k_max`` (2).
* **b* coupling (beyond the thesis).** The thesis keeps b*; a darker L* at
  constant a*, b* reads as grey-mauve on pinkish light skin, not brown. With
  ``b_coupling="sun"`` (default) b* follows the applied L* shift with the
  ratio measured between sun-exposed and protected skin: Δb*/ΔL* = −0.54 on
  light skin (Δb* +5.9 per ΔL* −11, L* ≥ 65) to +0.31 on dark skin (Δb* −3.4
  per ΔL* −11, L* ≤ 40), linear in L* between, for added melanin; for removed
  melanin (hypo) the light-skin −0.54 on every skin, since depigmented skin is
  less yellow than the skin around it whatever its type; |Δb*| ≤ 8 (the ratios are
  measured at ΔL* ≈ −11; we do not extrapolate them to the −40 of a lesion
  centre, which would give a saturated orange). ``"none"`` is the thesis.
* **M_n.** Above M_d: ``(M − M_d)/(M_max − M_d)`` with M_max the maximum of
  the simulation output by default, or a caller's value (one normaliser for
  many lesions, or the physical plateau :func:`physical_M_max`). Below M_d:
  ``(M_d − M)/M_d``. M_n is clipped to [0, 1].

Conversions sRGB ↔ XYZ ↔ CIELAB are colour-science's with the sRGB colourspace
and CIE 1931 2° D65 (IEC 61966-2-1 transfer function for encoded values), replayed on
precomputed constants so that a click does not import colour-science (same bits).

References
----------
Takiwaki H. et al., Skin Res Technol 8:78 (2002) — L*, a* and melanin.
Del Bino S. et al., Br J Dermatol 155:1153 (2006) — ITA skin colour groups.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np

from ..colour_params import ColourMapping

__all__ = ["D65", "REFERENCE_L", "rgb_to_lab", "lab_to_rgb", "ita_degrees",
           "normalised_density", "lightness_scale", "b_coupling_ratio", "composite_lab",
           "apply_density", "physical_M_max", "recoloured_mask"]

D65 = np.array([0.3127, 0.3290])  # CIE 1931 2° D65 chromaticity
REFERENCE_L = 65.0  # L* of light European protected skin (Del Bino 2006; science notes)

Encoding = Literal["srgb", "linear"]
Scaling = Literal["relative", "literal"]
Coupling = Literal["sun", "none"]

#: Δb*/ΔL* of sun-exposed minus protected skin, anchored on skin lightness L*
#: (light: +5.9 / −11; dark: −3.4 / −11; project science notes)
B_COUPLING_L = (40.0, 65.0)
B_COUPLING_RATIO = (-3.4 / -11.0, 5.9 / -11.0)
B_COUPLING_CAP = 8.0  # largest |Δb*|: the light-skin ratio at ΔL* ≈ −15


def check_encoding(encoding: str) -> None:
    if encoding not in ("srgb", "linear"):
        raise ValueError(f"encoding = {encoding!r}; allowed: 'srgb', 'linear'")


def check_density_inputs(rgb, M, encoding: str) -> tuple[np.ndarray, np.ndarray]:
    """The arguments of a colour model (``apply_density``) as arrays, or a ValueError."""
    check_encoding(encoding)
    rgb = np.asarray(rgb)
    M = np.asarray(M)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must have shape (H, W, 3), got {rgb.shape}")
    if M.shape != rgb.shape[:2]:
        raise ValueError(f"M must have shape {rgb.shape[:2]} (the image's), got {M.shape}")
    if not np.issubdtype(rgb.dtype, np.floating):
        raise ValueError(f"rgb must be floats in [0, 1], got dtype {rgb.dtype}; divide 8-bit "
                         "values by 255 and 16-bit values by 65535")
    return rgb, M


_SRGB = None


def srgb_colourspace():
    """colour-science's sRGB with matrices derived from its primaries and D65, so
    that RGB → XYZ → RGB is exact (the published 4-decimal matrices are not
    inverses of each other to better than 3e-5)."""
    global _SRGB
    if _SRGB is None:
        import colour

        cs = colour.RGB_COLOURSPACES["sRGB"].copy()
        cs.use_derived_transformation_matrices(True)
        _SRGB = cs
    return _SRGB


# colour-science's sRGB ↔ XYZ ↔ CIELAB on precomputed constants --------------------------
# The click's colour mapping needs four conversions of colour-science 0.4.6; importing the
# package costs 1–2 s and ~90 MB (it imports scipy and, where installed, matplotlib). The
# functions below are its code paths for the calls rgb_to_lab / lab_to_rgb make (domain-range
# scale "reference", no chromatic adaptation), the same NumPy operations in the same order on
# the same float64 arrays, with its constants taken once: the sRGB matrices derived from the
# primaries and D65 (srgb_colourspace) and the D65 white of XYZ_to_Lab. Bit for bit equal to
# colour-science (tests/core/render/colour_models/test_cielab.py compares them).

#: srgb_colourspace().matrix_RGB_to_XYZ / matrix_XYZ_to_RGB (derived; exact float64 values)
_RGB_TO_XYZ = np.array([[0.41239079926595934, 0.35758433938387796, 0.1804807884018343],
                        [0.2126390058715103, 0.7151686787677559, 0.07219231536073371],
                        [0.019330818715591825, 0.11919477979462595, 0.9505321522496606]])
_XYZ_TO_RGB = np.array([[3.2409699419045226, -1.537383177570094, -0.49861076029300344],
                        [-0.9692436362808798, 1.8759675015077206, 0.04155505740717563],
                        [0.05563007969699364, -0.20397695888897655, 1.0569715142428786]])
#: xyY_to_XYZ(xy_to_xyY(D65)): the white of CIELAB
_D65_XYZ = (0.9504559270516716, 1.0, 1.0890577507598784)
#: eotf_inverse_sRGB(0.0031308), the knee of eotf_sRGB
_SRGB_KNEE = float(np.float64(0.0031308) * 12.92)


def _spow(a, p) -> np.ndarray:
    """colour.algebra.spow: sign-preserving power."""
    a = np.asarray(a, np.float64)
    p = np.asarray(p, np.float64)
    return np.sign(a) * np.abs(a) ** p


def _eotf_srgb(V: np.ndarray) -> np.ndarray:
    """colour.models.eotf_sRGB (IEC 61966-2-1 decoding)."""
    V = np.array(V, np.float64, copy=True)
    return np.where(_SRGB_KNEE >= V, V / 12.92, _spow((V + 0.055) / 1.055, 2.4))


def _eotf_inverse_srgb(L: np.ndarray) -> np.ndarray:
    """colour.models.eotf_inverse_sRGB (IEC 61966-2-1 encoding)."""
    L = np.array(L, np.float64, copy=True)
    return np.where(L <= 0.0031308, L * 12.92, 1.055 * _spow(L, 1 / 2.4) - 0.055)


def _tsplit(a: np.ndarray) -> np.ndarray:
    """colour.utilities.tsplit (views, no arithmetic)."""
    a = np.asarray(a, np.float64)
    if a.ndim <= 2:
        return np.transpose(a)
    return np.transpose(a, np.concatenate([[a.ndim - 1], np.arange(0, a.ndim - 1)]))


def _tstack(parts) -> np.ndarray:
    """colour.utilities.tstack."""
    a = np.asarray(parts, np.float64)
    if a.ndim <= 2:
        return np.transpose(a)
    return np.concatenate([x[..., None] for x in a], axis=-1)


def _vecmul(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """colour.algebra.vecmul."""
    return np.matmul(np.asarray(m, np.float64), np.asarray(v, np.float64)[..., None]).squeeze(-1)


def _f_cie1976(Y: np.ndarray, Y_n) -> np.ndarray:
    """colour.colorimetry.intermediate_lightness_function_CIE1976."""
    Y_Y_n = np.asarray(Y, np.float64) / np.asarray(Y_n, np.float64)
    return np.where(Y_Y_n > (24 / 116) ** 3, _spow(Y_Y_n, 1 / 3), (841 / 108) * Y_Y_n + 16 / 116)


def _f_inverse_cie1976(f_Y_Y_n: np.ndarray, Y_n) -> np.ndarray:
    """colour.colorimetry.intermediate_luminance_function_CIE1976."""
    f_Y_Y_n = np.asarray(f_Y_Y_n, np.float64)
    Y_n = np.asarray(Y_n, np.float64)
    return np.where(f_Y_Y_n > 24 / 116, Y_n * f_Y_Y_n**3,
                    Y_n * (f_Y_Y_n - 16 / 116) * (108 / 841))


def _white() -> tuple:
    return tuple(np.float64(v) for v in _D65_XYZ)


def rgb_to_lab(rgb: np.ndarray, encoding: Encoding = "srgb") -> np.ndarray:
    """RGB (sRGB primaries) → CIELAB under D65 via XYZ.

    colour-science's ``XYZ_to_Lab(RGB_to_XYZ(rgb, srgb_colourspace(), illuminant=D65,
    chromatic_adaptation_transform=None, apply_cctf_decoding=encoding == "srgb"), D65)``,
    bit for bit, without importing colour-science (the private functions above).

    Parameters
    ----------
    rgb : array (..., 3)
        ``"srgb"``: sRGB-encoded values in [0, 1] (8/16-bit images /255,
        /65535). ``"linear"``: scene-linear values (float EXR, Blender linear
        textures).
    encoding : {"srgb", "linear"}

    Returns
    -------
    ndarray (..., 3) float64
        L* in [0, 100] for in-gamut input, a*, b*.
    """
    check_encoding(encoding)
    RGB = np.array(rgb, np.float64, copy=True)
    if encoding == "srgb":
        RGB = _eotf_srgb(RGB)
    XYZ = _vecmul(_RGB_TO_XYZ, RGB)
    X, Y, Z = _tsplit(np.array(XYZ, np.float64, copy=True))
    X_n, Y_n, Z_n = _white()
    f_X, f_Y, f_Z = _f_cie1976(X, X_n), _f_cie1976(Y, Y_n), _f_cie1976(Z, Z_n)
    return _tstack([116 * f_Y - 16, 500 * (f_X - f_Y), 200 * (f_Y - f_Z)])


def lab_to_rgb(lab: np.ndarray, encoding: Encoding = "srgb") -> np.ndarray:
    """CIELAB (D65) → RGB in the given encoding; inverse of :func:`rgb_to_lab`.

    colour-science's ``XYZ_to_RGB(Lab_to_XYZ(lab, D65), srgb_colourspace(), illuminant=D65,
    chromatic_adaptation_transform=None, apply_cctf_encoding=encoding == "srgb")``, bit for
    bit, without importing it. No gamut clipping is done here (see :func:`composite_lab`
    callers).
    """
    check_encoding(encoding)
    L, a, b = _tsplit(np.array(lab, np.float64, copy=True))
    X_n, Y_n, Z_n = _white()
    f_Y = (L + 16) / 116
    f_X = a / 500 + f_Y
    f_Z = f_Y - b / 200
    XYZ = _tstack([_f_inverse_cie1976(f_X, X_n), _f_inverse_cie1976(f_Y, Y_n),
                   _f_inverse_cie1976(f_Z, Z_n)])
    RGB = _vecmul(_XYZ_TO_RGB, np.array(XYZ, np.float64, copy=True))
    if encoding == "srgb":
        RGB = _eotf_inverse_srgb(RGB)
    return RGB


def ita_degrees(lab: np.ndarray) -> np.ndarray:
    """Individual typology angle ITA° = arctan((L* − 50)/b*)·180/π (Chardon 1991).

    > 55 very light, 41–55 light, 28–41 intermediate, 10–28 tan, −30–10 brown,
    ≤ −30 dark (Del Bino 2006).
    """
    lab = np.asarray(lab, dtype=np.float64)
    return np.degrees(np.arctan2(lab[..., 0] - 50.0, lab[..., 2]))


def physical_M_max(E: float = 0.6, L_f: float = 300.0, P_md: float = 0.1) -> float:
    """Plateau of M in a fully grown F lesion: steady state of dM/dt = E·F − P_md·M
    with F at its limit L_f (thesis §4.3: E = 0.6, P_md = 0.1, L_f = 300 → 1 800).

    Using it as M_max makes a small young lesion paler than a big old one,
    instead of every lesion reaching the full Table 5.1 variation at its peak.
    """
    for name, v in (("E", E), ("L_f", L_f), ("P_md", P_md)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r} must be a finite number > 0")
    return float(E * L_f / P_md)


def recoloured_mask(M: np.ndarray, colour: ColourMapping) -> np.ndarray:
    """Pixels the colour mapping changes: M > hyper.M_d or M < hypo.M_d (any change from
    healthy; the lesion *segmentation* at ±10 % is :func:`core.model.growth.lesion_mask`)."""
    M = np.asarray(M)
    return (M > colour.hyper.M_d) | (M < colour.hypo.M_d)


def normalised_density(M: np.ndarray, colour: ColourMapping,
                       M_max: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """M_n of thesis §5.3 and which pixels are hyperpigmented.

    Returns
    -------
    M_n : ndarray float32, in [0, 1]
        ``(M − M_d)/(M_max − M_d)`` where M > M_d (hyper), ``(M_d − M)/M_d``
        where M < M_d (hypo), 0 elsewhere.
    hyper : ndarray bool
        True where the hyper row of Table 5.1 applies.
    """
    M = np.asarray(M, dtype=np.float32)
    hd, od = np.float32(colour.hyper.M_d), np.float32(colour.hypo.M_d)
    hyper = M > hd
    if M_max is None:
        M_max = float(M.max()) if M.size and hyper.any() else float(hd) + 1.0
    if not (math.isfinite(M_max) and M_max > hd):
        raise ValueError(f"M_max = {M_max!r} must be finite and greater than hyper.M_d = {float(hd)}")
    mn = np.where(hyper, (M - hd) / np.float32(M_max - hd), np.float32(0.0))
    mn = np.where(M < od, (od - M) / od, mn)
    return np.clip(mn, 0.0, 1.0).astype(np.float32), hyper


def lightness_scale(o_l: np.ndarray, m_l: np.ndarray, scaling: Scaling = "relative",
                    reference_L: float = REFERENCE_L, k_max: float = 2.0) -> np.ndarray:
    """Factor k applied to the Table 5.1 variations for skin of lightness ``o_l``.

    ``"literal"`` → 1. ``"relative"`` → ``o_l/L_ref`` for darkening (m_l < 0)
    and ``(100 − o_l)/(100 − L_ref)`` for lightening (m_l > 0), within
    ``[0, k_max]``.
    """
    o_l = np.asarray(o_l, dtype=np.float64)
    if scaling == "literal":
        return np.ones_like(o_l)
    if scaling != "relative":
        raise ValueError(f"scaling = {scaling!r}; allowed: 'relative', 'literal'")
    if not (0.0 < reference_L < 100.0):
        raise ValueError(f"reference_L = {reference_L!r} must lie in (0, 100)")
    k = np.where(np.asarray(m_l) < 0, o_l / reference_L, (100.0 - o_l) / (100.0 - reference_L))
    return np.clip(k, 0.0, k_max)


def b_coupling_ratio(o_l: np.ndarray) -> np.ndarray:
    """Δb*/ΔL* for skin of lightness ``o_l`` (−0.54 light … +0.31 dark, see module doc)."""
    return np.interp(np.asarray(o_l, dtype=np.float64), B_COUPLING_L, B_COUPLING_RATIO)


def composite_lab(lab: np.ndarray, M_n: np.ndarray, hyper: np.ndarray, colour: ColourMapping,
                  scaling: Scaling = "relative", reference_L: float = REFERENCE_L,
                  b_coupling: Coupling = "sun") -> np.ndarray:
    """New CIELAB colour of lesion pixels (thesis §5.3, variation reading).

    ``r_l = o_l + k·m_l·M_n^{l_e}`` clamped to [0, 100],
    ``r_a = o_a + k·m_a·M_n^{a_e}``; b* unchanged (``b_coupling="none"``, thesis)
    or ``o_b + c·(r_l − o_l)`` with |Δb*| ≤ 8 (``"sun"``: c from
    :func:`b_coupling_ratio` for hyper, the light-skin ratio for hypo).
    Parameters per pixel come from the ``hyper`` or ``hypo`` row of Table 5.1.

    Parameters
    ----------
    lab : array (N, 3) or (..., 3)
        Original colour o (L*, a*, b*).
    M_n, hyper : arrays (...)
        From :func:`normalised_density`.
    """
    lab = np.asarray(lab, dtype=np.float64)
    mn = np.asarray(M_n, dtype=np.float64)
    hp, op = colour.hyper, colour.hypo

    def pick(name: str) -> np.ndarray:
        return np.where(hyper, getattr(hp, name), getattr(op, name))

    m_l, m_a, l_e, a_e = pick("m_l"), pick("m_a"), pick("l_e"), pick("a_e")
    k = lightness_scale(lab[..., 0], m_l, scaling, reference_L)
    out = lab.copy()
    out[..., 0] = np.clip(lab[..., 0] + k * m_l * mn ** l_e, 0.0, 100.0)
    out[..., 1] = lab[..., 1] + k * m_a * mn ** a_e
    if b_coupling == "sun":
        # melanin added: the measured ratio of the skin's lightness; melanin removed: the
        # light-skin ratio everywhere (depigmented skin is less yellow on every skin)
        ratio = np.where(hyper, b_coupling_ratio(lab[..., 0]), B_COUPLING_RATIO[1])
        db = ratio * (out[..., 0] - lab[..., 0])
        out[..., 2] = lab[..., 2] + np.clip(db, -B_COUPLING_CAP, B_COUPLING_CAP)
    elif b_coupling != "none":
        raise ValueError(f"b_coupling = {b_coupling!r}; allowed: 'sun', 'none'")
    return out


def apply_density(rgb: np.ndarray, M: np.ndarray, colour: ColourMapping,
                  encoding: Encoding, M_max: float | None = None, *,
                  scaling: Scaling = "relative", reference_L: float = REFERENCE_L,
                  b_coupling: Coupling = "sun") -> np.ndarray:
    """Recolour skin pixels by their melanosome concentration (thesis §5.3).

    Parameters
    ----------
    rgb : ndarray (H, W, 3)
        Skin colour in [0, 1], sRGB-encoded (8/16-bit images, Blender byte
        textures) or linear (float EXR, Blender float textures).
    M : ndarray (H, W)
        Melanosome concentration at pixel resolution (:mod:`core.scale_mapping`).
    colour : ColourMapping
        Table 5.1 parameters (hyper and hypo rows).
    encoding : {"srgb", "linear"}
    M_max : float, optional
        Normaliser of hyperpigmentation; default ``M.max()``. Pass one value
        for many lesions, or :func:`physical_M_max`.
    scaling : {"relative", "literal"}
        How the variation follows the skin's lightness (module docstring).
    reference_L : float
        L* at which ``"relative"`` reproduces Table 5.1 exactly.
    b_coupling : {"sun", "none"}
        b* follows the L* shift as measured on sun-exposed skin, or is kept (thesis).

    Returns
    -------
    ndarray (H, W, 3)
        Same dtype as ``rgb`` when floating (float32 stays float32). Pixels
        with M between hypo.M_d and hyper.M_d (normally M == M_d) are copied
        bit-identically; only the others are converted.
    """
    rgb, M = check_density_inputs(rgb, M, encoding)
    dtype = rgb.dtype
    out = np.array(rgb, dtype=dtype, copy=True)
    mask = recoloured_mask(M, colour)
    if not mask.any():
        return out
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    sub_mask = mask[r0:r1, c0:c1]
    pix = out[r0:r1, c0:c1][sub_mask]
    if M_max is None:
        M_max = float(M[r0:r1, c0:c1].max()) if (M > colour.hyper.M_d).any() else None
    mn, hyper = normalised_density(M[r0:r1, c0:c1][sub_mask], colour, M_max)
    lab = composite_lab(rgb_to_lab(pix, encoding), mn, hyper, colour, scaling, reference_L,
                        b_coupling)
    new = lab_to_rgb(lab, encoding)
    new = np.clip(new, 0.0, 1.0) if encoding == "srgb" else np.maximum(new, 0.0)
    block = out[r0:r1, c0:c1]
    block[sub_mask] = new.astype(dtype)
    return out
