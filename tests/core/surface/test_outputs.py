"""Output maps: computed from the coloured texels, padded and written by one loop each."""
import numpy as np
import pytest

from core.io.exr import read_exr
from core.io.images import read_image
from core.surface.composite import CompositedTexels
from core.render.colour_models.biophysical import invert
from core.surface.outputs import (CHROMOPHORE_MAPS, OUTPUT_MAPS, OutputMap, chromophore_path,
                                  compute_maps, data_channels, map_names, write_maps)
from core.surface.pipeline import texture_lesions
from core.surface.settings import LesionSettings
from tests.core.surface.meshes import DiskSimulator, flat_base, grid_plane


def _texels():
    base = flat_base(4, channels=4)
    return CompositedTexels(base, np.array([1, 2]), np.array([3, 0]),
                            base[[1, 2], [3, 0], :3], np.array([[0.5, 0.4, 0.3], [0.8, 0.6, 0.5]],
                                                               np.float32),
                            np.array([300.0, 61.0], np.float32), np.array([1, 2], np.int32), 60.0)


def test_maps_hold_the_lesion_texels_and_exact_healthy_values_elsewhere():
    t = _texels()
    maps = compute_maps(t, ("density",))
    assert list(maps) == ["rgb", "density", "footprint"]          # rgb, footprint: always
    assert maps["rgb"][1, 3, :3].tolist() == pytest.approx([0.5, 0.4, 0.3])
    assert (maps["rgb"][..., 3] == 1.0).all()                     # alpha kept
    assert t.base[1, 3, 0] == pytest.approx(0.8)                  # base untouched
    assert maps["density"][1, 3] == 300.0 and (maps["density"] == 60.0).sum() == 14
    # the footprint is where the colour changed, not where M did
    assert maps["footprint"].sum() == 1 and maps["footprint"][1, 3]
    ids = compute_maps(t, ("lesion_id",))["lesion_id"]
    assert ids.dtype == np.int32 and ids[2, 0] == 2 and ids.sum() == 3
    with pytest.raises(ValueError, match="albedo"):
        compute_maps(t, ("albedo",))


def test_written_files_hold_every_map(tmp_path):
    maps = compute_maps(_texels(), tuple(OUTPUT_MAPS))
    # issue 15: the density EXR gains named melanin and hemoglobin channels (volume fractions)
    assert set(data_channels(maps)) == {"M", "Y", "lesion_id", "mask", "melanin", "hemoglobin"}
    rgb = maps["rgb"][..., :3].copy()
    write_maps(maps, tmp_path / "c.png", tmp_path / "d.exr", "PNG16", alpha=False)
    img = read_image(tmp_path / "c.png")
    assert img.bit_depth == 16 and np.abs(img.rgb - rgb).max() <= 0.5 / 65535 + 1e-7
    ch = read_exr(tmp_path / "d.exr")
    np.testing.assert_array_equal(ch["M"], maps["density"])
    np.testing.assert_array_equal(ch["Y"], maps["density"])
    np.testing.assert_array_equal(ch["lesion_id"], maps["lesion_id"])
    np.testing.assert_array_equal(ch["mask"], maps["footprint"])
    np.testing.assert_array_equal(ch["melanin"], maps["melanin"])
    np.testing.assert_array_equal(ch["hemoglobin"], maps["hemoglobin"])
    # and the chromophore EXR, channels Blender can show: R = melanin, G = hemoglobin
    vis = read_exr(tmp_path / "d_chromophores.exr")
    assert set(vis) == {"R", "G"}
    half = lambda a: a.astype(np.float16).astype(np.float32)      # stored as half floats
    np.testing.assert_array_equal(vis["R"], half(maps["melanin"]))
    np.testing.assert_array_equal(vis["G"], half(maps["hemoglobin"]))


