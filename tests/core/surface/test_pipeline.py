"""Lesions on a character's texture: real size in mm, continuous across seams, merging.

Geometry is tested with a stand-in simulator whose lesions are disks/cones of known size
(``DiskSimulator``); the model itself is tested through the preset in the tests marked
``model`` further down.
"""
import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree

from core.surface.pipeline import Cancelled, LesionJob, LesionSettings, texture_lesions
from core.surface.resample import FRONT_FLOOR, FRONT_LEVEL
from core.surface.texels import MeshArrays, build_texel_map
from core.surface.placement import sun_exposure
from tests.core.surface.meshes import DiskSimulator, cylinder, flat_base, grid_plane, makehuman_body


def _points(*pts, d=(10.0, 10.0), **kw):
    return LesionSettings(placement="points", points_mm=tuple(pts), diameter_mm=d, **kw)


def _run(mesh, size, settings, sim=None, base=None, encoding="srgb"):
    base = flat_base(size) if base is None else base
    return texture_lesions(mesh, base, encoding, settings, simulator=sim or DiskSimulator())


def test_pixels_change_only_inside_footprints_and_density_is_exactly_healthy_elsewhere():
    mesh = grid_plane(10)
    base = flat_base(256)
    base[..., 1] += np.linspace(0, 0.1, 256, dtype=np.float32)[None, :]  # not a flat colour
    keep = base.copy()
    res = _run(mesh, 256, _points((-20.0, 10.0, 0.0), (25.0, -20.0, 0.0), d=(12.0, 12.0)), base=base)
    np.testing.assert_array_equal(base, keep)                       # input untouched
    changed = np.any(res.rgb != base, axis=2)
    assert changed.sum() > 500
    assert not (changed & ~res.footprint).any()
    assert (res.density[res.lesion_id == 0] == np.float32(60.0)).all()
    assert set(np.unique(res.lesion_id)) == {0, 1, 2}
    assert res.rgb.dtype == np.float32 and res.density.dtype == np.float32
    assert res.lesion_id.dtype == np.int32 and res.footprint.dtype == bool
    assert (res.rgb[res.footprint].mean(0) < base[res.footprint].mean(0)).all()  # darker


def _disk_diameter_px(res, lesion=1):
    """Diameter at half height of the disk (M_d + 300), from its area in texels."""
    return 2 * np.sqrt(np.count_nonzero((res.lesion_id == lesion) & (res.density > 360)) / np.pi)


def test_lesion_keeps_its_size_in_mm_when_object_or_texture_is_scaled():
    one = _run(grid_plane(10, two_islands=False), 256, _points((0.0, 0.0, 0.0), d=(20.0, 20.0), padding=0))
    twice_obj = _run(grid_plane(10, two_islands=False, scale=2.0), 256,
                     _points((0.0, 0.0, 0.0), d=(20.0, 20.0), padding=0))
    twice_tex = _run(grid_plane(10, two_islands=False), 512, _points((0.0, 0.0, 0.0), d=(20.0, 20.0), padding=0))
    d1, d_obj, d_tex = map(_disk_diameter_px, (one, twice_obj, twice_tex))
    # 100 mm over 0.9 of 256 texels: 20 mm ≈ 46 texels
    assert d1 == pytest.approx(20.0 / (100 / (0.9 * 256)), rel=0.04)
    assert d_obj == pytest.approx(d1 / 2, rel=0.06)
    assert d_tex == pytest.approx(d1 * 2, rel=0.06)


def test_lesion_size_in_mm_ignores_uv_stretch():
    mesh = grid_plane(10)
    uv = mesh.tri_uvs.copy()
    right = uv[:, :, 0].mean(1) > 0.5
    uv[right, :, 0] = 0.55 + (uv[right, :, 0] - 0.55) * 0.5       # right island squashed ×½ in u
    stretched = MeshArrays(mesh.positions_mm, mesh.triangles, uv)
    res = _run(stretched, 256, _points((-25.0, 0.0, 0.0), (25.0, 0.0, 0.0), d=(16.0, 16.0), padding=0))
    tm = build_texel_map(stretched, (256, 256))
    for lid in (1, 2):
        pts = tm.points_mm[(res.lesion_id == lid) & (res.density > 360)]   # half height
        width_x, width_y = np.ptp(pts[:, 0]), np.ptp(pts[:, 1])
        # texel centres span the disk less up to two texels (0.98 mm wide on the squashed island)
        assert width_x == pytest.approx(16.0, abs=2.0) and width_y == pytest.approx(16.0, abs=0.9)


def test_lesion_on_a_uv_seam_continues_on_the_other_island():
    mesh = grid_plane(10)                    # seam at x = 0: left island u < 0.45, right u > 0.55
    res = _run(mesh, 512, _points((0.0, 5.0, 0.0), d=(30.0, 30.0), padding=0), sim=DiskSimulator("cone"))
    tm = build_texel_map(mesh, (512, 512))
    lesion = res.lesion_id > 0
    assert set(np.unique(tm.island[lesion])) == {0, 1}              # both islands carry it
    # 3-D-coincident texels on both sides of the seam show the same density
    left = lesion & (tm.island == 0) & (tm.points_mm[..., 0] > -1.0)
    right = lesion & (tm.island == 1) & (tm.points_mm[..., 0] < 1.0)
    pl, pr = tm.points_mm[left], tm.points_mm[right]
    dist, j = cKDTree(pr).query(pl)
    close = dist < 0.5                                               # texels are 0.24 mm wide
    assert close.sum() > 20
    dl, dr = res.density[left][close], res.density[right][j[close]]
    slope = 600.0 / 15.0                                             # cone: M per mm
    assert np.abs(dl - dr).max() <= slope * 0.5 + 1.0
    assert dl.max() > 60 + 0.8 * 600                                 # the peak sits on the seam


