"""Forward-Euler simulation of the thesis' system (thesis §4.3): behaviour and numbers."""
import numpy as np
import pytest

from core.model.params import ModelParams, TermSpec
from core.model.seeding import Seed, healthy_state
from core.model.simulation import Cancelled, NumericalError, SimulationJob, run, stability_substeps

QUIET = {"P_nb": 0.0, "P_nf": 0.0}   # no stochastic mutations
VALIDATION = {**QUIET, "D_f": {"kind": "bimodal", "low": 0.0, "high": 2e-6, "high2": 2e-4}}


def pure_diffusion(D, laplacian="5-point"):
    # F only moves: no growth, no suppression, no conversions
    return ModelParams().with_overrides({**QUIET, "G_f": 0.0, "S_fn": 0.0, "D_f": D, "laplacian": laplacian})


@pytest.mark.parametrize("form", ["literal", "conservative"])
@pytest.mark.parametrize("lap", ["5-point", "9-point"])
def test_healthy_skin_stays_exactly_at_equilibrium(lap, form):
    p = ModelParams().with_overrides({**QUIET, "laplacian": lap, "diffusion_form": form})
    for mode in ("dense", "auto"):
        r = run(p, (40, 50), 120, seed=3, mode=mode)
        assert np.all(r.M == 60) and np.all(r.N == 10)
        assert not r.W.any() and not r.F.any() and not r.B.any()
    # rescaled (dt = 4, D/16) healthy skin is still exact
    r = run(p.rescaled(4), (20, 20), 50)
    assert np.all(r.M == 60) and np.all(r.N == 10)


@pytest.mark.parametrize("lap", ["5-point", "9-point"])
def test_pulse_spreads_with_variance_2Dt(lap):
    D, t = 0.1, 200
    init = healthy_state((81, 81))
    init["F"][40, 40] = 1.0
    r = run(pure_diffusion(D, lap), (81, 81), t, initial=init)
    F = r.F.astype(np.float64)
    assert F.sum() == pytest.approx(1.0, rel=1e-4)        # conserved
    y, x = np.mgrid[:81, :81] - 40
    assert (F * x * x).sum() == pytest.approx(2 * D * t, rel=2e-3)
    assert (F * y * y).sum() == pytest.approx(2 * D * t, rel=2e-3)


def test_logistic_growth_saturates_at_L_f():
    p = ModelParams().with_overrides({**QUIET, "G_f": 0.2, "D_f": 0.0, "S_fn": 0.0, "L_f": 300.0})
    r = run(p, (5, 5), 400, seeds=[Seed("F", 2, 2, 0.001)])
    assert r.F[2, 2] == pytest.approx(300.0, rel=1e-5)
    assert r.F.max() <= 300.0 * (1 + 1e-6)
    # the Euler logistic map F ← F + G·F·(1 − F/L), step by step
    f, G = 0.01, 0.2
    for _ in range(45):
        f = f + G * f * (1 - f / 300.0)
    e = run(p, (5, 5), 45, seeds=[Seed("F", 2, 2, 0.001)])
    assert e.F[2, 2] == pytest.approx(f, rel=1e-4) and 10 < f < 299


def test_F_suppresses_N_and_raises_M_to_E_Lf_over_Pmd():
    p = ModelParams().with_overrides({**QUIET, "G_f": 0.2, "D_f": 0.0, "D_n": 0.0, "D_m": 0.0})
    one = run(p, (5, 5), 1, seeds=[Seed("F", 2, 2, 0.5)])
    # dN = −S_fn·F: N = 5 − 0.02·5
    assert one.N[2, 2] == pytest.approx(5 - 0.02 * 5, rel=1e-6)
    r = run(p, (5, 5), 600, seeds=[Seed("F", 2, 2, 0.001)])
    assert r.N[2, 2] == 0.0                          # clamped, not negative
    assert r.M[2, 2] == pytest.approx(0.6 * 300 / 0.1, rel=1e-3)   # E·L_f/P_md = 1800
    assert r.M[0, 0] == 60 and r.N[0, 0] == 10


def test_B_lesion_drives_M_to_zero():
    p = ModelParams().with_overrides({**QUIET, "G_b": 0.2, "D_b": 0.0})
    r = run(p, (31, 31), 800, seeds=[Seed("B", 15, 15, 0.01, radius=9)])
    assert r.M[15, 15] < 0.5 and r.N[15, 15] == 0.0
    assert r.B[15, 15] == pytest.approx(300, rel=1e-3)
    assert r.M.max() <= 60.0 + 1e-4   # hypopigmented only


