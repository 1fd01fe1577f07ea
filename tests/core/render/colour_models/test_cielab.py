"""Colour mapping (thesis §5.3, Table 5.1): M → L*, a* variation in CIELAB."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import core.render.colour_models.cielab as cm
from core.render.colour_models.cielab import (apply_density, composite_lab, ita_degrees, lab_to_rgb,
                                 normalised_density, physical_M_max, rgb_to_lab)
from core.render.colour_params import ColourMapping

C = ColourMapping()  # Table 5.1 defaults
LIGHT = (65.0, 7.1, 13.3)   # European protected skin, ITA ≈ 48° (science notes)
VERY_LIGHT = (75.0, 5.0, 12.0)  # ITA ≈ 64°
BROWN = (42.0, 11.0, 20.0)  # ITA ≈ −22°


def skin(lab, shape=(8, 8), encoding="srgb"):
    rgb = lab_to_rgb(np.broadcast_to(np.asarray(lab, float), shape + (3,)), encoding)
    return rgb.astype(np.float32)


def test_lab_round_trip_and_reference_values():
    rng = np.random.default_rng(1)
    rgb = rng.random((50, 3))
    for enc in ("srgb", "linear"):
        assert np.allclose(lab_to_rgb(rgb_to_lab(rgb, enc), enc), rgb, atol=1e-9)
    # sRGB red (IEC 61966-2-1 / D65): L*a*b* = (53.24, 80.09, 67.20)
    assert np.allclose(rgb_to_lab(np.array([1.0, 0, 0]), "srgb"), [53.24, 80.09, 67.20], atol=0.02)
    # linear 0.18 grey is L* = 49.5 whichever way it is encoded
    assert rgb_to_lab(np.full(3, 0.18), "linear")[0] == pytest.approx(49.496, abs=0.01)
    enc = lab_to_rgb(rgb_to_lab(np.full(3, 0.18), "linear"), "srgb")
    assert enc[0] == pytest.approx(0.4614, abs=1e-3)


def test_ita_classes():
    assert ita_degrees(np.array(VERY_LIGHT)) > 55
    assert -30 < ita_degrees(np.array(BROWN)) < 10
    assert ita_degrees(np.array(LIGHT)) == pytest.approx(48.4, abs=0.1)


@pytest.mark.parametrize("encoding", ["srgb", "linear"])
def test_healthy_density_is_bit_identical(encoding):
    rgb = np.random.default_rng(2).random((16, 16, 3)).astype(np.float32)
    out = apply_density(rgb, np.full((16, 16), 60.0), C, encoding)
    assert out.dtype == np.float32 and out is not rgb
    assert np.array_equal(out.view(np.uint32), rgb.view(np.uint32))
    M = np.full((16, 16), 60.0)
    M[4:8, 4:8] = 300.0
    out = apply_density(rgb, M, C, encoding)
    healthy = M == 60.0
    assert np.array_equal(out.view(np.uint32)[healthy], rgb.view(np.uint32)[healthy])
    assert not np.array_equal(out[~healthy], rgb[~healthy])


def test_normalisation_by_hand():
    M = np.array([60.0, 110.0, 160.0, 30.0, 0.0])
    mn, hyper = normalised_density(M, C, M_max=160.0)
    assert np.allclose(mn, [0.0, 0.5, 1.0, 0.5, 1.0])
    assert hyper.tolist() == [False, True, True, False, False]
    mn, _ = normalised_density(M, C)  # M_max = max of the output = 160
    assert mn[1] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="M_max"):
        normalised_density(M, C, M_max=50.0)


def test_formula_by_hand_with_exponents():
    colour = ColourMapping(hyper=replace(C.hyper, l_e=2.0, a_e=0.5),
                           hypo=replace(C.hypo, l_e=1.0, a_e=1.0))
    lab = np.array([LIGHT, LIGHT])
    # hyper M_n = 0.5: ΔL* = −40·0.5² = −10, Δa* = 4·0.5^0.5 = 2.828; hypo M_n = 0.5: +10, −4
    out = composite_lab(lab, np.array([0.5, 0.5]), np.array([True, False]), colour, "literal",
                        b_coupling="none")
    assert np.allclose(out[0], [55.0, 7.1 + 2.8284271, 13.3])
    assert np.allclose(out[1], [75.0, 3.1, 13.3])
    # "relative" equals Table 5.1 on the reference lightness L* = 65
    assert np.allclose(composite_lab(lab, np.array([0.5, 0.5]), np.array([True, False]),
                                     colour, "relative", b_coupling="none"), out)
    # b* coupling on L* = 65 skin: Δb* = (5.9 / −11)·ΔL* → +5.364 for ΔL* = −10, −5.364 for +10
    sun = composite_lab(lab, np.array([0.5, 0.5]), np.array([True, False]), colour, "literal")
    assert np.allclose(sun[:, 2], [13.3 + 5.3636364, 13.3 - 5.3636364])
    # capped at |Δb*| = 8 for a full lesion (ΔL* = −40 would give +21.5)
    full = composite_lab(lab[:1], np.array([1.0]), np.array([True]), C)
    assert full[0, 2] == pytest.approx(13.3 + 8.0)
    # and scales with lightness elsewhere: darkening ×(L/65), lightening ×((100 − L)/35)
    dark = np.array([[32.5, 10.0, 15.0], [32.5, 10.0, 15.0]])
    out = composite_lab(dark, np.array([1.0, 1.0]), np.array([True, False]), C, "relative")
    assert np.allclose(out[0, :2], [32.5 - 20.0, 10.0 + 2.0])
    assert np.allclose(out[1, :2], [32.5 + 20.0 * min(67.5 / 35, 2.0), 10.0 - 8.0 * min(67.5 / 35, 2.0)])


def test_more_melanosomes_darker_and_redder_fewer_lighter_and_less_red():
    rgb = skin(LIGHT, (1, 7))
    M = np.array([[0.0, 20.0, 40.0, 60.0, 200.0, 400.0, 600.0]])
    lab = rgb_to_lab(apply_density(rgb, M, C, "srgb", M_max=600.0), "srgb")[0]
    assert np.all(np.diff(lab[:, 0]) < 0)   # L* falls as M rises
    assert np.all(np.diff(lab[:, 1]) > 0)   # a* rises as M rises
    assert lab[-1, 0] == pytest.approx(25.0, abs=0.05)     # −40 at M_n = 1
    assert lab[0, 0] == pytest.approx(85.0, abs=0.05)      # +20 at M_n = 1 (hypo)
    assert lab[0, 1] == pytest.approx(7.1 - 8.0, abs=0.05)
    # light skin: browner (more yellow) with melanin, until |Δb*| reaches its cap of 8
    assert np.all(np.diff(lab[:, 2]) > -1e-4) and lab[-1, 2] == pytest.approx(13.3 + 8.0, abs=0.05)
    assert lab[0, 2] == pytest.approx(13.3 - 8.0, abs=0.05)
    kept = rgb_to_lab(apply_density(rgb, M, C, "srgb", M_max=600.0, b_coupling="none"), "srgb")[0]
    assert np.allclose(kept[:, 2], 13.3, atol=0.05)          # thesis: b* kept


def test_small_exponent_widens_the_dark_core():
    """Fig. 5.6: with l_e < 1 more of a lesion reaches near-maximum darkness."""
    yy, xx = np.mgrid[:41, :41] - 20.0
    M = (60.0 + 540.0 * np.exp(-(xx ** 2 + yy ** 2) / (2 * 8.0 ** 2)))
    rgb = skin(LIGHT, (41, 41))
    core_px = []
    for le in (0.3, 1.0, 3.0):
        colour = replace(C, hyper=replace(C.hyper, l_e=le, a_e=le))
        L = rgb_to_lab(apply_density(rgb, M, colour, "srgb"), "srgb")[..., 0]
        core_px.append(int((L < 65.0 - 20.0).sum()))  # darker than half the maximum shift
    assert core_px[0] > core_px[1] > core_px[2] > 0


@pytest.mark.parametrize("lab0", [VERY_LIGHT, BROWN])
def test_believable_on_very_light_and_brown_skin(lab0):
    rgb = skin(lab0, (1, 3))
    M = np.array([[600.0, 330.0, 0.0]])  # full hyper, half hyper, full hypo
    out = rgb_to_lab(apply_density(rgb, M, C, "srgb", M_max=600.0), "srgb")[0]
    L0 = lab0[0]
    # darkening keeps the ratio L/L0 = 25/65 of Table 5.1 on reference skin: never black
    assert out[0, 0] == pytest.approx(L0 * 25.0 / 65.0, abs=0.1)
    assert out[0, 0] > 10.0 and out[1, 0] > out[0, 0]
    # reaches its CIELAB target (no gamut clipping): a* towards red, b* by the sun-exposure
    # ratio — more yellow on very light skin, less on brown skin (Δb* = 0.24·ΔL*), |Δb*| ≤ 8
    assert out[0, 1] > lab0[1]
    if lab0 is VERY_LIGHT:
        assert out[0, 2] == pytest.approx(lab0[2] + 8.0, abs=0.1)
    else:
        c = 0.309 - (0.309 + 0.536) * 2.0 / 25.0
        assert out[0, 2] == pytest.approx(lab0[2] + c * (out[0, 0] - L0), abs=0.1)
    # depigmentation is visible on both (the more so on dark skin) and stays below white
    assert out[2, 0] - L0 >= 14.0 and out[2, 0] < 92.0 and out[2, 1] < lab0[1]
    # and less yellow on both: depigmented skin uses the light-skin ratio, capped at 8
    assert out[2, 2] == pytest.approx(lab0[2] - min(8.0, 5.9 / 11.0 * (out[2, 0] - L0)), abs=0.1)


def test_literal_scaling_blackens_brown_skin_which_relative_avoids():
    rgb = skin(BROWN, (1, 1))
    lit = rgb_to_lab(apply_density(rgb, np.array([[600.0]]), C, "srgb", scaling="literal"), "srgb")
    assert lit[0, 0, 0] < 5.0


def test_linear_and_srgb_encodings_give_the_same_colour():
    lab = np.array(LIGHT)
    M = np.array([[60.0, 250.0, 25.0]])
    srgb = apply_density(skin(lab, (1, 3), "srgb"), M, C, "srgb", M_max=400.0)
    lin = apply_density(skin(lab, (1, 3), "linear"), M, C, "linear", M_max=400.0)
    assert np.allclose(rgb_to_lab(srgb, "srgb"), rgb_to_lab(lin, "linear"), atol=1e-3)


def test_physical_normaliser_makes_young_lesions_paler():
    assert physical_M_max() == pytest.approx(1800.0)  # E·L_f/P_md = 0.6·300/0.1
    rgb = skin(LIGHT, (1, 1))
    M = np.array([[400.0]])
    own = rgb_to_lab(apply_density(rgb, M, C, "srgb"), "srgb")[0, 0, 0]
    phys = rgb_to_lab(apply_density(rgb, M, C, "srgb", M_max=physical_M_max()), "srgb")[0, 0, 0]
    assert own == pytest.approx(25.0, abs=0.05)   # its own peak is M_n = 1
    assert phys == pytest.approx(65.0 - 40.0 * 340 / 1740, abs=0.05)


def test_only_lesion_pixels_are_converted(monkeypatch):
    seen = []
    real = cm.rgb_to_lab
    monkeypatch.setattr(cm, "rgb_to_lab", lambda rgb, enc: seen.append(len(rgb)) or real(rgb, enc))
    M = np.full((300, 300), 60.0)
    M[100:105, 200:203] = 90.0
    cm.apply_density(np.full((300, 300, 3), 0.6, np.float32), M, C, "srgb")
    assert seen == [15]


def test_bad_arguments():
    with pytest.raises(ValueError, match="encoding"):
        apply_density(np.zeros((2, 2, 3)), np.full((2, 2), 60.0), C, "gamma")
    with pytest.raises(ValueError, match="M must have shape"):
        apply_density(np.zeros((2, 2, 3)), np.full((3, 2), 60.0), C, "srgb")
    with pytest.raises(ValueError, match="divide 8-bit"):
        apply_density(np.zeros((2, 2, 3), np.uint8), np.full((2, 2), 90.0), C, "srgb")
    with pytest.raises(ValueError, match="scaling"):
        apply_density(np.zeros((2, 2, 3)), np.full((2, 2), 90.0), C, "srgb", scaling="x")


@pytest.mark.parametrize("encoding", ["srgb", "linear"])
@pytest.mark.parametrize("shape", [(1, 1, 3), (7, 3), (20000, 1, 3)])
def test_conversions_equal_colour_science_bit_for_bit_without_importing_it(encoding, shape):
    """rgb_to_lab / lab_to_rgb replay colour-science's code on precomputed constants (the
    click does not import colour-science); every bit must match the library's result."""
    import colour

    from core.render.colour_models.cielab import D65, srgb_colourspace

    rng = np.random.default_rng(7)
    rgb = rng.random(shape)
    flat = rgb.reshape(-1, 3)
    edges = np.array([[0, 0, 0], [1, 1, 1], [0.04045, 0.0031308, 0.5], [1e-9, 0.999, 0.04044],
                      [0.0031307, 0.0031309, 0.04046], [0.2, 0.7, 1.0]])
    flat[:len(edges)] = edges[:len(flat)]
    if encoding == "linear":
        rgb = rgb * 1.5                                           # scene-linear may exceed 1
    ref_lab = colour.XYZ_to_Lab(colour.RGB_to_XYZ(
        rgb, srgb_colourspace(), illuminant=D65, chromatic_adaptation_transform=None,
        apply_cctf_decoding=(encoding == "srgb")), D65)
    lab = rgb_to_lab(rgb, encoding)
    assert lab.dtype == ref_lab.dtype and lab.shape == ref_lab.shape
    np.testing.assert_array_equal(lab, ref_lab)
    lab = lab + rng.normal(0, 8, lab.shape)                       # lesion colours, some out of gamut
    ref_rgb = colour.XYZ_to_RGB(colour.Lab_to_XYZ(lab, D65), srgb_colourspace(), illuminant=D65,
                                chromatic_adaptation_transform=None,
                                apply_cctf_encoding=(encoding == "srgb"))
    np.testing.assert_array_equal(lab_to_rgb(lab, encoding), ref_rgb)


def test_the_constants_are_colour_sciences():
    import colour

    from core.render.colour_models import cielab

    cs = cielab.srgb_colourspace()
    np.testing.assert_array_equal(cielab._RGB_TO_XYZ, cs.matrix_RGB_to_XYZ)
    np.testing.assert_array_equal(cielab._XYZ_TO_RGB, cs.matrix_XYZ_to_RGB)
    np.testing.assert_array_equal(cielab._D65_XYZ, colour.xyY_to_XYZ(colour.xy_to_xyY(cielab.D65)))
    assert cielab._SRGB_KNEE == colour.models.eotf_inverse_sRGB(0.0031308)