def test_lesions_continue_across_the_sample_body_uv_seams():
    body = makehuman_body()
    res = _run(body, 2048, LesionSettings(placement="all", count=150, seed=2, diameter_mm=(20.0, 30.0),
                                          padding=0), sim=DiskSimulator("cone"))
    tm = build_texel_map(body, (2048, 2048))
    lesion = (res.lesion_id > 0) & tm.covered
    pts, isl, dens = tm.points_mm[lesion], tm.island[lesion], res.density[lesion]
    # texel pairs within 0.4 mm, more than 1.2 mm inside the drawn border: the cones are
    # drawn to their front (core.surface.resample), a smaller disk than their +0.1 % rim, with
    # a step and a fill floor over the texel (0.8 mm here) inside it, where M is not the cone's
    inner = cKDTree(tm.points_mm[tm.covered & (res.lesion_id == 0)]).query(pts)[0] > 1.2
    pairs = np.array(sorted(cKDTree(pts).query_pairs(0.4)))
    pairs = pairs[inner[pairs[:, 0]] & inner[pairs[:, 1]]]
    cross = pairs[isl[pairs[:, 0]] != isl[pairs[:, 1]]]        # same skin, different islands
    assert len(cross) >= 10
    assert dens[cross].max() > 200                               # seams inside lesions, not at rims
    slope = 600.0 / 10.0                                         # steepest cone: M per mm
    assert np.abs(dens[cross[:, 0]] - dens[cross[:, 1]]).max() <= slope * 0.4 + 1.0


def test_lesion_on_a_thin_curved_part_stays_on_its_side():
    finger = cylinder(radius_mm=6.0, height_mm=80.0, n_around=64, n_up=32)
    site = (0.0, 6.0, 0.0)                                         # on the +Y side
    res = _run(finger, 512, _points(site, d=(8.0, 8.0), padding=0))
    tm = build_texel_map(finger, (512, 512))
    pts = tm.points_mm[res.lesion_id > 0]
    assert pts.shape[0] > 50
    assert (pts[:, 1] > 0).all()                                    # none on the far side
    arc = 6.0 * np.arctan2(np.abs(pts[:, 0]), pts[:, 1])            # geodesic distance around
    assert arc.max() == pytest.approx(4.0, abs=0.6)                  # radius 4 mm along the skin


def test_nearby_seeds_share_one_grid_and_one_lesion():
    mesh = grid_plane(10, two_islands=False)
    sim = DiskSimulator()
    near = _run(mesh, 256, _points((-4.0, 0.0, 0.0), (4.0, 0.0, 0.0), d=(10.0, 10.0)), sim=sim)
    assert sim.calls == 1 and near.report["lesions"] == 1 and near.report["merged_seeds"] == 1
    _, n_parts = ndimage.label(near.lesion_id > 0)
    assert n_parts == 1 and set(np.unique(near.lesion_id)) == {0, 1}
    far = _run(mesh, 256, _points((-30.0, 0.0, 0.0), (30.0, 0.0, 0.0), d=(10.0, 10.0)))
    assert far.report["lesions"] == 2
    assert ndimage.label(far.lesion_id > 0)[1] == 2


def test_same_settings_give_bit_identical_results():
    body = makehuman_body()
    s = LesionSettings(count=12, seed=4)
    a = _run(body, 512, s)
    b = _run(body, 512, s)
    c = _run(body, 512, LesionSettings(count=12, seed=5))
    for x, y in ((a.rgb, b.rgb), (a.density, b.density), (a.lesion_id, b.lesion_id)):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a.lesion_id, c.lesion_id)


def test_sun_placement_puts_age_spots_on_exposed_skin():
    body = makehuman_body()
    res = _run(body, 1024, LesionSettings(count=30, seed=1, diameter_mm=(3.0, 20.0)))
    assert res.report["seeds_placed"] == 30 and res.report["lesions"] >= 25
    tm_pts = _texel_points(body, res.lesion_id > 0, 1024)
    w = sun_exposure(body)
    _, nearest = cKDTree(body.positions_mm).query(tm_pts)
    assert np.mean(w[nearest] > 0) > 0.95


def _texel_points(mesh, mask, size):
    tm = build_texel_map(mesh, (size, size))
    return tm.points_mm[mask & tm.covered]


def test_padding_extends_lesion_colour_beyond_island_border_only_near_lesions():
    mesh = grid_plane(10)
    base = flat_base(256)
    res = _run(mesh, 256, _points((-1.0, 0.0, 0.0), d=(20.0, 20.0), padding=6), base=base)
    tm = build_texel_map(mesh, (256, 256))
    padded = res.footprint & ~tm.covered
    assert padded.sum() > 50                                         # into the gap at the seam
    assert (res.lesion_id[padded] > 0).all()
    rows = np.flatnonzero(padded.any(axis=1))
    lesion_rows = np.flatnonzero((res.lesion_id > 0).any(axis=1) & tm.covered.any(axis=1))
    assert rows.min() >= lesion_rows.min() - 6 and rows.max() <= lesion_rows.max() + 6