def test_W_converts_to_B_at_P_wb():
    p = ModelParams().with_overrides({**QUIET, "D_w": 0.0, "D_b": 0.0, "G_b": 0.0, "S_bn": 0.0})
    r = run(p, (3, 3), 1, seeds=[Seed("W", 1, 1, 0.5)])
    assert r.W[1, 1] == pytest.approx(5 * 0.4) and r.B[1, 1] == pytest.approx(5 * 0.6)


def test_deterministic_and_seed_dependent():
    p = ModelParams().with_overrides(VALIDATION)
    s = [Seed("F", 30, 30, 0.001)]
    a = run(p, (60, 60), 200, seed=5, seeds=s)
    b = run(p, (60, 60), 200, seed=5, seeds=s)
    c = run(p, (60, 60), 200, seed=6, seeds=s)
    for k in "MNWFB":
        assert np.array_equal(getattr(a, k), getattr(b, k))
    assert not np.array_equal(a.M, c.M)


def fields_equal(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in "MNWFB")


def test_sparse_stepping_is_bit_identical_to_dense():
    p = ModelParams().with_overrides({**QUIET, "G_f": {"kind": "uniform", "low": 0.05, "high": 0.2},
                                      "D_f": {"kind": "uniform", "low": 0.005, "high": 0.03}})
    seeds = [Seed("F", 70, 70, 0.001), Seed("F", 70, 186, 0.01), Seed("F", 186, 70, 0.001),
             Seed("B", 186, 186, 0.01, 2)]
    d = run(p, (256, 256), 140, seed=1, seeds=seeds, mode="dense")
    s = run(p, (256, 256), 140, seed=1, seeds=seeds, mode="sparse")
    assert fields_equal(d, s)
    assert s.stats["element_steps"] < 0.5 * d.stats["element_steps"]
    assert (d.M > 66).sum() > 100


def test_sparse_equals_dense_with_resampled_mutations_and_mask():
    # thesis-default mutation terms, redrawn every step, at a rate that gives events
    p = ModelParams().with_overrides({"P_nb.one_in": 2000, "P_nf.one_in": 4000})
    mask = np.ones((120, 120), bool)
    mask[:, 60:62] = False            # two islands that must not exchange
    d = run(p, (120, 120), 120, seed=2, mask=mask, mode="dense")
    s = run(p, (120, 120), 120, seed=2, mask=mask, mode="sparse")
    assert fields_equal(d, s)
    assert d.B.max() > 1 and d.F.max() > 1


def test_mask_blocks_exchange():
    p = pure_diffusion(0.2)
    mask = np.zeros((30, 30), bool)
    mask[5:25, 5:15] = True
    init = healthy_state((30, 30))
    init["F"][14, 14] = 1.0                # inside, next to the right edge of the island
    r = run(p, (30, 30), 300, initial=init, mask=mask)
    assert r.F[mask].sum() == pytest.approx(1.0, rel=1e-4)   # no flux out
    assert r.F[~mask].sum() == 0.0 and np.all(r.M[~mask] == 60)


def test_periodic_boundaries_wrap():
    init = healthy_state((20, 20))
    init["F"][0, 0] = 1.0
    r = run(pure_diffusion(0.2), (20, 20), 3, initial=init)
    assert r.F[19, 0] > 0 and r.F[0, 19] > 0 and r.F[19, 19] > 0
    assert r.F.sum() == pytest.approx(1.0, rel=1e-5)


def test_clamp_keeps_populations_and_M_non_negative():
    # suppression far larger than the population: literal Euler would go negative
    p = ModelParams().with_overrides({**QUIET, "S_fn": 5.0, "G_f": 0.2, "D_f": 0.01,
                                      "P_md": 0.9, "D_m": 0.05})
    r = run(p, (20, 20), 100, seeds=[Seed("F", 10, 10, 0.5)])
    for k in "MNWFB":
        assert getattr(r, k).min() >= 0.0
    assert r.N[10, 10] == 0.0


