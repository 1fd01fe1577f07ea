"""Stage 3: shape controls on the random functions, the stop rule and a cluster's run."""
import numpy as np
import pytest

from core.model.presets import load_preset
from core.surface.clusters import Cluster
from core.surface.settings import LesionSettings, PatchSpec
from core.surface.simulate import (ClusterRun, PresetSimulator, SizeStop, colour_variation_term, irregularity_term,
                                   simulate_cluster)

MM_PER_EL = 0.1          # element scale 1.4 at 14 el/mm


def _disk(n, radius_el, M_d=60.0, centre=None):
    c = (n - 1) / 2.0 if centre is None else centre
    yy, xx = np.mgrid[0:n, 0:n]
    return np.where(np.hypot(yy - c, xx - c) <= radius_el, M_d + 500.0, M_d).astype(np.float32)


def _cluster(diameters, n=121):
    c = (n - 1) / 2.0
    spec = PatchSpec((n, n), 1.4, 14.0, np.full((len(diameters), 2), c), np.asarray(diameters, float),
                     100, 0, 60.0)
    z = np.zeros(3)
    return Cluster(np.arange(len(diameters)), z, np.array([0, 0, 1.0]), np.array([1.0, 0, 0]),
                   np.array([0, 1.0, 0]), 10.0, spec, np.zeros(len(diameters), np.int64))


@pytest.mark.parametrize("value", [0.0, 0.4, 1.0])
def test_shape_controls_keep_the_mean_of_the_random_functions(value):
    m = load_preset("lentigo").model
    for term, fn in ((m.D_f, irregularity_term), (m.G_f, colour_variation_term)):
        new = fn(term, value)
        assert new.mean == pytest.approx(term.mean, rel=1e-9)
    # thesis §4.4: no spread of D_f gives a regular border, none of G_f a uniform shade
    assert irregularity_term(m.D_f, 0.0).std == pytest.approx(0.0, abs=1e-12)
    assert colour_variation_term(m.G_f, 0.0).std == 0.0
    assert irregularity_term(m.D_f, 1.0).std > irregularity_term(m.D_f, 0.5).std


def test_size_is_the_equal_area_diameter_above_the_growth_threshold():
    stop = SizeStop(4.0, (60.0, 60.0), MM_PER_EL, "hyper", 60.0)
    d, extent = stop.size_mm(_disk(121, 20))
    assert d == pytest.approx(4.0, rel=0.02) and extent == pytest.approx(4.0, rel=0.02)
    # M_d + 10 % is not lesion yet (core.model.growth.THRESHOLD)
    assert stop.size_mm(np.full((121, 121), 65.9, np.float32)) == (0.0, 0.0)
    hypo = SizeStop(4.0, (60.0, 60.0), MM_PER_EL, "hypo", 60.0)
    assert hypo.size_mm(120.0 - _disk(121, 20))[0] == pytest.approx(4.0, rel=0.02)


def test_size_is_measured_where_the_border_is_drawn_not_in_the_halo():
    # a plateau of 500 over a disk of 20 elements with a melanosome halo outside it (falls
    # by e every 3 elements): M_d + 10 % lies 13 elements out in the halo, the drawn border
    # (core.surface.resample.front_mask) where M is 0.4 of the plateau, 2.75 elements out
    from core.model.growth import lesion_mask
    from core.surface.resample import FRONT_LEVEL
    c = 60
    r = np.hypot(*(np.mgrid[0:121, 0:121] - c))
    M = (60.0 + 500.0 * np.where(r <= 20, 1.0, np.exp(-(r - 20) / 3.0))).astype(np.float32)
    stop = SizeStop(4.0, (c, c), MM_PER_EL, "hyper", 60.0)
    d, extent = stop.size_mm(M)
    drawn = 2 * (20 + 3 * np.log(1 / FRONT_LEVEL)) * MM_PER_EL          # 4.55 mm
    assert d == pytest.approx(drawn, rel=0.03) and extent == pytest.approx(drawn, rel=0.03)
    halo = 2 * np.sqrt(lesion_mask(M, "hyper", 60.0).sum() / np.pi) * MM_PER_EL
    assert halo > 6.5                                                   # the threshold's size


def test_a_short_lesion_runs_on_and_one_at_size_stops():
    stop = SizeStop(8.0, (60.0, 60.0), MM_PER_EL, "hyper", 60.0)
    assert stop.extra_steps(_disk(121, 20), 300) == 300          # half the size: double, at most
    assert stop.extra_steps(_disk(121, 30), 300) == 100          # 6 of 8 mm: steps·(8/6 − 1)
    assert stop.extra_steps(_disk(121, 37), 300) == 0            # ≥ 90 %
    snaps = [(100, _disk(121, 10)), (200, _disk(121, 39)), (300, _disk(121, 45))]
    M, steps = stop.pick(snaps, _disk(121, 50), 400)
    assert steps == 200 and np.array_equal(M, snaps[1][1])      # earliest at 97 % of 8 mm
    M, steps = stop.pick(snaps[:1], _disk(121, 50), 400)
    assert steps == 400