def test_strength_scales_the_colour_change_and_alpha_is_kept():
    mesh = grid_plane(10)
    base = flat_base(128, channels=4)
    full = _run(mesh, 128, _points((20.0, 0.0, 0.0), d=(15.0, 15.0)), base=base)
    half = _run(mesh, 128, _points((20.0, 0.0, 0.0), d=(15.0, 15.0), strength=0.5), base=base)
    none = _run(mesh, 128, _points((20.0, 0.0, 0.0), d=(15.0, 15.0), strength=0.0), base=base)
    d_full = np.abs(full.rgb - base).max()
    assert np.abs(half.rgb - base).max() == pytest.approx(0.5 * d_full, rel=0.02)
    np.testing.assert_array_equal(none.rgb, base)
    assert not none.footprint.any() and (none.lesion_id > 0).any()
    np.testing.assert_array_equal(full.rgb[..., 3], 1.0)


def test_darkness_variation_gives_each_lesion_its_own_shade():
    mesh = grid_plane(10)
    base = flat_base(256)
    pts = ((-25.0, 20.0, 0.0), (20.0, 20.0, 0.0), (-20.0, -22.0, 0.0), (22.0, -20.0, 0.0))

    def factors(seed):
        even = _run(mesh, 256, _points(*pts, darkness_variation=0.0, seed=seed, padding=0), base=base)
        res = _run(mesh, 256, _points(*pts, darkness_variation=0.6, seed=seed, padding=0), base=base)
        again = _run(mesh, 256, _points(*pts, darkness_variation=0.6, seed=seed, padding=0), base=base)
        np.testing.assert_array_equal(res.rgb, again.rgb)                # deterministic
        np.testing.assert_array_equal(res.lesion_id, even.lesion_id)   # same lesions, other shades
        np.testing.assert_array_equal(res.density, even.density)
        outside = ~res.footprint
        np.testing.assert_array_equal(res.rgb[outside], base[outside])   # untouched elsewhere
        out = []
        for j in range(1, 5):
            sel = (even.lesion_id == j) & (np.abs(even.rgb - base).max(axis=2) > 0.02)
            ratio = (res.rgb[sel] - base[sel]) / (even.rgb[sel] - base[sel])
            assert ratio.std() < 0.01                                      # one factor per lesion
            out.append(float(ratio.mean()))
        return np.array(out)

    f0, f3 = factors(0), factors(3)
    assert (f0 >= 0.4 - 1e-3).all() and (f0 <= 1 + 1e-3).all()
    assert np.ptp(f0) > 0.05 and not np.allclose(f0, f3)                 # differ, and by seed


def test_lesion_shades_are_seeded_and_paler_for_small_lesions():
    from core.surface.pipeline import lesion_shades
    small, large = lesion_shades(np.full(4000, 3.0), 0.5, 0), lesion_shades(np.full(4000, 12.0), 0.5, 0)
    assert small.min() >= 0.5 and large.max() <= 1.0
    assert large.mean() == pytest.approx(0.75, abs=0.01)                  # U(0.5, 1)
    assert small.mean() < large.mean() - 0.05                             # small ones paler
    np.testing.assert_array_equal(lesion_shades(np.full(5, 6.0), 0.3, 7), lesion_shades(np.full(5, 6.0), 0.3, 7))
    np.testing.assert_array_equal(lesion_shades(np.full(5, 6.0), 0.0, 7), 1.0)


def test_job_reports_progress_and_cancel_changes_nothing():
    mesh = grid_plane(10)
    base = flat_base(128)
    seen = []
    texture_lesions(mesh, base, "srgb", _points((0.0, 0.0, 0.0)), progress=seen.append,
                    simulator=DiskSimulator())
    assert seen[-1] == 1.0 and all(b >= a for a, b in zip(seen, seen[1:]))
    job = LesionJob(mesh, base, "srgb", _points((0.0, 0.0, 0.0)), simulator=DiskSimulator())
    job.advance(0.0)
    job.cancel()
    assert job.advance(1.0)
    with pytest.raises(Cancelled):
        job.result()
    with pytest.raises(Cancelled):
        texture_lesions(mesh, base, "srgb", _points((0.0, 0.0, 0.0)), cancel=lambda: True,
                        simulator=DiskSimulator())
    np.testing.assert_array_equal(base, flat_base(128))


@pytest.mark.parametrize("kwargs, match", [
    (dict(count=-1), "count"), (dict(diameter_mm=(5.0, 1.0)), "diameter_mm"),
    (dict(strength=3.0), "strength"), (dict(irregularity=1.5), "irregularity"),
    (dict(placement="moon"), "placement"), (dict(placement="points"), "points_mm"),
    (dict(elements_per_mm=0.0), "elements_per_mm"), (dict(padding=100), "padding"),
    (dict(steps=0), "steps"), (dict(colour_variation=-0.1), "colour_variation"),
    (dict(darkness_variation=1.5), "darkness_variation"),
])
def test_bad_settings_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        _run(grid_plane(4), 64, LesionSettings(**kwargs))


def test_bad_images_are_named():
    mesh = grid_plane(4)
    with pytest.raises(ValueError, match="base_rgb"):
        texture_lesions(mesh, np.zeros((64, 64), np.float32), "srgb", simulator=DiskSimulator())
    with pytest.raises(ValueError, match="base_rgb"):
        texture_lesions(mesh, np.zeros((64, 64, 3), np.uint16), "srgb", simulator=DiskSimulator())
    with pytest.raises(ValueError, match="encoding"):
        texture_lesions(mesh, flat_base(64), "rec709", simulator=DiskSimulator())


# ---------------------------------------------------------------------------------------------
# with the model itself (the lentigo preset through core.simulation)

def _model(mesh, size, settings, base=None):
    base = flat_base(size) if base is None else base
    return texture_lesions(mesh, base, "srgb", settings)