def test_stability_guard_substeps_or_refuses():
    p = ModelParams().with_overrides({**QUIET, "D_m": 0.6})    # D·dt = 0.6 > 0.25
    assert stability_substeps(p) == 3
    with pytest.raises(ValueError, match=r"D_m·dt = 0.6 exceeds .* limit 0.25"):
        run(p, (10, 10), 5, on_unstable="raise")
    init = healthy_state((41, 41))
    init["M"][20, 20] = 1000.0
    r = run(p, (41, 41), 50, initial=init)
    assert np.isfinite(r.M).all() and r.M.min() >= 0 and r.stats["substeps"] == 3
    assert stability_substeps(ModelParams().with_overrides({"laplacian": "9-point", "D_m": 0.3})) == 1


@pytest.mark.parametrize("mode", ["dense", "sparse"])
def test_nan_is_detected(mode):
    init = healthy_state((10, 10))
    init["M"][3, 3] = np.nan
    with pytest.raises(NumericalError, match="M"):
        run(ModelParams(), (10, 10), 5, initial=init)
    # F overflowing float32 during the run (the diffusion's neighbour sum of 3e38, then M
    # through E·F): the check after the interval names the first such field and the step
    p = ModelParams().with_overrides({**QUIET, "G_f": 0.0, "D_f": 0.1})
    init = healthy_state((16, 16))
    init["F"][7:10, 7:10] = 3e38
    with np.errstate(over="ignore", invalid="ignore"), \
            pytest.raises(NumericalError, match=r"field M became NaN or infinite by step 0 "):
        run(p, (16, 16), 40, initial=init, mode=mode)


def test_snapshots_progress_cancel_and_chunks():
    p = ModelParams().with_overrides(VALIDATION)
    seen = []
    r = run(p, (40, 40), 100, seeds=[Seed("F", 20, 20)], snapshot_every=25, progress=seen.append,
            chunk_seconds=0.0)
    assert [s for s, _ in r.snapshots] == [25, 50, 75, 100]
    assert np.array_equal(r.snapshots[-1][1], r.M)
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) > 3
    calls = []
    with pytest.raises(Cancelled):
        run(p, (40, 40), 100, cancel=lambda: calls.append(1) or len(calls) > 2, chunk_seconds=0.0)
    job = SimulationJob(p, (40, 40), 100, seeds=[Seed("F", 20, 20)])
    while not job.advance(0.0):
        assert 0 < job.progress < 1
    assert fields_equal(job.result(), run(p, (40, 40), 100, seeds=[Seed("F", 20, 20)]))


@pytest.mark.parametrize("kwargs, words", [
    ({"shape": (0, 10)}, ["shape", "[1, 32768]"]),
    ({"shape": (10,)}, ["shape", "two integers"]),
    ({"steps": -1}, ["steps", ">= 0"]),
    ({"seed": -2}, ["seed", ">= 0"]),
    ({"mask": np.ones((3, 3), bool)}, ["mask", "shape"]),
    ({"snapshot_every": 0}, ["snapshot_every"]),
    ({"mode": "fast"}, ["mode", "dense"]),
    ({"seeds": [Seed("F", 99, 1)]}, ["seeds[0].row", "[0, 9]"]),
])
def test_bad_run_arguments(kwargs, words):
    args = {"shape": (10, 10), "steps": 5, **kwargs}
    with pytest.raises(ValueError) as e:
        run(ModelParams(), **args)
    for w in words:
        assert w in str(e.value)


def test_array_fields_and_zero_population_skipping():
    G = np.zeros((20, 20), np.float32)
    G[:, 10:] = 0.2
    p = ModelParams().with_overrides(QUIET)
    p = ModelParams(**{**p.__dict__, "G_f": TermSpec.of_array(G), "D_f": TermSpec.const(0.0)})
    r = run(p, (20, 20), 200, seeds=[Seed("F", 5, 5, 0.01), Seed("F", 5, 15, 0.01)])
    assert r.F[5, 5] == pytest.approx(0.1)          # G = 0: no growth
    assert r.F[5, 15] == pytest.approx(300, rel=1e-3)
    assert r.stats["populations_stepped"] == ["M", "N", "F"]


@pytest.mark.parametrize("over", [{"laplacian": "9-point"}, {"diffusion_form": "conservative"},
                                  {"laplacian": "9-point", "diffusion_form": "conservative"}])
