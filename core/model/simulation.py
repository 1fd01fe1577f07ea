"""Forward-Euler simulation of the thesis' reaction–diffusion system (thesis §4.3).

State (thesis §4.3): melanosomes M and the melanocyte populations N (normal),
W (no melanosomes), F (fast-reproducing) and B (both mutations), one value per
grid element, float32. One step is

    q(t + dt) = max(q(t) + dt · (r(q) + D ∇²q), 0)

with the reaction vector r of §4.3, the 5-point (thesis) or isotropic 9-point
Laplacian, periodic boundaries (thesis) or a mask whose outside takes no part.

How it is computed (numerically equivalent reformulations, documented in
docs/model.md):

* M and N are stored as deviations from the healthy state (M0, N0), so healthy
  skin is exactly 0 and stays exactly 0 whatever the rounding of E·N0 − P_md·M0.
* Terms whose value is zero are skipped, whole populations that are identically
  zero (no seed, no source) are not stepped, and the coefficients are folded
  (``a = 1 − dt·decay − 4·dt·D``) so that one update is a handful of in-place
  ufuncs on cache-sized row blocks. Large boxes (dense stepping) are updated in
  place, block by block, through a block-sized scratch with the block's old last
  row kept for its neighbour below; small boxes are double-buffered and step all
  their fields as one contiguous range; outputs are 64-byte aligned. Only the
  order of the work changes, never the float32 operations on an element, so all
  these paths give the same bits (tested).
* Cost follows the lesions: the grid is cut into 8×8 tiles and only tiles that
  differ from healthy skin (dilated by one tile) are stepped, as rectangular
  boxes. Healthy elements in dense stepping map exactly onto themselves, so this
  gives **bit-identical** results to dense stepping (tested).
* The per-element coefficients of F and B (their growth, carrying capacity and
  diffusion folded into a, dt·G/L, dt·D) are computed only on the boxes that
  are stepped, block by block, and spatially correlated terms are drawn there
  (:class:`core.model.fields.CorrelatedTerm`): every operation is elementwise or, for
  the correlated noise, position by position, so a block gets the bits of the
  whole-grid computation. A box that does not change between intervals keeps
  its compiled patch.
* Every few steps, deviations below ``cutoff`` × healthy value are set to exactly
  healthy (in both modes), a minimum viable population.
* Large boxes (the dense whole grid, large active regions) can be stepped on several
  threads (``threads``), each taking a contiguous group of row blocks; each element
  gets the same float32 operations, so the result does not depend on the thread
  count (tested).

The stepping itself is :mod:`core.model.kernel`: this module validates the arguments,
draws the random fields, and composes the kernel's coefficient folder
(:class:`~core.model.kernel.CoefficientFolder`), active-tile tracker
(:class:`~core.model.kernel.ActiveTiles`) and stepper (:class:`~core.model.kernel.Stepper`)
over one explicit :class:`~core.model.kernel.KernelState`.
"""
from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .fields import CorrelatedTerm, sample_sparse_events, sample_term
from .kernel import (F32, FIELDS, FLUSH_EVERY, LAZY_TERMS, LIMIT, REACTION_LIMIT, TILE, ActiveTiles,
                     CoefficientFolder, KernelState, MutationEvents, NonFinite, Stepper, healthy, mark_tiles,
                     nonzero_elements, thresholds)
from .params import TERM_NAMES, ModelParams, TermSpec
from .seeding import Seed, apply_seeds, seed_window

__all__ = ["SimulationResult", "SimulationJob", "Cancelled", "NumericalError", "run",
           "stability_substeps", "default_threads", "threads_arg", "TILE", "MAX_THREADS"]

# The population whose equation a term belongs to (terms of populations that are
# never stepped are not sampled).
_OWNER = {"E": "M", "P_md": "M", "D_m": "M", "P_nb": "N", "P_nf": "N", "P_nw": "N", "S_bn": "N",
          "S_fn": "N", "S_wn": "N", "D_n": "N", "P_wb": "W", "S_bw": "W", "S_fw": "W", "S_nw": "W",
          "D_w": "W", "P_fb": "F", "G_f": "F", "L_f": "F", "S_bf": "F", "S_nf": "F", "S_wf": "F",
          "D_f": "F", "G_b": "B", "L_b": "B", "S_fb": "B", "S_nb": "B", "S_wb": "B", "D_b": "B"}