def _grown_diameter_mm(mesh, size, steps):
    """Diameter (equal-area disk, M > M_d + 10 %) of one lesion grown for ``steps``."""
    one = _model(mesh, size, _points((0.0, 0.0, 0.0), d=(8.0, 8.0), steps=steps, padding=0))
    mm_per_texel = 100.0 / (0.9 * size)
    return 2 * np.sqrt(np.count_nonzero(one.density > 66.0) / np.pi) * mm_per_texel


def test_model_two_nearby_spots_grow_into_one_lesion():
    mesh = grid_plane(10, two_islands=False)
    d = _grown_diameter_mm(mesh, 512, 300)
    assert d > 3.0
    gap = 0.6 * d                                      # seeds closer than one lesion diameter
    near = _model(mesh, 512, _points((-gap / 2, 0.0, 0.0), (gap / 2, 0.0, 0.0), d=(8.0, 8.0),
                                     steps=300, padding=0))
    assert near.report["clusters"] == 1 and near.report["lesions"] == 1
    lesion = near.density > 66.0                     # +10 % of M_d (core.growth threshold)
    assert ndimage.label(lesion)[1] == 1
    tm = build_texel_map(mesh, (512, 512))
    dist = np.where(tm.covered, np.linalg.norm(tm.points_mm, axis=2), np.inf)
    mid = np.argmin(dist)                              # the texel showing the midpoint
    assert near.density.ravel()[mid] > 200.0           # pigment fills the gap between the seeds
    far = _model(mesh, 512, _points((-25.0, 0.0, 0.0), (25.0, 0.0, 0.0), d=(8.0, 8.0), steps=300, padding=0))
    assert far.report["lesions"] == 2 and ndimage.label(far.density > 66.0)[1] == 2
    assert far.density.ravel()[mid] == np.float32(60.0)
    # the per-lesion records: the merged lesion holds both seeds, the separate ones one each
    (meta,) = near.report["lesion_meta"].values()
    assert sorted(meta["seeds"]) == [0, 1] and meta["target_diameter_mm"] == [8.0, 8.0]
    assert meta["age_steps"] == 300
    # ids follow the seeds (1 + first seed held): the coalesced lesion keeps seed 0's id, so
    # an id names the same lesion at every growth stage and in every re-run
    assert set(np.unique(near.lesion_id[near.lesion_id > 0])) == {1}
    assert set(np.unique(far.lesion_id[far.lesion_id > 0])) == {1, 2}
    far_meta = far.report["lesion_meta"]
    assert sorted(m["seeds"][0] for m in far_meta.values()) == [0, 1]
    assert set(far_meta) == {str(i) for i in np.unique(far.lesion_id[far.lesion_id > 0])}


def test_model_lesions_are_deterministic_and_confined_to_footprints():
    body = makehuman_body()
    base = flat_base(1024)
    s = LesionSettings(count=6, seed=3, diameter_mm=(6.0, 12.0))
    a, b = _model(body, 1024, s, base), _model(body, 1024, s, base)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.density, b.density)
    changed = np.any(a.rgb != base, axis=2)
    assert changed.sum() > 50 and not (changed & ~a.footprint).any()
    assert (a.density[a.lesion_id == 0] == np.float32(60.0)).all()


def test_model_lesion_keeps_its_size_in_mm_when_the_object_is_scaled():
    s = _points((0.0, 0.0, 0.0), d=(12.0, 12.0), steps=250, padding=0)
    one = _model(grid_plane(10, two_islands=False), 512, s)
    big = _model(grid_plane(10, two_islands=False, scale=2.0), 512,
                 replace_points(s, ((0.0, 0.0, 0.0),)))
    a1, a2 = np.count_nonzero(one.density > 66), np.count_nonzero(big.density > 66)
    assert a1 > 300
    assert np.sqrt(a2 / a1) == pytest.approx(0.5, rel=0.08)


def replace_points(settings, pts):
    from dataclasses import replace
    return replace(settings, points_mm=pts)


def _roundness(mask):
    from skimage.measure import perimeter
    return perimeter(mask) ** 2 / (4 * np.pi * mask.sum())


def test_irregularity_roughens_the_border():
    mesh = grid_plane(10, two_islands=False)
    kw = dict(d=(15.0, 15.0), padding=0, seed=1)
    regular = _model(mesh, 512, _points((0.0, 0.0, 0.0), irregularity=0.0, **kw))
    rough = _model(mesh, 512, _points((0.0, 0.0, 0.0), irregularity=1.0, **kw))
    assert _roundness(rough.density > 66) > _roundness(regular.density > 66) + 0.2


def test_colour_variation_varies_the_shade_inside_a_lesion():
    mesh = grid_plane(10, two_islands=False)
    spread = []
    for cv in (0.0, 1.0):
        s = 0.0
        for seed in (1, 2, 3):            # one lesion's ratio is noisy (1.03–1.20 over seeds 1–4)
            res = _model(mesh, 512, _points((0.0, 0.0, 0.0), colour_variation=cv, d=(15.0, 15.0),
                                            padding=0, seed=seed))
            inner = ndimage.binary_erosion(res.density > 66, iterations=6)   # away from the border
            assert inner.sum() > 300
            s += res.rgb[..., 0][inner].std()
        spread.append(s)
    # lentigo is variegated even with a constant G_f (its L_f field, core/model/presets/
    # lentigo.json), so the G_f spread adds to a shade variation that is already there
    assert spread[1] > 1.15 * spread[0]


