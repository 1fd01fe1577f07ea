"""Stage 4: a cluster's grid sampled at the texels of its patch, through 3-D (thesis §5.2)."""
import numpy as np
import pytest

from core.surface.clusters import plan_clusters
from core.surface.placement import sites_from_points
from core.surface.resample import (SurfaceGeometry, SurfaceIndex, merge_clusters, patch_field,
                                   patch_texels, resample_cluster)
from core.surface.settings import LesionSettings
from tests.core.surface.meshes import DiskSimulator, grid_plane


def _one_cluster(mesh, point, d=20.0):
    sites = sites_from_points(mesh, [point])
    sim = DiskSimulator()
    (cl,) = plan_clusters(sites, np.array([d]), np.array([14.0]), LesionSettings(), sim)
    return cl, sim.field(cl.spec)


def test_a_target_sees_only_its_own_triangles():
    mesh = grid_plane(10)                       # left half u < 0.45, right half u > 0.55
    right = np.flatnonzero(mesh.tri_uvs[:, :, 0].mean(axis=1) > 0.5)
    index = SurfaceIndex.build(mesh)
    whole = SurfaceGeometry.build(mesh, (256, 256), index=index)
    half = SurfaceGeometry.build(mesh, (256, 256), triangles=right, index=index)
    win = (0, 256, 0, 256)
    assert set(half.triangles_in_window(win)) == set(right)
    assert len(whole.triangles_in_window(win)) == len(mesh.triangles)
    cl, M = _one_cluster(mesh, (0.0, 0.0, 0.0))              # on the seam
    t_all = patch_texels(whole, cl, 0.3)
    t_half = patch_texels(half, cl, 0.3)
    assert 0 < t_half.flat.size < t_all.flat.size
    assert (t_half.points_mm[:, 0] >= -1e-9).all()           # only the right half's skin
    assert np.isin(t_half.triangle, right).all()
    # same UVs: the target's texels are the whole run's texels on its triangles, same M
    fld, (s_all, s_half) = resample_cluster([whole, half], cl, M, 60.0, 0.3)
    on_right = np.isin(s_all.flat, s_half.flat)
    np.testing.assert_array_equal(s_all.flat[on_right], s_half.flat)
    np.testing.assert_array_equal(s_all.mval[on_right], s_half.mval)


def test_target_uvs_are_checked():
    mesh = grid_plane(4)
    with pytest.raises(ValueError, match="tri_uvs"):
        SurfaceGeometry.build(mesh, (64, 64), triangles=[0, 1], tri_uvs=mesh.tri_uvs[:2] + 1.0)
    with pytest.raises(ValueError, match="tri_uvs"):
        SurfaceGeometry.build(mesh, (64, 64), triangles=[0, 1], tri_uvs=mesh.tri_uvs[:3])
    with pytest.raises(ValueError, match="triangles"):
        SurfaceGeometry.build(mesh, (64, 64), triangles=[len(mesh.triangles)])


def test_patch_field_measures_regions_and_flags_a_lesion_cut_by_the_rim():
    mesh = grid_plane(10, two_islands=False)
    cl, M = _one_cluster(mesh, (0.0, 0.0, 0.0), d=20.0)
    fld = patch_field(cl, M, 60.0, mm_per_texel=0.01)          # fine texels: no prefilter
    assert not fld.clipped
    assert fld.region_mm[1] == pytest.approx(20.0, rel=0.05)    # the disk's own diameter
    assert np.array_equal(np.unique(fld.labels), [1])           # every element labelled
    wide = np.full_like(M, 660.0)                                # a lesion filling the grid
    assert patch_field(cl, wide, 60.0, 0.01).clipped
    coarse = patch_field(cl, M, 60.0, mm_per_texel=2.0)         # texels of 6 elements: smoothed
    rim = lambda f: np.abs(np.diff(f.dev, axis=1)).max()        # steepest step between elements
    assert rim(coarse) < 0.5 * rim(fld)


def test_where_patches_overlap_the_stronger_deviation_wins():
    flat, mval, ids = merge_clusters(
        [np.array([5, 7, 9]), np.array([7, 9, 11])],
        [np.array([100.0, 70.0, 30.0], np.float32), np.array([90.0, 20.0, 61.0], np.float32)],
        [np.array([1, 1, 1], np.int32), np.array([2, 2, 2], np.int32)], 60.0)
    np.testing.assert_array_equal(flat, [5, 7, 9, 11])
    np.testing.assert_array_equal(mval, [100.0, 90.0, 20.0, 61.0])
    np.testing.assert_array_equal(ids, [1, 2, 2, 2])


def test_the_border_is_drawn_at_the_front_one_texel_wide_and_the_inside_kept():
    # a lesion whose M rises over ~5 elements (halo and accumulation ramp, σ = 2 elements)
    from scipy import ndimage as ndi
    from core.surface.resample import FRONT_FILL, FRONT_LEVEL, FRONT_RAMP, front_fields, front_transfer
    from core.validation.appearance import edge_ramp
    y, x = np.mgrid[:120, :120] - 59.5
    r = np.hypot(y, x)
    shade = 1.0 + 0.25 * np.sin(x / 4.0)                       # variegated inside
    dev = ndi.gaussian_filter((r < 30).astype(float), 2.0) * 600.0 * shade
    labels = (dev > 1.2).astype(int)
    P, front, slope, depth = front_fields(dev.astype(np.float32), labels)
    out = front_transfer(np.abs(dev), P, front, slope, depth)          # texels = elements
    assert edge_ramp(dev) > 4.5
    assert edge_ramp(out) < 1.6                                  # one texel, anti-aliased
    inside = depth >= 1.0 + FRONT_RAMP
    np.testing.assert_allclose(out[inside], dev[inside], rtol=1e-6)   # M as simulated deeper in
    assert (out[r > 36] == 0).all()                              # no halo
    # the outline is the level set at FRONT_LEVEL of the local plateau
    ref = (front >= FRONT_LEVEL).sum()
    assert (out > 0.5 * FRONT_FILL * P).sum() == pytest.approx(ref, rel=0.03)


def test_a_sharp_patch_field_gives_texels_no_halo():
    mesh = grid_plane(10, two_islands=False)
    cl, M = _one_cluster(mesh, (0.0, 0.0, 0.0), d=20.0)
    from scipy import ndimage as ndi
    soft = 60.0 + ndi.gaussian_filter(M - 60.0, 4.0)
    geo = SurfaceGeometry.build(mesh, (256, 256))
    t = patch_texels(geo, cl, 0.3)
    from core.surface.resample import sample_patch
    sharp = sample_patch(geo, cl, patch_field(cl, soft, 60.0, 0.05), t, 60.0)
    plain = sample_patch(geo, cl, patch_field(cl, soft, 60.0, 0.05, sharp=False), t, 60.0)
    assert 0 < sharp.flat.size < plain.flat.size                 # the halo's texels are healthy
    big = plain.mval - 60.0 > 0.9 * (plain.mval.max() - 60.0)
    assert np.isin(plain.flat[big], sharp.flat).all()            # the core stays lesion