def test_chromophore_maps_explain_the_written_colour_of_healthy_and_lesion_texels():
    t = _texels()
    maps = compute_maps(t, ("melanin", "hemoglobin"))
    mel, hb = maps["melanin"], maps["hemoglobin"]
    assert mel.dtype == np.float32 and mel.shape == (4, 4) and hb.shape == (4, 4)
    m0, b0 = invert(t.base[0, 0, :3], "srgb")
    healthy = np.ones((4, 4), bool)
    healthy[1, 3] = healthy[2, 0] = False
    assert (mel[healthy] == m0).all() and (hb[healthy] == b0).all()
    # the lesion texel is darker and browner than the skin: more melanin (light skin: ≈ 2-5 %)
    assert 0.01 < m0 < 0.08 and mel[1, 3] > 2 * m0
    assert hb[1, 3] == pytest.approx(b0)                   # a lesion changes melanin only
    assert 0.005 <= hb.min() and hb.max() <= 0.10                    # BLOOD_RANGE


def test_chromophore_maps_come_by_default_with_the_biophysical_model_only():
    assert map_names(LesionSettings()) == LesionSettings().outputs
    names = map_names(LesionSettings(colour_model="biophysical"))
    assert names[-2:] == CHROMOPHORE_MAPS
    asked = LesionSettings(outputs=("rgb", "melanin"))          # one brings both: one file
    assert map_names(asked) == ("rgb", "melanin", "hemoglobin")


def test_chromophore_file_sits_next_to_the_density_exr(tmp_path):
    assert chromophore_path("/a/Bob_pigment_density.exr") == "/a/Bob_pigment_chromophores.exr"
    assert (chromophore_path("x/B_pigment_growth_density.0003.exr")
            == "x/B_pigment_growth_chromophores.0003.exr")
    assert chromophore_path("out/data.exr") == "out/data_chromophores.exr"
    maps = compute_maps(_texels(), ("density",))            # not asked: no chromophore file
    write_maps(maps, None, tmp_path / "Bob_pigment_density.exr")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Bob_pigment_density.exr"]


def test_biophysical_run_writes_chromophores_and_keeps_healthy_texels(tmp_path):
    st = dict(placement="points", points_mm=((-1.0, 0.0, 0.0),), diameter_mm=(20.0, 20.0))
    sim = DiskSimulator()
    base = flat_base(256)
    cie = texture_lesions(grid_plane(10), base, "srgb", LesionSettings(**st), simulator=sim)
    bio = texture_lesions(grid_plane(10), base, "srgb",
                          LesionSettings(colour_model="biophysical", darkness_variation=0.0, **st),
                          simulator=sim)
    assert "melanin" not in cie.maps and "melanin" in bio.maps
    # healthy texels bit for bit the base with either model
    for res in (cie, bio):
        np.testing.assert_array_equal(res.rgb[~res.footprint], base[~res.footprint])
    lesion = bio.density > 400                        # the disk: M_d + 600
    assert lesion.sum() > 100
    mel = bio.maps["melanin"]
    assert np.median(mel[lesion]) > 2 * np.median(mel[~bio.footprint])
    # lesions change melanin, not blood; the map gives back the model's own lesion melanin
    hb = bio.maps["hemoglobin"]
    assert np.allclose(hb[lesion], hb[~bio.footprint][0], rtol=1e-5)
    from core.render.colour_models import biophysical
    rho = biophysical.melanin_ratio(bio.density[lesion], sim.colour, 660.0)
    expect = biophysical.lesion_melanin(mel[~bio.footprint][0], rho)
    np.testing.assert_allclose(mel[lesion], expect, rtol=0.005)