def test_preset_by_name_or_json_path_and_unknown_preset_is_named(tmp_path):
    import json
    from pathlib import Path
    import core
    src = Path(core.__file__).parent / "model" / "presets" / "lentigo.json"
    custom = tmp_path / "my_spot.json"
    data = json.loads(src.read_text())
    data["name"] = "my_spot"
    custom.write_text(json.dumps(data))
    mesh = grid_plane(6)
    a = _model(mesh, 128, _points((10.0, 0.0, 0.0), d=(8.0, 8.0), steps=100, preset="lentigo"))
    b = _model(mesh, 128, _points((10.0, 0.0, 0.0), d=(8.0, 8.0), steps=100, preset=str(custom)))
    np.testing.assert_array_equal(a.density, b.density)
    with pytest.raises(ValueError, match="preset"):
        _model(mesh, 128, _points((10.0, 0.0, 0.0), preset="no-such-preset"))


def test_model_job_runs_in_slices_and_cancel_mid_simulation_returns_nothing():
    mesh = grid_plane(10, two_islands=False)
    base = flat_base(256)
    s = _points((-20.0, 0.0, 0.0), (20.0, 0.0, 0.0), d=(15.0, 15.0), steps=400)
    job = LesionJob(mesh, base, "srgb", s)
    seen = []
    while not job.advance(0.0) and len(seen) < 6:                  # smallest slices
        seen.append(job.progress)
    assert len(seen) == 6 and 0.0 < seen[-1] < 0.95                 # stopped mid-way
    assert all(b >= a for a, b in zip(seen, seen[1:]))
    job.cancel()
    assert job.advance(1.0) and job.cancelled
    with pytest.raises(Cancelled):
        job.result()
    np.testing.assert_array_equal(base, flat_base(256))
    whole = LesionJob(mesh, base, "srgb", s)
    while not whole.advance(0.05):
        pass
    assert whole.progress == 1.0 and whole.result().report["lesions"] == 2


def test_sun_placement_on_a_part_mesh_falls_back_to_orientation_with_a_warning():
    res = _run(grid_plane(10), 128, LesionSettings(count=3, diameter_mm=(5.0, 5.0)))
    assert res.report["seeds_placed"] == 3
    assert any("orientation" in w for w in res.report["warnings"])


@pytest.mark.parametrize("diameter", [4.0, 12.0, 25.0])
def test_model_lesion_grows_to_the_requested_diameter_in_mm(diameter):
    # steps come from the preset's growth calibration at the chosen element scale
    mesh = grid_plane(10, two_islands=False)
    res = _model(mesh, 1024, _points((0.0, 0.0, 0.0), d=(diameter, diameter), padding=0))
    mm_per_texel = 100.0 / (0.9 * 1024)
    measured = 2 * np.sqrt(np.count_nonzero(res.density > 66.0) / np.pi) * mm_per_texel
    assert measured == pytest.approx(diameter, rel=0.15)
    assert not res.report["warnings"]


def test_model_white_spots_lighten_the_skin_and_lower_M():
    mesh = grid_plane(10, two_islands=False)
    base = flat_base(256)
    res = _model(mesh, 256, _points((0.0, 0.0, 0.0), d=(10.0, 10.0), preset="igh", steps=300), base)
    spot = res.lesion_id > 0
    assert spot.sum() > 30
    assert res.density[spot].min() < 0.5 * 60 and res.density.max() <= 60.0
    assert (res.rgb[res.footprint].mean(0)[:3] > base[res.footprint].mean(0)).all()   # lighter


def test_auto_body_region_uses_face_density_on_the_head():
    body = makehuman_body()
    p = body.positions_mm
    nose = p[np.argmin(p[:, 1] + 1e3 * (p[:, 2] < 700))]
    hand = p[np.argmin(p[:, 0])] + np.array([40.0, 0.0, 40.0])
    res = _run(body, 512, LesionSettings(placement="points", points_mm=(tuple(nose), tuple(hand)),
                                         body_region="auto"))
    assert res.report["elements_per_mm"] == [12.0, pytest.approx(14.663, abs=1e-3)]
    with pytest.raises(ValueError, match="body_region"):
        _run(body, 64, LesionSettings(body_region="elbowpit"))


def test_model_lesion_across_a_seam_has_no_step_at_the_seam():
    mesh = grid_plane(10)                      # seam at x = 0
    res = _model(mesh, 512, _points((0.0, 5.0, 0.0), d=(20.0, 20.0), padding=0))
    tm = build_texel_map(mesh, (512, 512))
    lesion = (res.density > 60) & tm.covered
    pts, isl, dens = tm.points_mm[lesion], tm.island[lesion], res.density[lesion]
    assert set(np.unique(isl)) == {0, 1}
    pairs = np.array(sorted(cKDTree(pts).query_pairs(0.5)))
    dist = np.linalg.norm(pts[pairs[:, 0]] - pts[pairs[:, 1]], axis=1)
    cross = isl[pairs[:, 0]] != isl[pairs[:, 1]]               # same skin, two islands
    step = np.abs(dens[pairs[:, 0]] - dens[pairs[:, 1]])
    assert cross.sum() > 100
    # across the seam M changes no more than between texels as far apart inside one island
    assert step[cross].mean() <= 1.2 * step[~cross & (dist > 0.4)].mean()


def test_model_lesion_keeps_its_size_in_mm_when_the_texture_resolution_doubles():
    mesh = grid_plane(10, two_islands=False)
    s = _points((0.0, 0.0, 0.0), d=(12.0, 12.0), padding=0)
    lo, hi = _model(mesh, 256, s), _model(mesh, 512, s)
    a_lo, a_hi = np.count_nonzero(lo.density > 66), np.count_nonzero(hi.density > 66)
    assert a_lo > 100
    assert np.sqrt(a_hi / a_lo) == pytest.approx(2.0, rel=0.06)


