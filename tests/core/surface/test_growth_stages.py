"""Growth stages from one simulation (issue 14, part A; thesis §4.4 growth over time).

A bake of N stages simulates every cluster once (``TargetsJob(stages=...)``): stage k shows
each lesion where the growth calibration puts k/N of its diameter, its last stage is the still
of the same settings, byte for byte, and recording the stages changes no simulated value.
"""
import numpy as np
import pytest

from core.model.growth import lesion_mask
from core.surface.pipeline import LesionJob, LesionSettings, TargetsJob, TextureTarget, texture_lesions
from core.surface.simulate import ClusterRun, PresetSimulator, check_stages
from core.surface.pipeline import cluster, place
from tests.core.surface.meshes import DiskSimulator, flat_base, grid_plane


def _points(*pts, d=(10.0, 10.0), **kw):
    return LesionSettings(placement="points", points_mm=tuple(pts), diameter_mm=d, **kw)


def _bake(mesh, size, settings, stages, sim=None):
    job = LesionJob(mesh, flat_base(size), "srgb", settings, simulator=sim,
                    stages=[k / stages for k in range(1, stages + 1)])
    while not job.advance(0.05):
        pass
    return [r[0] for r in job.stage_results()]


def _area_mm2(res, size):
    mm_per_texel = 100.0 / (0.9 * size)
    return np.count_nonzero(res.density > 66.0) * mm_per_texel ** 2


def test_last_stage_is_the_still_and_stages_grow_in_diameter_as_asked():
    mesh = grid_plane(10, two_islands=False)
    s = _points((-20.0, 0.0, 0.0), (20.0, 10.0, 0.0), d=(8.0, 14.0), padding=0)
    stages = _bake(mesh, 512, s, 4)
    still = texture_lesions(mesh, flat_base(512), "srgb", s)
    assert len(stages) == 4
    np.testing.assert_array_equal(stages[-1].rgb, still.rgb)
    np.testing.assert_array_equal(stages[-1].density, still.density)
    np.testing.assert_array_equal(stages[-1].lesion_id, still.lesion_id)
    assert stages[-1].report["steps"] == still.report["steps"]
    # growth: area and steps increase stage by stage; ids stay those of the still
    areas = [_area_mm2(r, 512) for r in stages]
    assert all(a < b for a, b in zip(areas, areas[1:])), areas
    steps = np.array([r.report["steps"] for r in stages])
    assert (np.diff(steps, axis=0) > 0).all(), steps
    for r in stages:
        ids = set(np.unique(r.lesion_id[r.lesion_id > 0]).tolist())
        assert ids <= {1, 2} and ids
        assert r.report["stages"] == 4
    # stage k of N: each lesion at about k/N of its final equal-area diameter
    d_final = np.sqrt(areas[-1])
    for k, a in enumerate(areas[:-1], start=1):
        assert np.sqrt(a) / d_final == pytest.approx(k / 4, abs=0.12), (k, areas)


def test_recording_stages_changes_no_simulated_value():
    mesh = grid_plane(10, two_islands=False)
    st = _points((0.0, 0.0, 0.0), d=(9.0, 9.0)).validate()
    sim = PresetSimulator(st)
    (cl,) = cluster(place(mesh, st), st, sim)
    plain, staged = ClusterRun(cl, sim, st), ClusterRun(cl, sim, st, (0.25, 0.5, 1.0))
    for run, chunk in ((plain, 1.0), (staged, 0.0)):     # also another chunking
        while not run.advance(chunk):
            pass
    a, b = plain.result(), staged.result()
    np.testing.assert_array_equal(a.M, b.M)
    assert a.steps == b.steps and a.stages is None
    assert [s.steps for s in b.stages] == sorted(s.steps for s in b.stages)
    assert b.stages[-1].M is b.M
    # each stage's record is the state of the run at that step: its lesion is smaller
    sizes = [np.count_nonzero(lesion_mask(s.M, sim.kind, sim.M_d)) for s in b.stages]
    assert sizes[0] < sizes[1] < sizes[2]
    assert abs(b.stages[0].steps - staged.stage_steps(b.steps)[0]) <= 2


def test_explicit_steps_give_stages_at_k_over_n_of_the_steps():
    mesh = grid_plane(10, two_islands=False)
    stages = _bake(mesh, 256, _points((0.0, 0.0, 0.0), steps=200, padding=0), 4)
    got = [r.report["steps"][0] for r in stages]
    assert got[-1] == 200
    assert all(abs(g - 50 * k) <= 2 for g, k in zip(got, (1, 2, 3, 4))), got


def test_a_stand_in_simulator_without_history_gives_the_final_grid_at_every_stage():
    mesh = grid_plane(10, two_islands=False)
    stages = _bake(mesh, 256, _points((0.0, 0.0, 0.0)), 3, sim=DiskSimulator())
    for r in stages:
        np.testing.assert_array_equal(r.density, stages[-1].density)


@pytest.mark.parametrize("bad", [(0.5,), (0.5, 0.25, 1.0), (0.0, 1.0), (0.5, 1.5)])
def test_bad_stages_are_named(bad):
    with pytest.raises(ValueError, match="stages"):
        check_stages(bad)
    with pytest.raises(ValueError, match="stages"):
        TargetsJob(grid_plane(4), [TextureTarget(flat_base(64), "srgb")], stages=bad)


def test_resampling_stages_together_gives_each_grid_what_resample_gives_it():
    from core.surface.pipeline import resample, resample_stages
    from core.surface.resample import SurfaceGeometry, SurfaceIndex

    mesh = grid_plane(10, two_islands=False)
    st = _points((0.0, 0.0, 0.0), d=(9.0, 9.0)).validate()
    sim = PresetSimulator(st)
    (cl,) = cluster(place(mesh, st), st, sim)
    run = ClusterRun(cl, sim, st, (0.5, 1.0))
    while not run.advance(1.0):
        pass
    geo = SurfaceGeometry.build(mesh, (256, 256), None, None, SurfaceIndex.build(mesh))
    together = resample_stages([geo], cl, run.result().stages, sim.M_d, st)
    for sc, rc in zip(run.result().stages, together):
        alone = resample([geo], cl, sc, sim.M_d, st)
        np.testing.assert_array_equal(alone.field.dev, rc.field.dev)
        for a, b in zip(alone.texels, rc.texels):
            np.testing.assert_array_equal(a.flat, b.flat)
            np.testing.assert_array_equal(a.mval, b.mval)
            np.testing.assert_array_equal(a.local_id, b.local_id)
    assert together[0].texels[0].flat.size < together[1].texels[0].flat.size