def test_sparse_equals_dense_for_other_stencils_and_forms(over):
    p = ModelParams().with_overrides({**QUIET, **over, "D_f": {"kind": "uniform", "low": 0.0, "high": 0.1}})
    mask = np.ones((160, 160), bool)
    mask[40:120, 78:82] = False
    seeds = [Seed("F", 50, 50, 0.001), Seed("F", 110, 70, 0.001), Seed("B", 80, 120, 0.01, 3)]
    d = run(p, (160, 160), 100, seed=4, seeds=seeds, mask=mask, mode="dense")
    s = run(p, (160, 160), 100, seed=4, seeds=seeds, mask=mask, mode="sparse")
    assert fields_equal(d, s) and s.stats["element_steps"] < d.stats["element_steps"]
    assert (d.M > 66).sum() > 50 and (d.M < 54).sum() > 10


def bits_equal(a, b):
    return all(np.array_equal(getattr(a, k).view(np.uint32), getattr(b, k).view(np.uint32)) for k in "MNWFB")


@pytest.mark.parametrize("form", ["literal", "conservative"])
@pytest.mark.parametrize("lap", ["5-point", "9-point"])
@pytest.mark.parametrize("masked, shape", [(False, (75, 62)), (True, (75, 62)), (False, (130, 61)),
                                           (True, (130, 61))])
def test_blocked_in_place_stepping_is_bit_identical_to_one_block(monkeypatch, lap, form, masked, shape):
    # Many row blocks (in place, halo rows, per-block flush) against one block (the
    # contiguous "span" layout, and the stacked layout of larger boxes), on random
    # fields of every population, with mutations, W and a mask; padded widths of 64
    # (aligned rows) and 63 (blocks of 16 rows, split first row).
    import core.model.kernel.layout as layout   # the kernel's block sizes (tunables, same bits)
    p = ModelParams().with_overrides({"P_nb.one_in": 300, "P_nf.one_in": 600, "P_nw": 0.01, "P_fb": 0.002,
                                      "S_nw": 0.01, "S_wf": 0.01, "laplacian": lap, "diffusion_form": form,
                                      "D_f": {"kind": "uniform", "low": 0.0, "high": 0.1},
                                      "D_b": {"kind": "bimodal", "low": 0.0, "high": 2e-6, "high2": 0.08},
                                      "G_f": {"kind": "uniform", "low": 0.05, "high": 0.3}})
    rng = np.random.default_rng(11)
    init = healthy_state(shape)
    for k, scale in (("F", 5.0), ("B", 3.0), ("W", 2.0)):
        init[k] = (rng.random(shape) * scale * (rng.random(shape) < 0.3)).astype(np.float32)
    init["M"] = np.clip(60 + rng.normal(0, 5, shape), 0, None).astype(np.float32)
    init["N"] = np.clip(10 + rng.normal(0, 2, shape), 0, None).astype(np.float32)
    mask = None
    if masked:
        mask = rng.random(shape) < 0.9
        mask[:, 30:32] = False
    runs = {}
    for name, block, small in (("span", 1 << 30, 1 << 30), ("stacked", 1 << 30, 0), ("many", 1500, 0)):
        monkeypatch.setattr(layout, "BLOCK_ELEMENTS", block)
        monkeypatch.setattr(layout, "SMALL_PATCH", small)
        runs[name] = run(p, shape, 23, seed=2, initial=init, mask=mask, mode="dense", threads=1)
        assert (runs[name].stats["row_blocks"] >= 5) == (name == "many")
    assert bits_equal(runs["span"], runs["many"]) and bits_equal(runs["stacked"], runs["many"])
    assert runs["many"].W.max() > 0 and runs["many"].B.max() > 0 and (runs["many"].F > 1).sum() > 10


@pytest.mark.parametrize("masked", [False, True])
def test_correlated_terms_are_drawn_only_where_lesions_are_and_give_dense_bits(masked):
    # D_f and G_f spatially correlated (thesis §4.4 variation, as in the lentigo and melanoma
    # presets): active-tile stepping computes them box by box, dense stepping on the whole
    # grid; the results must be the same bits, and a small lesion must not pay for the grid
    p = ModelParams().with_overrides({**QUIET, "laplacian": "9-point",
                                      "D_f": {"kind": "uniform", "low": 0.04, "high": 0.12, "correlation": 6.0},
                                      "G_f": {"kind": "uniform", "low": 0.05, "high": 0.2, "correlation": 3.0},
                                      "L_f": {"kind": "uniform", "low": 30.0, "high": 300.0, "correlation": 8.0}})
    shape = (448, 448)
    mask = None
    if masked:
        mask = np.ones(shape, bool)
        mask[:, 95:98] = False
    seeds = [Seed("F", 100, 100, 0.001), Seed("F", 330, 340, 0.001), Seed("B", 200, 96, 0.01, 2)]
    s = run(p, shape, 70, seed=3, seeds=seeds, mask=mask, mode="sparse")
    d = run(p, shape, 70, seed=3, seeds=seeds, mask=mask, mode="dense")
    assert fields_equal(s, d)
    assert (d.F > 1).sum() > 200 and (d.B > 0.01).sum() > 4
    assert s.stats["coefficients_computed"] < 0.35    # on a third of the grid at most
    assert d.stats["coefficients_computed"] == 1.0