@pytest.mark.parametrize("irregularity, colour_variation", [(0.0, None), (1.0, None), (None, 0.0), (None, 1.0)])
def test_model_lesion_size_holds_when_shape_controls_change(irregularity, colour_variation):
    # the calibration is for the preset's own fields; the run stops at the size (snapshots)
    # or runs on until it is reached
    mesh = grid_plane(10, two_islands=False)
    res = _model(mesh, 1024, _points((0.0, 0.0, 0.0), d=(12.0, 12.0), padding=0,
                                     irregularity=irregularity, colour_variation=colour_variation))
    mm_per_texel = 100.0 / (0.9 * 1024)
    measured = 2 * np.sqrt(np.count_nonzero(res.density > 66.0) / np.pi) * mm_per_texel
    assert measured == pytest.approx(12.0, rel=0.15)
    assert not res.report["warnings"]


# --- lesions fade over the lips and nails ---------------------------------------------------
# Seeds never land on the lips or fingertips (test_lesion_placement), but a spot seeded next to
# them must not spread onto them either. To compare runs with and without the exclusion on the
# *same* seed, sun placement's random draw is replaced by one fixed site next to the region.
# The excluded texels are found independently: the lips from the coordinate boxes and the
# nails from MakeHuman's tip joints used in test_lesion_placement, and, for the blend, texels
# of triangles whose corners are all fully excluded / all untouched by lips_and_nails.

FINGER_SEED = (473.2, -298.9, 144.2)   # left middle finger, 15 mm from its tip joint (sun weight 0.2)
LIP_SEED = (0.0, -155.8, 677.2)        # philtrum, 5 mm above the upper vermilion
SIZE = 2048


@pytest.fixture(scope="module")
def body_texels():
    from core.surface.placement import lips_and_nails
    body = makehuman_body()
    tm = build_texel_map(body, (SIZE, SIZE))
    ex = lips_and_nails(body)
    corners = ex[body.triangles[np.maximum(tm.triangle, 0)]]         # (H, W, 3)
    full = tm.covered & (corners == 1.0).all(axis=2)
    clear = tm.covered & (corners == 0.0).all(axis=2)
    return body, tm, full, clear


def _fixed_sun_site(monkeypatch, point):
    import core.surface.placement as pl
    monkeypatch.setattr(pl, "sample_sites",
                        lambda mesh, w, count, **kw: pl.sites_from_points(mesh, [point]))


def _landmark_texels(tm, which):
    from tests.core.surface.meshes import makehuman_joints
    p = tm.points_mm
    if which == "finger":                     # within 8 mm of the middle fingertip joint
        return tm.covered & (np.linalg.norm(p - makehuman_joints()["l-finger-3-4"], axis=2) < 8.0)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]  # upper vermilion (test_lesion_placement's box)
    return tm.covered & (y < -150) & (np.abs(x) <= 5) & (z >= 662) & (z <= 669)


@pytest.mark.parametrize("seed_point, which", [(FINGER_SEED, "finger"), (LIP_SEED, "lips")])
def test_a_spot_next_to_the_nails_or_lips_fades_to_nothing_over_them(monkeypatch, body_texels,
                                                                     seed_point, which):
    body, tm, full, clear = body_texels
    base = flat_base(SIZE)
    base[..., 1] += np.linspace(0, 0.1, SIZE, dtype=np.float32)[None, :]
    keep = base.copy()
    _fixed_sun_site(monkeypatch, seed_point)
    st = dict(count=1, diameter_mm=(20.0, 20.0))
    on = _run(body, SIZE, LesionSettings(**st), base=base)
    off = _run(body, SIZE, LesionSettings(exclude_lips_nails=False, **st), base=base)
    np.testing.assert_array_equal(base, keep)                         # input untouched
    near = np.linalg.norm(tm.points_mm - np.asarray(seed_point), axis=2) < 12.0
    region = full & near
    landmark = _landmark_texels(tm, which)
    # without the exclusion the spot reaches well into the lips / the nail (the stand-in's
    # disk is drawn to its front, 0.2 mm short of its +0.1 % rim: 14 texels on the fingertip)
    for sel in (region, landmark):
        assert np.count_nonzero(off.density[sel] > 100.0) > 10
        assert np.count_nonzero(np.any(off.rgb[sel] != base[sel], axis=1)) > 10
    # with it: where lips_and_nails is 1, no colour change, healthy M and no lesion id
    np.testing.assert_array_equal(on.rgb[region], base[region])
    assert (on.density[region] == np.float32(60.0)).all()
    assert (on.lesion_id[region] == 0).all() and not on.footprint[region].any()
    # on the independently found lips / fingertip (a few texels there are in the rule's blend
    # zone, excluded to > 98 %): under 1 % of the change without the exclusion
    assert (on.density[landmark] - 60.0 <= 0.01 * (off.density[landmark] - 60.0) + 1e-4).all()
    assert (np.abs(on.rgb[landmark] - base[landmark]).sum(1)
            <= 0.01 * np.abs(off.rgb[landmark] - base[landmark]).sum(1) + 1e-6).all()
    # on skin the exclusion does not touch, the spot is bit for bit the one without it
    assert np.count_nonzero(clear & (off.density > 100.0)) > 50
    for a, b in ((on.rgb, off.rgb), (on.density, off.density), (on.lesion_id, off.lesion_id)):
        np.testing.assert_array_equal(a[clear], b[clear])
    # in between it fades: colour change and M deviation shrink together, not cut off
    blend = tm.covered & ~full & ~clear & (off.density > 100.0)
    dev_on, dev_off = on.density[blend] - 60.0, off.density[blend] - 60.0
    assert blend.sum() > 10
    assert (dev_on <= dev_off + 1e-3).all()
    assert np.count_nonzero((dev_on > 1.0) & (dev_on < 0.9 * dev_off)) > 5
    d_on = np.abs(on.rgb[blend] - base[blend]).sum(axis=1)
    d_off = np.abs(off.rgb[blend] - base[blend]).sum(axis=1)
    assert (d_on <= d_off + 1e-5).all()