class GrowingSimulator:
    """A lesion whose radius grows by one element per ``rate`` steps (known front speed)."""

    kind, M_d, base_scale = "hyper", 60.0, 1.0

    def __init__(self, rate):
        self.rate = rate

    def job(self, spec, snapshot_every=None):
        return _GrowingJob(spec, self.rate, snapshot_every)


class _GrowingJob:
    def __init__(self, spec, rate, every):
        self.spec, self.rate, self.every = spec, rate, every
        self.steps, self.step_index, self.snapshots = spec.steps, 0, []

    @property
    def progress(self):
        return self.step_index / self.steps

    def _M(self, step):
        return _disk(self.spec.shape[0], step / self.rate)

    def advance(self, max_seconds=0.05):
        while self.step_index < self.steps:
            self.step_index += 1
            if self.every and self.step_index % self.every == 0:
                self.snapshots.append((self.step_index, self._M(self.step_index)))
        return True

    def result(self):
        return type("R", (), {"M": self._M(self.step_index)})()


def test_a_lone_lesion_that_grows_slower_than_calibrated_reaches_its_size():
    cl = _cluster([6.0])                                   # 100 steps give 2 mm at rate 10
    res = simulate_cluster(cl, GrowingSimulator(10.0), LesionSettings())
    d, _ = SizeStop(6.0, (60.0, 60.0), MM_PER_EL, "hyper", 60.0).size_mm(res.M)
    # run on twice (100 + 100 + 100 steps), then the earliest snapshot at 97 % of the size
    assert 288 <= res.steps <= 300 and d == pytest.approx(6.0, rel=0.03)


def test_a_lone_lesion_that_grows_faster_stops_at_its_size_and_explicit_steps_run_as_given():
    cl = _cluster([6.0])                                   # rate 2: 6 mm after 60 of 100 steps
    res = simulate_cluster(cl, GrowingSimulator(2.0), LesionSettings())
    assert 56 <= res.steps <= 64
    fixed = simulate_cluster(cl, GrowingSimulator(2.0), LesionSettings(steps=100))
    assert fixed.steps == 100
    pair = simulate_cluster(_cluster([6.0, 6.0]), GrowingSimulator(10.0), LesionSettings())
    assert pair.steps == 100                               # merged lesions: no single size


def test_cluster_run_in_slices_reports_progress():
    run = ClusterRun(_cluster([6.0]), GrowingSimulator(10.0), LesionSettings())
    assert run.progress == 0.0
    with pytest.raises(RuntimeError):
        run.result()
    while not run.advance(0.0):
        pass
    assert run.progress == 1.0 and 288 <= run.result().steps <= 300


def test_a_cluster_grown_to_its_grid_draws_its_fields_about_once(monkeypatch):
    """The correlated fields of a growing cluster are drawn in windows that grow ahead of its
    boxes (and take the rest of the grid once that is cheaper), not re-drawn over the whole
    box at every growth: the largest cluster of 300 lentigines on the body (8 lesions growing
    over a 376² grid) draws each field's noise at most ~1.4× the grid's (it drew
    2.8-3.3× before). Same values either way (windows have the whole field's bits)."""
    from core.model import fields
    from core.surface.pipeline import cluster, place
    from tests.core.surface.meshes import makehuman_body

    drawn: dict = {}
    real = fields.CorrelatedNoise.window

    def window(self, r0, r1, c0, c1, chunk=None):
        whole = (self.shape[0] + 2 * self.R) * (self.shape[1] + 2 * self.R)
        d = drawn.setdefault(id(self), [0, whole])
        d[0] += (r1 - r0 + 2 * self.R) * (c1 - c0 + 2 * self.R)
        return real(self, r0, r1, c0, c1, chunk)

    monkeypatch.setattr(fields.CorrelatedNoise, "window", window)
    st = LesionSettings(count=300, seed=2)
    sim = PresetSimulator(st)
    big = max(cluster(place(makehuman_body(), st), st, sim), key=lambda c: c.spec.shape[0])
    assert big.spec.shape[0] > 300 and len(big.members) > 4
    drawn.clear()
    M = simulate_cluster(big, sim, st).M
    assert (M > sim.M_d * 1.1).mean() > 0.1                 # the lesions spread over the grid
    assert len(drawn) == 2 and all(n <= 1.5 * whole for n, whole in drawn.values())
