"""Surface pipeline, step 3: the simulation of each cluster's patch, in mm (thesis §4.3–4.4).

The default simulator runs the preset's model (:mod:`core.model.simulation`) on a cluster's grid:
``Preset.model_at(k)`` rescales the model to the coarse element with its measured growth factor
(same lesion size in mm), the user's shape controls act on the random functions D_f and G_f
(thesis §4.4, Figs. 4.2–4.3), and the steps come from the preset's growth calibration for the
diameter (:func:`core.model.growth.steps_for_diameter`). A lone lesion is held to that diameter: the
earliest M snapshot at size, or the run continued while it is short: the stop rule
:class:`SizeStop`. :class:`ClusterRun` is one cluster's simulation in slices (the chunked
driver's unit of work); :func:`simulate_cluster` runs it in one call. With growth ``stages``
(a bake), :class:`ClusterRun` also records M after every interval of the same run and keeps,
for each stage, the record at the stage's step (:meth:`ClusterRun.stage_steps`): one
simulation gives every stage, and the last stage is the still.
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .clusters import Cluster
from .settings import LesionSettings, PatchSpec

__all__ = ["irregularity_term", "colour_variation_term", "PresetSimulator", "SizeStop",
           "ClusterRun", "SimulatedCluster", "simulate_cluster", "check_stages"]


def irregularity_term(term, irregularity: float):
    """D_f for a border irregularity in [0, 1] (thesis §4.4, Fig. 4.3), mean kept.

    "When there is a slight variation in the diffusion values from cell to cell, the border of
    the lesions will be more regular." With m the mean of the given D_f, a bimodal field: half
    the elements get the low value ``m·10^(−4i)``, the other half U(low, 4m − 3·low), so the mean
    stays m (the growth calibration's speed roughly holds). 0 → constant m (regular border);
    1 → half the elements at 10⁻⁴·m and half U(0, 4m) — the contrast of Table 4.1's D_f (half
    U(0, 2·10⁻⁶), half U(0, 0.03)). The low value falls geometrically because the border
    roughens with the *ratio* of slow to fast elements, so the slider acts evenly.
    """
    m = float(term.mean)
    i = float(irregularity)
    low = m * 10.0 ** (-4.0 * i)
    high2 = max(4.0 * m - 3.0 * low, low)
    return replace(term, kind="bimodal", low=low, high=low, high2=high2, share=0.5, array=None)


def colour_variation_term(term, variation: float):
    """G_f for a colour variation in [0, 1] (thesis §4.4, Fig. 4.2), mean kept.

    "The greater the variation in the growth factors, the greater is the variation in the
    melanosomes concentration." With m the preset's mean G_f: U(m(1 − v), m(1 + v)); v = 1 with
    m = 0.1 is Table 4.1's U(0, 0.2), v = 0 a constant G_f (uniform shade).
    """
    m = float(term.mean)
    v = float(variation)
    return replace(term, kind="uniform", low=m * (1.0 - v), high=m * (1.0 + v), array=None)


class PresetSimulator:
    """The default simulator: a preset's model (:mod:`core.model.simulation`) on a patch grid.

    The simulator protocol (a stand-in for tests implements the same): attributes ``kind``
    ("hyper" or "hypo"), ``M_d`` (healthy M), ``base_scale`` (element scale of the model, in
    thesis elements), ``colour`` (ColourMapping, Table 5.1); ``steps(diameter_mm,
    elements_per_mm, element_scale) -> int``; ``job(spec, snapshot_every=None)`` returning
    a job with ``advance(max_seconds) -> bool``, ``progress``, a writable ``steps``,
    ``snapshots`` (list of (step, M)) and ``result().M``.
    """

    def __init__(self, settings: LesionSettings):
        from ..model.presets import load_preset

        self.preset = load_preset(settings.preset)
        model = self.preset.model
        self.irregularity = settings.irregularity
        self.colour_variation = settings.colour_variation
        self.model = model
        self.colour = self.preset.colour
        self.colour_model = self.preset.colour_model   # None: cielab (LesionSettings)
        self.kind = self.preset.kind
        self.M_d = float(model.M0)
        self.base_scale = float(model.element_scale)
        self.steps_override = settings.steps

    def steps(self, diameter_mm: float, elements_per_mm: float, element_scale: float) -> int:
        if self.steps_override is not None:
            return int(self.steps_override)
        from ..model.growth import steps_for_diameter

        return int(steps_for_diameter(self.preset, diameter_mm, elements_per_mm, element_scale))

    def job(self, spec: PatchSpec, snapshot_every: int | None = None):
        from ..model.seeding import Seed
        from ..model.simulation import SimulationJob

        # Preset.model_at applies the preset's measured rescaling calibration (growth factor
        # per element scale), so the lesion keeps its size in mm on the coarse grid
        # each lesion its own fields and plateau from the preset's variety (core/model/variety.py)
        from ..model.variety import vary_model
        pr = replace(self.preset, model=vary_model(self.preset.model, self.preset.variety, spec.seed))
        params = pr.model_at(spec.element_scale)
        # the user's shape controls act on the grid actually simulated: applied after the
        # rescaling (which scales the means and may average the spreads over k² thesis
        # elements), so an asked irregularity stays visible on coarse elements too
        if self.irregularity is not None:
            params = replace(params, D_f=irregularity_term(params.D_f, self.irregularity))
        if self.colour_variation is not None:
            params = replace(params, G_f=colour_variation_term(params.G_f, self.colour_variation))
        # the preset's seeds around each site; Preset.seeds_for scales offsets and radii to
        # the coarse element and keeps the number of mutated cells of a one-element seed
        offsets = self.preset.seeds_for((0, 0), spec.element_scale)
        seeds = [Seed(o.population, float(r + o.row), float(c + o.col), o.fraction, o.radius)
                 for r, c in spec.sites_rc for o in offsets]
        return SimulationJob(params, spec.shape, spec.steps, seed=spec.seed, seeds=tuple(seeds),
                             snapshot_every=snapshot_every)




@dataclass(frozen=True)
class SizeStop:
    """Stop rule "a lone lesion at its target size" (growth calibration, thesis §4.4).

    The growth calibration (:func:`core.model.growth.steps_for_diameter`) is measured for the
    preset's own random fields; a changed irregularity or colour variation grows slower or
    faster. A lesion whose equal-area diameter is under 90 % of the asked diameter, and whose
    extent through the seed is under 125 % of it (the drawn front's lobes reach 1.1–1.3× its
    equal-area diameter: an elongated lesion is not grown on by its width), runs on (the
    same simulation continued) by the front-speed estimate ``steps·(D/d − 1)``, at most
    doubling per round (:meth:`extra_steps`); one that
    grew faster stops at the earliest snapshot at 97 % of its size (:meth:`pick`). Lesion
    size is measured on the lesion as drawn (:func:`core.surface.resample.front_mask`: M
    beyond M_d ± 10 %, :func:`core.model.growth.lesion_mask`, and inside the melanocyte
    front), so the visible lesion has the asked diameter: the calibration measures at
    M_d ± 10 %, outside the front's halo, so a lesion usually runs on once.

    Attributes
    ----------
    target_mm : asked diameter in mm.
    site_rc : (row, col) of the seed in the grid.
    mm_per_element : grid element edge in mm.
    kind : "hyper" or "hypo".
    M_d : healthy M.
    """

    target_mm: float
    site_rc: tuple[float, float]
    mm_per_element: float
    kind: str
    M_d: float
    rounds: int = 3                  # simulation rounds at most (the first and two run-ons)
    snapshots_per_run: int = 24

    @classmethod
    def for_cluster(cls, cl: Cluster, simulator, settings: LesionSettings) -> "SizeStop | None":
        """The rule for a cluster: only a lone lesion with diameter-derived steps has one."""
        if settings.steps is not None or len(cl.members) != 1:
            return None
        r0, c0 = cl.spec.sites_rc[0]
        return cls(float(cl.spec.diameters_mm[0]), (float(r0), float(c0)),
                   cl.spec.mm_per_element, simulator.kind, float(simulator.M_d))

    def snapshot_every(self, steps: int) -> int:
        return max(1, int(steps) // self.snapshots_per_run)

    def size_mm(self, M: np.ndarray) -> tuple[float, float]:
        """(equal-area diameter, largest extent through the seed) in mm of the lesion in M
        as drawn (inside the front, :func:`core.surface.resample.front_mask`)."""
        from ..model.growth import lesion_mask
        from .resample import front_mask

        M = np.asarray(M, dtype=np.float32)
        lesion = lesion_mask(M, self.kind, self.M_d) & front_mask(M - np.float32(self.M_d), self.M_d)
        n = np.count_nonzero(lesion)
        if n == 0:
            return 0.0, 0.0
        r, c = np.nonzero(lesion)
        r0, c0 = self.site_rc
        extent = 2.0 * float(np.sqrt(((r - r0) ** 2 + (c - c0) ** 2).max()))
        e = self.mm_per_element
        return 2.0 * math.sqrt(n / math.pi) * e, extent * e

    def extra_steps(self, M: np.ndarray, steps: int) -> int:
        """Steps to run on when the lesion came out clearly smaller than asked (else 0)."""
        d, extent = self.size_mm(M)
        if d <= 0 or d >= 0.9 * self.target_mm or extent >= 1.25 * self.target_mm:
            return 0
        return int(round(steps * min(1.0, self.target_mm / d - 1.0)))

    def pick(self, snapshots, M_final: np.ndarray, steps: int) -> tuple[np.ndarray, int]:
        """The earliest snapshot whose lesion reached the asked diameter, else the end.

        Found by bisection over the snapshots (about 5 size checks instead of up to 24: a
        check is a front outline, :func:`core.surface.resample.front_mask`): the drawn
        lesion of one seed only grows with time (the F front spreads, M accumulates behind
        it; thesis §4.4 growth), so "reached" is false and then true along the snapshots."""
        snaps = list(snapshots)
        lo, hi = 0, len(snaps)
        while lo < hi:
            mid = (lo + hi) // 2
            if self.size_mm(snaps[mid][1])[0] >= 0.97 * self.target_mm:
                hi = mid
            else:
                lo = mid + 1
        if lo < len(snaps):
            step, M = snaps[lo]
            return np.asarray(M, dtype=np.float32), int(step)
        return M_final, steps


@dataclass
class SimulatedCluster:
    """A cluster's simulated grid: M (float32, the cluster's PatchSpec shape) and the steps run.

    ``stages`` (growth stages from one run, :class:`ClusterRun`): the cluster at each asked
    stage, smallest first; the last is this grid itself."""

    M: np.ndarray
    steps: int
    stages: list | None = None


class ClusterRun:
    """One cluster's simulation in slices, with its stop rule (:class:`SizeStop`).

    ``advance(max_seconds)`` works for about that long and returns True when done;
    ``progress`` runs 0..1; :meth:`result` gives the :class:`SimulatedCluster`.
    """

    def __init__(self, cl: Cluster, simulator, settings: LesionSettings,
                 stages: Sequence[float] = ()):
        self.cluster = cl
        self.stop = SizeStop.for_cluster(cl, simulator, settings)
        every = self.stop.snapshot_every(cl.spec.steps) if self.stop is not None else None
        self.job = simulator.job(cl.spec, snapshot_every=every)
        self._rounds = 0
        self._result: SimulatedCluster | None = None
        self.stages = check_stages(stages)
        self._simulator, self._explicit_steps = simulator, settings.steps is not None
        if self.stages:
            self.job.history = []     # M after every interval (the intervals are not changed)

    @property
    def progress(self) -> float:
        return 1.0 if self._result is not None else min(1.0, float(self.job.progress))

    def advance(self, max_seconds: float = 0.05) -> bool:
        if self._result is not None:
            return True
        end = time.perf_counter() + max(0.0, float(max_seconds))
        while True:
            if self.job.advance(min(0.05, max(0.0, float(max_seconds)))):
                M = np.asarray(self.job.result().M, dtype=np.float32)
                self._rounds += 1
                extra = 0
                if self.stop is not None and self._rounds < self.stop.rounds:
                    extra = self.stop.extra_steps(M, self.job.steps)
                if extra:
                    self.job.steps += extra      # continue the same run: same fields, streams
                    continue
                steps = int(self.job.steps)
                if self.stop is not None:
                    M, steps = self.stop.pick(self.job.snapshots, M, steps)
                self._result = SimulatedCluster(M, steps)
                if self.stages:
                    self._result.stages = self._stage_grids(M, steps)
                return True
            if time.perf_counter() >= end:
                return False

    def result(self) -> SimulatedCluster:
        if self._result is None:
            raise RuntimeError("ClusterRun.result() called before advance() returned True")
        return self._result

    def stage_steps(self, steps: int) -> list[int]:
        """The step of each stage for a run that ended at ``steps`` (thesis §4.4 growth).

        Stage fraction f: with explicit steps, f·steps; else the growth calibration's steps
        for f × the cluster's largest diameter (at least 0.2 mm) relative to its steps for
        the whole diameter, times ``steps`` (so a lesion that grew faster or slower than the
        calibration, :class:`SizeStop`, keeps its own pace). Non-decreasing, at most ``steps``.
        """
        spec = self.cluster.spec
        full = max(1, int(spec.steps))
        dmax = float(np.max(spec.diameters_mm))
        out, last = [], 0
        for f in self.stages:
            if f >= 1.0:
                t = steps
            elif self._explicit_steps:
                t = max(1, int(round(steps * f)))
            else:
                s_f = self._simulator.steps(max(dmax * f, 0.2), spec.elements_per_mm, spec.element_scale)
                t = max(1, int(round(steps * min(1.0, s_f / full))))
            last = min(max(t, last), steps)
            out.append(last)
        return out

    def _stage_grids(self, M_final: np.ndarray, steps: int) -> list[SimulatedCluster]:
        """The cluster at each stage: the recorded M nearest to the stage's step (recorded
        after every interval, so at most 2 steps away), the final grid for the last."""
        hist = [(s, m) for s, m in (getattr(self.job, "history", None) or []) if s <= steps]
        self.job.history = None
        out = []
        for t in self.stage_steps(steps):
            if t >= steps or not hist:        # (a simulator without history: the final grid)
                out.append(SimulatedCluster(M_final, steps))
                continue
            s, m = min(hist, key=lambda sm: (abs(sm[0] - t), sm[0]))
            out.append(SimulatedCluster(np.asarray(m, dtype=np.float32), int(s)))
        return out


def check_stages(stages: Sequence[float]) -> tuple[float, ...]:
    """Growth-stage fractions: increasing, in (0, 1], the last 1 (the still); () for none."""
    st = tuple(float(f) for f in stages)
    if st and (not all(0.0 < f <= 1.0 for f in st) or st[-1] != 1.0
               or any(b <= a for a, b in zip(st, st[1:]))):
        raise ValueError(f"stages = {stages!r} must be increasing fractions in (0, 1] ending at 1 "
                         "(stage k of N: k/N)")
    return st


def simulate_cluster(cl: Cluster, simulator, settings: LesionSettings) -> SimulatedCluster:
    """Pipeline stage 3 in one call: simulate one cluster's patch (thesis §4.3–4.4)."""
    run = ClusterRun(cl, simulator, settings)
    while not run.advance(1.0):
        pass
    return run.result()