def test_given_points_are_not_faded_over_the_nails(monkeypatch, body_texels):
    """Placement other than sun keeps the whole spot: a point the user put there is meant."""
    body, tm, full, _ = body_texels
    _fixed_sun_site(monkeypatch, FINGER_SEED)
    points = _run(body, SIZE, _points(FINGER_SEED, d=(20.0, 20.0)))
    off = _run(body, SIZE, LesionSettings(count=1, exclude_lips_nails=False, diameter_mm=(20.0, 20.0)))
    assert np.count_nonzero(full & (points.density > 100.0)) > 20
    for a, b in ((points.rgb, off.rgb), (points.density, off.density)):
        np.testing.assert_array_equal(a, b)


# --- several texture targets from one placement and one simulation ------------------------

def _two_targets(mesh, size=256):
    """The plane's halves as two targets (two materials, or two UDIM tiles whose UVs were
    shifted into 0–1): each half's UVs stretched over its own texture of 2·size × size
    texels, so texels stay square (0.217 mm at size 256)."""
    from core.surface.pipeline import TextureTarget
    right = mesh.tri_uvs[:, :, 0].mean(axis=1) > 0.5
    out = []
    for name, sel, u0 in (("left", ~right, 0.05), ("right", right, 0.55)):
        uv = mesh.tri_uvs[sel].copy()
        uv[..., 0] = 0.05 + (uv[..., 0] - u0) / 0.4 * 0.9
        img = np.empty((2 * size, size, 3), np.float32)
        img[:] = (0.8, 0.6, 0.5)
        out.append(TextureTarget(img, "srgb", np.flatnonzero(sel), uv, name))
    return out


def _target_texels(mesh, target):
    half = MeshArrays(mesh.positions_mm, mesh.triangles[target.triangles], target.tri_uvs)
    return build_texel_map(half, target.base_rgb.shape[:2])


def test_a_lesion_across_two_targets_continues_in_both():
    from core.surface.pipeline import texture_lesions_targets
    mesh = grid_plane(10)                          # halves meet at x = 0
    targets = _two_targets(mesh)
    st = _points((0.0, 5.0, 0.0), (-30.0, -30.0, 0.0), d=(30.0, 30.0), padding=0)
    sim = DiskSimulator("cone")
    left, right = texture_lesions_targets(mesh, targets, st, simulator=sim)
    assert sim.calls == 2                                       # simulated once, not per target
    assert (left.name, right.name) == ("left", "right")
    tl, tr = (_target_texels(mesh, t) for t in targets)
    assert set(np.unique(left.lesion_id)) == {0, 1, 2} and set(np.unique(right.lesion_id)) == {0, 1}
    # a cone has no melanocyte front: it is drawn to where it falls to FRONT_LEVEL of its local
    # plateau, here the floor of FRONT_FLOOR × its peak (core.surface.resample.front_fields),
    # with a one-texel step there: r = 15 mm · (1 − 0.4 · 0.35) = 12.9 mm
    r_drawn = 15.0 * (1.0 - FRONT_LEVEL * FRONT_FLOOR)
    # the drawn border crosses the targets' border at the same skin points on both sides
    yl = tl.points_mm[(left.lesion_id == 1) & tl.covered & (tl.points_mm[..., 0] > -0.5)][:, 1]
    yr = tr.points_mm[(right.lesion_id == 1) & tr.covered & (tr.points_mm[..., 0] < 0.5)][:, 1]
    assert abs(yl.max() - yr.max()) < 0.5 and abs(yl.min() - yr.min()) < 0.5
    assert yl.max() - yl.min() > 2 * r_drawn - 1.0
    # inside it, the same skin on both sides of the border: same M (within a cone's slope over
    # the texel distance) and the same lesion id
    in_l = np.hypot(tl.points_mm[..., 0], tl.points_mm[..., 1] - 5.0) < r_drawn - 1.0
    in_r = np.hypot(tr.points_mm[..., 0], tr.points_mm[..., 1] - 5.0) < r_drawn - 1.0
    near_l = (left.lesion_id > 0) & tl.covered & (tl.points_mm[..., 0] > -1.0) & in_l
    near_r = (right.lesion_id > 0) & tr.covered & (tr.points_mm[..., 0] < 1.0) & in_r
    dist, j = cKDTree(tr.points_mm[near_r]).query(tl.points_mm[near_l])
    close = dist < 0.35                          # texel centres 0.30 mm apart across the border
    assert close.sum() > 50
    dl, dr = left.density[near_l][close], right.density[near_r][j[close]]
    slope = 600.0 / 15.0                                         # cone: M per mm
    assert np.abs(dl - dr).max() <= slope * 0.35 + 1.0
    assert (left.lesion_id[near_l][close] == right.lesion_id[near_r][j[close]]).all()
    assert dl.max() > 60 + 0.8 * 600                             # the peak sits on the border
    # together the two textures show the two cones' disks whole, once
    texel_mm2 = (50.0 / (0.9 * 256)) ** 2
    area = sum(np.count_nonzero((r.density > 66.0) & t.covered)
               for r, t in ((left, tl), (right, tr))) * texel_mm2
    assert area == pytest.approx(2 * np.pi * r_drawn ** 2, rel=0.03)
    # one M_max and one set of lesions for the run
    assert left.report["M_max"] == right.report["M_max"] and left.report["targets"] == 2
    assert left.report["lesions"] == 2 and right.report["lesions"] == 1