def test_sparse_stepping_draws_correlated_fields_only_on_the_boxes(monkeypatch):
    """Finding which coefficients are per-element arrays draws no correlated field: every
    window of noise drawn is a stepped box's (at least a tile), none a 1-element probe."""
    from core.model import fields

    drawn = []
    real = fields.CorrelatedNoise.window
    monkeypatch.setattr(fields.CorrelatedNoise, "window",
                        lambda self, r0, r1, c0, c1, chunk=None:
                        drawn.append((r1 - r0, c1 - c0)) or real(self, r0, r1, c0, c1, chunk))
    p = ModelParams().with_overrides({**QUIET, "G_f": {"kind": "uniform", "low": 0.05, "high": 0.2,
                                                       "correlation": 3.0}})
    r = run(p, (200, 200), 70, seed=1, seeds=[Seed("F", 100, 100, 0.001)], mode="sparse")
    assert r.F.max() > 0.001 and drawn                # grew, on a box whose field was drawn
    assert min(min(d) for d in drawn) >= 32


def test_masked_islands_stay_apart_with_a_constant_D_and_per_element_growth():
    # F's coefficients are made box by box when one of its terms is per element (G_f here);
    # a constant D_f must still be 0 outside the mask, as in the whole-grid folding, or
    # F leaks into the masked-out columns and the other island
    p = ModelParams().with_overrides({**QUIET, "D_f": 0.1, "G_f": {"kind": "uniform", "low": 0.05, "high": 0.2}})
    mask = np.ones((60, 60), bool)
    mask[:, 30:32] = False
    seeds = [Seed("F", 30, 26, 0.01)]
    d = run(p, (60, 60), 150, seed=1, seeds=seeds, mask=mask, mode="dense")
    s = run(p, (60, 60), 150, seed=1, seeds=seeds, mask=mask, mode="sparse")
    assert fields_equal(d, s)
    assert d.F[:, :30].max() > 1.0                       # the lesion grows on its island
    assert d.F[~mask].max() == 0.0 and d.F[:, 32:].max() == 0.0


def test_a_growing_lesion_keeps_its_box_while_it_fits():
    # boxes get slack (see kernel/test_active_tiles.py): far fewer boxes built than
    # intervals stepped, same bits as dense
    from core.model.kernel import SLACK

    p = ModelParams().with_overrides({**QUIET, "G_f": 0.2, "D_f": 0.05})
    sp = run(p, (256, 256), 200, seeds=[Seed("F", 128, 128, 0.01)], mode="sparse")
    de = run(p, (256, 256), 200, seeds=[Seed("F", 128, 128, 0.01)], mode="dense")
    assert fields_equal(sp, de) and (de.F > 1).sum() > 400
    assert sp.stats["boxes_built"] < 50 // (SLACK + 1) + 5          # 50 intervals of 4 steps
    assert de.stats["boxes_built"] == 1


@pytest.mark.parametrize("name", ["validation", "lentigo", "melanoma", "igh", "thesis-default"])
def test_sparse_equals_dense_over_the_presets(name):
    # active-tile stepping (auto: boxes, or the whole grid once they cover most of it)
    # gives the bits of dense stepping for every shipped preset, at full resolution and
    # on coarse elements (the add-on's grids), with the preset's own seeds
    from core.model.presets import load_preset

    pr = load_preset(name)
    for k, shape, steps in ((1, tuple(pr.default_shape), pr.default_steps // 2), (4, (48, 48), 60)):
        model, seeds = pr.model_at(k), pr.seeds_for(shape, k)
        a = run(model, shape, steps, seed=7, seeds=seeds)
        d = run(model, shape, steps, seed=7, seeds=seeds, mode="dense")
        assert bits_equal(a, d), (name, k)
        if seeds:
            assert a.stats["element_steps"] < d.stats["element_steps"], (name, k)