MAX_THREADS = 256


def default_threads(cpus: int | None = None) -> int:
    """Threads used when none are asked for: half the cores, at most 4, and one below 4
    cores. Half, because the caller (Blender's interface, a render) usually needs the
    other cores; one on small machines, where a second stepping thread loses as soon as
    the other core is busy (measurements in docs/model.md, *Workers*).
    """
    n = os.cpu_count() if cpus is None else cpus
    n = n or 1
    return 1 if n < 4 else min(n // 2, 4)


def threads_arg(threads: int | None) -> int:
    """The thread count: ``threads``, or (None) ``PIGMENT_THREADS``, else :func:`default_threads`."""
    name = "threads"
    if threads is None:
        env = os.environ.get("PIGMENT_THREADS")
        if env is None or not env.strip():
            return default_threads()
        name = "PIGMENT_THREADS"
        try:
            threads = int(env)
        except ValueError:
            threads = env
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or \
            not 1 <= threads <= MAX_THREADS:
        raise ValueError(f"{name} = {threads!r} must be an integer in [1, {MAX_THREADS}] "
                         "(or None: PIGMENT_THREADS, else default_threads())")
    return int(threads)


class Cancelled(Exception):
    """The caller's ``cancel`` callback asked the simulation to stop."""


class NumericalError(ValueError):
    """NaN or infinity appeared in the state; the message names field and step."""


@dataclass
class SimulationResult:
    """Output of :func:`run`: the five fields (float32, (H, W)) after ``steps`` steps.

    ``snapshots`` holds ``(step, M)`` every ``snapshot_every`` steps (growth over
    time, thesis §4.4, Fig. 4.1). ``age`` is ``steps × dt`` in thesis steps.
    ``stats`` reports sub-steps, the element-steps actually computed, time, the boxes
    built (``boxes_built``), the most threads and row blocks one box used (``threads``,
    ``row_blocks``) and the fraction of the grid whose lazily folded coefficients were
    computed (``coefficients_computed``).
    """

    M: np.ndarray
    N: np.ndarray
    W: np.ndarray
    F: np.ndarray
    B: np.ndarray
    steps: int
    snapshots: list[tuple[int, np.ndarray]] = field(default_factory=list)
    age: float = 0.0
    stats: dict = field(default_factory=dict)

    def fields(self) -> dict[str, np.ndarray]:
        return {"M": self.M, "N": self.N, "W": self.W, "F": self.F, "B": self.B}


def stability_substeps(params: ModelParams, on_unstable: str = "substep") -> int:
    """Sub-steps per step so that max(D)·dt ≤ the stencil limit (0.25 for 5-point).

    Also keeps max(P_md, G_f, G_b)·dt ≤ 1. With ``on_unstable="raise"`` a
    ValueError naming the offending term is raised instead (thesis §4.3 uses
    forward Euler; these are its stability bounds).
    """
    limit = LIMIT[params.laplacian]
    worst, key = 0.0, ""
    for name in ("D_m", "D_n", "D_w", "D_f", "D_b"):
        r = params.term(name).max * params.dt / limit
        if r > worst:
            worst, key = r, name
    for name in ("P_md", "G_f", "G_b"):
        r = params.term(name).max * params.dt / REACTION_LIMIT
        if r > worst:
            worst, key = r, name
    if worst <= 1.0:
        return 1
    if on_unstable == "raise":
        lim = limit if key.startswith("D_") else REACTION_LIMIT
        raise ValueError(f"{key}·dt = {params.term(key).max * params.dt:g} exceeds the explicit-Euler "
                         f"stability limit {lim:g} ({params.laplacian}); lower dt or {key}, or allow sub-steps")
    if on_unstable != "substep":
        raise ValueError(f"on_unstable = {on_unstable!r} is not one of substep, raise")
    return int(math.ceil(worst - 1e-9))


class SimulationJob:
    """A simulation advanced in chunks, for user interfaces (thesis §4.3–4.4).

    Same arguments as :func:`run`. Call :meth:`advance` until it returns True,
    then :meth:`result`. ``progress`` is the fraction of steps done. Set ``history``
    to a list to have ``(step, M)`` appended after every interval (at most
    ``FLUSH_EVERY`` steps apart; growth stages of one run, thesis §4.4): it does not
    change how the steps are cut into intervals, so no result changes. The stepping
    threads are stopped when the job finishes, by :meth:`close` (call it when
    abandoning a job early), or when the job is garbage collected.
    """

    def __init__(self, params: ModelParams, shape: tuple[int, int], steps: int, seed: int = 0,
                 seeds: Sequence[Seed] = (), mask: np.ndarray | None = None,
                 snapshot_every: int | None = None, *,
                 initial: Mapping[str, np.ndarray] | None = None,
                 mode: Literal["auto", "dense", "sparse"] = "auto",
                 on_unstable: Literal["substep", "raise"] = "substep",
                 threads: int | None = None) -> None:
        self.threads = threads_arg(threads)
        if not isinstance(params, ModelParams):
            raise ValueError(f"params must be a ModelParams, got {type(params).__name__}")
        try:
            if len(shape) != 2:
                raise TypeError
            H, W = int(shape[0]), int(shape[1])
            if H != shape[0] or W != shape[1]:
                raise TypeError
        except (TypeError, IndexError, ValueError):
            raise ValueError(f"shape = {shape!r} must be two integers (rows, columns)") from None
        if not (1 <= H <= 1 << 15 and 1 <= W <= 1 << 15):
            raise ValueError(f"shape = {shape!r} is outside the allowed range [1, 32768] per axis")
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise ValueError(f"steps = {steps!r} must be an integer >= 0")
        if snapshot_every is not None and (isinstance(snapshot_every, bool)
                                           or not isinstance(snapshot_every, (int, np.integer))
                                           or snapshot_every < 1):
            raise ValueError(f"snapshot_every = {snapshot_every!r} must be an integer >= 1 or None")
        if mode not in ("auto", "dense", "sparse"):
            raise ValueError(f"mode = {mode!r} is not one of auto, dense, sparse")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed = {seed!r} must be an integer >= 0")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (H, W):
                raise ValueError(f"mask has shape {mask.shape}, the grid is {(H, W)}")
            mask = mask.astype(bool)
        self.params, self.shape, self.steps, self.mode = params, (H, W), int(steps), mode
        self.mask, self.snapshot_every = mask, snapshot_every
        self.step_index = 0
        self.snapshots: list[tuple[int, np.ndarray]] = []
        # (step, M) after every interval when set to a list (growth stages from one run,
        # core.surface.simulate.ClusterRun): the intervals themselves are not changed, so
        # recording changes no result (tested)
        self.history: list[tuple[int, np.ndarray]] | None = None
        self.substeps = stability_substeps(params, on_unstable)
        self._elapsed = 0.0
        self._seed = int(seed)
        self._rng_step = np.random.default_rng(np.random.SeedSequence([self._seed, 1000]))
        seeds = list(seeds)
        for i, s in enumerate(seeds):
            if not isinstance(s, Seed):
                raise ValueError(f"seeds[{i}] must be a Seed, got {type(s).__name__}")
            s.validate((H, W), where=f"seeds[{i}]")
        if initial is None:
            state = None   # healthy skin: built directly as zero deviations (no full-grid copies)
        else:
            state = {k: np.asarray(initial[k], F32) for k in FIELDS}
            for k in FIELDS:
                if state[k].shape != (H, W):
                    raise ValueError(f"initial[{k!r}] has shape {state[k].shape}, the grid is {(H, W)}")
            state = apply_seeds(state, seeds, mask)
            for k in FIELDS:
                if not np.all(np.isfinite(state[k])):
                    raise NumericalError(f"initial field {k} contains NaN or infinity")
        self._seeds = seeds
        self._setup(state)

    # ------------------------------------------------------------------ setup
    def _setup(self, state: dict[str, np.ndarray] | None) -> None:
        """Populations, random fields, coefficients, the kernel state and its first tiles."""
        p, (H, W), mask = self.params, self.shape, self.mask
        self.dt_sub = p.dt / self.substeps
        if mask is not None and state is not None:
            for k in FIELDS:   # outside the mask: healthy and untouched
                state[k][~mask] = healthy(k, p.M0, p.N0)
        self.on = on = self._populations(state)
        self._vals = vals = self._sample_terms(on)
        self._folder = CoefficientFolder(p, (H, W), mask, self.dt_sub, on, self._events_fixed)
        coefficients = self._folder.build(vals)
        # Global state: padded (H+2, W+2) deviations from healthy (0 = healthy).
        G = {}
        for k in FIELDS:
            if on[k]:
                a = np.zeros((H + 2, W + 2), F32)   # lazily zeroed pages: untouched = healthy
                if state is not None:
                    a[1:-1, 1:-1] = state[k] - F32(healthy(k, p.M0, p.N0))
                G[k] = a
        if self._dense_resampled or self.substeps >= TILE:
            self.mode = "dense"   # coefficients redrawn every interval / a step spreads beyond a tile
        periodic = mask is None
        self._state = KernelState(shape=(H, W), laplacian=p.laplacian, periodic=periodic, M0=p.M0, N0=p.N0,
                                  fields=G, coefficients=coefficients,
                                  thresholds=thresholds(p.cutoff, p.M0, p.N0, p.min_population),
                                  track_tiles=self.mode != "dense")
        if state is None:
            self._apply_seeds_to_deviations()
        self._static = {k: (state[k] if state is not None else None) for k in FIELDS if not on[k]}
        self._tiles = ActiveTiles((H, W), periodic, coefficients.forced)
        self._events = MutationEvents(p, (H, W), self._events_resampled, on, mask, self.dt_sub, self._rng_step)
        self._stepper = Stepper(self._state, self.threads, ensure=self._folder.ensure, fit=self._tiles.fit_boxes)
        self._tiles.update(self._initial_tiles(state is None))

    def _populations(self, state: dict[str, np.ndarray] | None) -> dict[str, bool]:
        """The populations that can ever differ from healthy skin (decided from the term
        specs and the seeds or initial state, before sampling); the others are not stepped."""
        p = self.params
        nz = {n: not p.term(n).is_zero for n in TERM_NAMES}
        if state is None:
            seeded = [s for s in self._seeds if s.fraction > 0]
            has = {k: any(s.population == k for s in seeded) for k in ("W", "F", "B")}
            dev_n = bool(seeded)
        else:
            has = {k: bool(np.any(state[k])) for k in ("W", "F", "B")}
            dev_n = bool(np.any(state["N"] != p.N0))
        on = {"M": True}
        on["W"] = has["W"] or nz["P_nw"]
        on["F"] = has["F"] or nz["P_nf"]
        on["B"] = has["B"] or nz["P_nb"] or (nz["P_fb"] and on["F"]) or (nz["P_wb"] and on["W"])
        on["N"] = dev_n or nz["P_nb"] or nz["P_nf"] or nz["P_nw"] or \
            any(nz[f"S_{y}n"] and on[y.upper()] for y in ("b", "f", "w"))
        return on

    def _sample_terms(self, on: Mapping[str, bool]) -> dict[str, object]:
        """Every term's value: a scalar, an (H, W) float32 field, a lazily drawn
        :class:`~core.model.fields.CorrelatedTerm`, or 0 for sparse mutation terms (drawn
        as events: once into ``_events_fixed``, or every step when listed in
        ``_events_resampled``); terms redrawn every step are listed in ``_dense_resampled``."""
        p, (H, W) = self.params, self.shape
        vals: dict[str, object] = {}
        self._events_fixed: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._events_resampled: list[str] = []
        self._dense_resampled: list[str] = []
        # Each term has its own random stream, so skipping the terms of populations that
        # are never stepped changes nothing else (deterministic for a seed).
        for i, name in enumerate(TERM_NAMES):
            spec: TermSpec = p.term(name)
            if spec.is_zero or not on[_OWNER[name]]:
                vals[name] = 0.0
                continue
            rng = np.random.default_rng(np.random.SeedSequence([self._seed, i]))
            if name.startswith("P_") and spec.kind == "sparse":
                vals[name] = 0.0  # applied as sparse events
                if spec.resample:
                    self._events_resampled.append(name)
                else:
                    self._events_fixed[name] = sample_sparse_events(spec, H * W, rng)
            elif name in LAZY_TERMS and spec.correlation > 0 and spec.kind in ("uniform", "bimodal") \
                    and not spec.resample and p.diffusion_form == "literal":
                vals[name] = CorrelatedTerm(spec, (H, W), rng)   # drawn where boxes are
            else:
                if spec.resample and spec.kind != "constant":
                    self._dense_resampled.append(name)
                vals[name] = sample_term(spec, (H, W), rng, name)
        if self._dense_resampled:     # coefficients are rebuilt every interval: draw once
            vals = {n: x.whole() if isinstance(x, CorrelatedTerm) else x for n, x in vals.items()}
        return vals

    def _initial_tiles(self, healthy_start: bool) -> np.ndarray:
        """The tiles that differ from healthy skin at the start (healthy skin and seeds:
        only the seeds' windows can differ)."""
        H, W = self.shape
        G = self._state.fields
        if not healthy_start:
            return self._tiles.tiles_of(nonzero_elements(G, self.shape))
        nz = np.zeros(self._tiles.tiles_shape, bool)
        for s in self._seeds:
            rs, cs, _ = seed_window(s, self.shape)
            box = (rs.start // TILE * TILE, min(-(-rs.stop // TILE) * TILE, H),
                   cs.start // TILE * TILE, min(-(-cs.stop // TILE) * TILE, W))
            mark_tiles(nz, box[0], box[2], nonzero_elements(G, self.shape, box))
        return nz

    # --------------------------------------------------------------- stepping
    def _run_interval(self, n_steps: int) -> None:
        """Step n_steps (n_steps·substeps < TILE sub-steps) on the active boxes or densely."""
        if self._dense_resampled:     # terms redrawn every interval: new coefficients
            for name in self._dense_resampled:
                self._vals[name] = sample_term(self.params.term(name), self.shape, self._rng_step, name)
            self._stepper.set_coefficients(self._folder.build(self._vals))
        events, extra = self._events.interval(n_steps, self._state.coefficients.events_step,
                                              self._tiles.tiles_shape)
        boxes = self._tiles.plan(extra, self.mode)
        try:
            active = self._stepper.interval(events, boxes, self.substeps, self._tiles.tiles_shape)
        except NonFinite as e:
            raise NumericalError(
                f"field {e.field} became NaN or infinite by step {self.step_index} "
                f"(dt = {self.params.dt:g}); check parameters far outside thesis Table 4.1") from None
        if active is not None:
            self._tiles.update(active)

    # ------------------------------------------------------------------ API
    @property
    def progress(self) -> float:
        return 1.0 if self.steps == 0 else self.step_index / self.steps

    @property
    def done(self) -> bool:
        return self.step_index >= self.steps

    def _interval_steps(self) -> int:
        n = max(1, FLUSH_EVERY // self.substeps) if self.substeps < TILE else 1
        n = min(n, self.steps - self.step_index)
        if self.snapshot_every:
            n = min(n, self.snapshot_every - self.step_index % self.snapshot_every)
        return n

    def advance(self, max_seconds: float = 0.05) -> bool:
        """Run steps for about ``max_seconds`` (at least one interval); True when finished."""
        t0 = time.perf_counter()
        while not self.done:
            n = self._interval_steps()
            self._run_interval(n)
            self.step_index += n
            if self.snapshot_every and self.step_index % self.snapshot_every == 0:
                self.snapshots.append((self.step_index, self._field("M")))
                if self.history is not None:
                    self.history.append(self.snapshots[-1])
            elif self.history is not None:
                self.history.append((self.step_index, self._field("M")))
            if time.perf_counter() - t0 >= max_seconds:
                break
        self._elapsed += time.perf_counter() - t0
        if self.done:
            self.close()
        return self.done

    def close(self) -> None:
        """Stop the stepping threads (the state and :meth:`result` stay available)."""
        self._stepper.close()

    def _apply_seeds_to_deviations(self) -> None:
        """apply_seeds on the healthy state, written straight into the deviation arrays."""
        N0 = F32(self.params.N0)
        for s in self._seeds:
            rs, cs, m = seed_window(s, self.shape)
            if self.mask is not None:
                m = m & self.mask[rs, cs]
            rs1, cs1 = slice(rs.start + 1, rs.stop + 1), slice(cs.start + 1, cs.stop + 1)
            G = self._state.fields
            n = G["N"][rs1, cs1]
            moved = ((n[m] + N0) * F32(s.fraction)).astype(F32)
            n[m] -= moved
            G[s.population][rs1, cs1][m] += moved

    def _field(self, k: str, sync: bool = True) -> np.ndarray:
        p = self.params
        if sync:
            self._stepper.sync()
        G = self._state.fields
        if k not in G:
            if self._static[k] is None:
                v = healthy(k, p.M0, p.N0)
                return np.zeros(self.shape, F32) if v == 0 else np.full(self.shape, v, F32)
            return self._static[k].copy()
        x = G[k][1:-1, 1:-1] + F32(healthy(k, p.M0, p.N0))
        if k == "M" and not self._state.coefficients.clamp["M"]:
            np.maximum(x, 0.0, out=x)   # rounding-level negatives of the unclamped M update
        return x

    def result(self) -> SimulationResult:
        H, W = self.shape
        self._stepper.sync()      # once for the five fields
        st = self._stepper
        return SimulationResult(
            **{k: self._field(k, sync=False) for k in FIELDS}, steps=self.step_index,
            snapshots=list(self.snapshots), age=self.step_index * self.params.dt,
            stats={"substeps": self.substeps, "seconds": self._elapsed,
                   "element_steps": st.element_steps,
                   "dense_element_steps": self.step_index * self.substeps * H * W,
                   "populations_stepped": [k for k in FIELDS if k in self._state.fields],
                   "boxes_built": st.patches_built, "threads": st.most_threads, "row_blocks": st.most_blocks,
                   "coefficients_computed": self._folder.filled_fraction})


def run(params: ModelParams, shape: tuple[int, int], steps: int, seed: int = 0,
        seeds: Sequence[Seed] = (), mask: np.ndarray | None = None,
        snapshot_every: int | None = None,
        progress: Callable[[float], None] | None = None,
        cancel: Callable[[], bool] | None = None, *,
        initial: Mapping[str, np.ndarray] | None = None,
        mode: Literal["auto", "dense", "sparse"] = "auto",
        on_unstable: Literal["substep", "raise"] = "substep",
        chunk_seconds: float = 0.05, threads: int | None = None) -> SimulationResult:
    """Simulate the thesis' model (§4.3) on an (H, W) grid for ``steps`` steps.

    Parameters
    ----------
    params : ModelParams
        Every term of §4.3 (Table 4.1 defaults) and the numerical settings.
    shape : (H, W)
        Grid size in elements.
    steps : int
        Number of steps; the age in thesis steps is ``steps × params.dt``.
    seed : int
        Seed of every random field; the same inputs give bit-identical results.
    seeds : sequence of Seed
        Initial mutations (a fraction of N turned into F, B or W).
    mask : (H, W) bool, optional
        Elements outside take no part and exchange nothing with those inside
        (no-flux); without a mask the boundaries are periodic (thesis §4.3).
    snapshot_every : int, optional
        Keep ``(step, M)`` every so many steps.
    progress : callable(float), optional
        Called with the fraction done after every chunk.
    cancel : callable() -> bool, optional
        Polled after every chunk; True raises :class:`Cancelled`.
    initial : mapping, optional
        Initial M, N, W, F, B instead of the healthy state (continue a run).
    mode : {"auto", "dense", "sparse"}
        Active-tile stepping (auto/sparse) or every element (dense); same result.
    on_unstable : {"substep", "raise"}
        What to do when max(D)·dt exceeds the explicit-Euler limit.
    threads : int, optional
        Threads that step large boxes (row blocks in parallel, same result for any
        count); None: the ``PIGMENT_THREADS`` environment variable, else
        :func:`default_threads`.

    Returns
    -------
    SimulationResult
    """
    job = SimulationJob(params, shape, steps, seed, seeds, mask, snapshot_every,
                        initial=initial, mode=mode, on_unstable=on_unstable, threads=threads)
    try:
        while True:
            if cancel is not None and cancel():
                raise Cancelled(f"simulation cancelled at step {job.step_index} of {job.steps}")
            finished = job.advance(chunk_seconds)
            if progress is not None:
                progress(job.progress)
            if finished:
                break
    finally:
        job.close()
    return job.result()