def test_targets_colour_the_border_alike_where_separate_runs_would_not():
    """Compositing each half on its own would normalise by its own M_max (the right half
    sees the cone only from 3 mm off its peak); one run shares it."""
    from core.surface.pipeline import texture_lesions_targets
    mesh = grid_plane(10)
    targets = _two_targets(mesh)
    st = _points((-3.0, 20.0, 0.0), d=(20.0, 20.0), padding=0)
    left, right = texture_lesions_targets(mesh, targets, st, simulator=DiskSimulator("cone"))
    assert right.density.max() < left.density.max() - 100              # its peak is on the left
    tl, tr = (_target_texels(mesh, t) for t in targets)
    # away from the cone's drawn border (a one-texel step, 10 mm · (1 − 0.4 · 0.35) out; see
    # test_a_lesion_across_two_targets_continues_in_both)
    r_in = 10.0 * (1.0 - FRONT_LEVEL * FRONT_FLOOR) - 1.0
    in_l = np.hypot(tl.points_mm[..., 0] + 3.0, tl.points_mm[..., 1] - 20.0) < r_in
    in_r = np.hypot(tr.points_mm[..., 0] + 3.0, tr.points_mm[..., 1] - 20.0) < r_in
    near_l = (left.lesion_id == 1) & tl.covered & (tl.points_mm[..., 0] > -1.0) & in_l
    near_r = (right.lesion_id == 1) & tr.covered & (tr.points_mm[..., 0] < 1.0) & in_r
    dist, j = cKDTree(tr.points_mm[near_r]).query(tl.points_mm[near_l])
    close = dist < 0.35
    assert close.sum() > 10
    cl = left.rgb[near_l][close]
    cr = right.rgb[near_r][j[close]]
    assert np.abs(cl - cr).max() < 0.03               # one colour across the border (0.3 mm apart)
    (l1,) = texture_lesions_targets(mesh, targets[:1], st, simulator=DiskSimulator("cone"))
    (r1,) = texture_lesions_targets(mesh, targets[1:], st, simulator=DiskSimulator("cone"))
    assert np.abs(l1.rgb[near_l][close] - r1.rgb[near_r][j[close]]).max() > 0.08   # a visible step


def test_one_target_is_the_single_texture_run_bit_for_bit():
    from core.surface.pipeline import TextureTarget, texture_lesions_targets
    body = makehuman_body()
    s = LesionSettings(count=8, seed=4)
    one = _run(body, 256, s)
    (same,) = texture_lesions_targets(body, [TextureTarget(flat_base(256), "srgb")], s,
                                      simulator=DiskSimulator())
    for name in ("rgb", "density", "lesion_id", "footprint"):
        np.testing.assert_array_equal(one.maps[name], same.maps[name])


def test_udim_tiles_give_the_single_texture_run_split_in_two_bit_for_bit():
    """The plane's right island moved to UDIM tile 1002 (same local UVs): the two tiles'
    textures are the one-texture run's texture, cut at u = 0.5."""
    from core.surface.pipeline import TextureTarget, texture_lesions_targets
    from core.surface.texels import udim_tiles
    mesh = grid_plane(10)
    uv = mesh.tri_uvs.astype(np.float64).copy()
    right = uv[:, :, 0].mean(axis=1) > 0.5
    uv[right, :, 0] += 1.0                                       # u in [1.55, 1.95]: tile 1002
    tiles = udim_tiles(uv)
    assert list(tiles) == [1001, 1002]
    targets = [TextureTarget(flat_base(256), "srgb", tris, t_uv, str(n))
               for n, (tris, t_uv) in tiles.items()]
    st = _points((0.0, 5.0, 0.0), (30.0, -30.0, 0.0), (-20.0, 30.0, 0.0), d=(12.0, 30.0), padding=0)
    one = _run(mesh, 256, st, sim=DiskSimulator("cone"))
    t1001, t1002 = texture_lesions_targets(mesh, targets, st, simulator=DiskSimulator("cone"))
    assert (t1001.name, t1002.name) == ("1001", "1002")
    for name in ("rgb", "density", "lesion_id", "footprint"):
        cut = np.concatenate([t1001.maps[name][:, :128], t1002.maps[name][:, 128:]], axis=1)
        np.testing.assert_array_equal(cut, one.maps[name])
    assert (t1001.lesion_id[:, 128:] == 0).all() and (t1002.lesion_id[:, :128] == 0).all()


def test_the_imports_done_ahead_cover_every_scipy_module_the_stages_import():
    """``import_dependencies`` (the add-on runs it while Blender decodes the pixels) must name
    what the stages import on first use, or a session's first click waits for the rest."""
    import ast
    import pathlib
    import sys

    from core.surface.pipeline import DEPENDENCIES, import_dependencies

    root = pathlib.Path(__file__).resolve().parents[3] / "core"
    used = set()
    for sub in ("surface", "model", "render", "io"):
        for path in (root / sub).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("scipy"):
                    used.update(f"scipy.{a.name}" if node.module == "scipy" else node.module
                                for a in node.names)
                elif isinstance(node, ast.Import):
                    used.update(a.name for a in node.names if a.name.startswith("scipy"))
    assert used, "no scipy imports found: the scan is broken"
    missing = sorted(m for m in used if not any(d == m or d.startswith(m + ".") for d in DEPENDENCIES))
    assert not missing, f"add {missing} to core.surface.pipeline.DEPENDENCIES"
    import_dependencies()
    assert all(d in sys.modules for d in DEPENDENCIES)