def test_a_registered_map_is_computed_padded_and_written(monkeypatch, tmp_path):
    """Adding an output map is one registry entry; the pipeline, padding and writing follow."""
    excess = OutputMap(lambda t: np.maximum(
        OUTPUT_MAPS["density"].compute(t) - np.float32(t.M_d), 0), ("excess",), "M above M_d")
    monkeypatch.setitem(OUTPUT_MAPS, "excess", excess)
    st = LesionSettings(placement="points", points_mm=((-1.0, 0.0, 0.0),), diameter_mm=(20.0, 20.0),
                        padding=6, outputs=("rgb", "density", "footprint", "excess"))
    res = texture_lesions(grid_plane(10), flat_base(256), "srgb", st, simulator=DiskSimulator())
    assert "lesion_id" not in res.maps
    # padded like the density (the seam gap next to the lesion carries both)
    np.testing.assert_array_equal(res.maps["excess"], np.maximum(res.density - 60.0, 0.0))
    assert res.maps["excess"][:, 116:140].max() > 500                # the gap at u 0.45–0.55
    write_maps(res.maps, None, tmp_path / "d.exr")
    assert set(read_exr(tmp_path / "d.exr")) == {"M", "Y", "mask", "excess"}


def test_the_preset_colour_model_applies_unless_the_setting_names_one():
    class BioPreset(DiskSimulator):
        colour_model = "biophysical"            # as PresetSimulator reads it from the JSON

    st = dict(placement="points", points_mm=((-1.0, 0.0, 0.0),), diameter_mm=(20.0, 20.0))
    base = flat_base(128)
    by_preset = texture_lesions(grid_plane(10), base, "srgb", LesionSettings(**st),
                                simulator=BioPreset())
    bio = texture_lesions(grid_plane(10), base, "srgb",
                          LesionSettings(colour_model="biophysical", **st), simulator=DiskSimulator())
    cie = texture_lesions(grid_plane(10), base, "srgb", LesionSettings(colour_model="cielab", **st),
                          simulator=BioPreset())
    np.testing.assert_array_equal(by_preset.rgb, bio.rgb)
    assert "melanin" in by_preset.maps and "melanin" not in cie.maps
    assert not np.array_equal(cie.rgb, bio.rgb)
    assert LesionSettings().with_colour_model(None).colour_model == "cielab"
    assert LesionSettings(colour_model="cielab").with_colour_model("biophysical").colour_model == "cielab"


@pytest.mark.parametrize("colour_model, channels", [("cielab", 4), ("biophysical", 3)])
def test_a_base_of_8_bit_codes_gives_the_bytes_of_the_same_base_as_floats(tmp_path, colour_model,
                                                                          channels):
    """Blender's byte images reach the core as uint8 codes (a quarter of the memory): every
    map and every written file is the one the same base as float32 k·(1/255) gives."""
    from core.io.codes import codes_to_float

    rng = np.random.default_rng(3)
    codes = rng.integers(120, 230, (256, 256, channels), dtype=np.uint8)
    if channels == 4:
        codes[..., 3] = rng.integers(200, 256, (256, 256), dtype=np.uint8)
    floats = codes_to_float(codes)
    st = LesionSettings(placement="points", points_mm=((-20.0, 10.0, 0.0), (25.0, -20.0, 0.0)),
                        diameter_mm=(12.0, 12.0), colour_model=colour_model,
                        outputs=("rgb", "density", "lesion_id", "footprint"))
    keep = codes.copy()
    a = texture_lesions(grid_plane(10), codes, "srgb", st, simulator=DiskSimulator())
    b = texture_lesions(grid_plane(10), floats, "srgb", st, simulator=DiskSimulator())
    np.testing.assert_array_equal(codes, keep)                      # input untouched
    assert set(a.maps) == set(b.maps) and a.report["texels_changed"] > 500
    for name in a.maps:
        np.testing.assert_array_equal(np.asarray(a.maps[name]), np.asarray(b.maps[name]))
        assert np.asarray(a.maps[name]).dtype == np.asarray(b.maps[name]).dtype
    for tag, res in (("a", a), ("b", b)):
        write_maps(res.maps, tmp_path / f"{tag}.png", tmp_path / f"{tag}.exr", "PNG8",
                   alpha=channels == 4)
    names = ["png", "exr"] + (["_chromophores.exr"] if colour_model == "biophysical" else [])
    for n in names:
        fa, fb = (tmp_path / (f"{t}.{n}" if "." not in n else f"{t}{n}") for t in "ab")
        assert fa.read_bytes() == fb.read_bytes(), n
