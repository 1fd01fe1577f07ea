"""Lesions grown on a character's skin and composited into its base-colour textures.

"One click adds age spots": mesh arrays and base-colour textures in; textures with lesions, a
density map (M, thesis §4.3) and lesion ids out, at real size in millimetres and continuous
across UV seams and across texture targets. The pipeline is a line of stage functions, each
public and testable alone (docs/surface.md):

1. :func:`place` — seed sites on the surface by a placement rule
   (:data:`core.surface.placement.PLACEMENT_METHODS`: sun exposure, vertex-group weights, all
   skin, given points); a diameter in mm per lesion (log-uniform) and elements per mm per
   site (thesis §5.2).
2. :func:`cluster` — lesions whose patches overlap are simulated in *one* grid, so
   neighbouring lesions grow into each other and merge (thesis §4.4, "two small lesions grow
   and agglutinate"); each grid is laid on the surface around its cluster
   (:mod:`core.surface.clusters`).
3. :func:`simulate` — each cluster's grid run with the preset's model at the element scale
   that keeps the lesion size in mm, held to its size by the stop rule
   (:class:`core.surface.simulate.SizeStop`).
4. :func:`resample` — each cluster's M sampled bilinearly at the texels of every target whose
   3-D point lies in the patch (thesis §5.2), so a lesion continues across UV seams and
   across targets; ids are given per visible lesion, the same in every target.
5. :func:`composite` — colour (thesis §5.3) by the colour model
   (:data:`core.render.colour_models.COLOUR_MODELS`) with one M_max for all lesions of all
   targets; the output maps (:data:`core.surface.outputs.OUTPUT_MAPS`) of one target.
6. :func:`pad` — island padding around the changed texels, one loop over the maps.
7. :func:`write` — the maps to files, one loop over the maps.

A *texture target* (:class:`TextureTarget`) is a subset of the mesh's triangles with their UVs
in 0–1 and a base image with its encoding: the whole mesh and its texture, one material
slot's faces, or one UDIM tile's faces with UVs shifted into 0–1. One placement and one
simulation serve every target (:func:`texture_lesions_targets`); :func:`texture_lesions` is
the single-texture case. :class:`TargetsJob` / :class:`LesionJob` run the same stages in
slices for modal operators (progress, cancel). Cost follows the lesions: nothing is done per
texel of the whole atlas except the output maps.
"""
from __future__ import annotations

import importlib
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator, Sequence

import numpy as np

from ..model.simulation import Cancelled
from .clusters import Cluster, plan_clusters
from .composite import (CompositedTexels, MergedTexels, colour_texels, common_M_max,
                        lesion_shades, pad_maps)
from .outputs import compute_maps, map_names, write_maps
from .placement import body_region_of_points, place_sites
from .resample import (ClusterTexels, PatchField, SurfaceGeometry, SurfaceIndex, merge_clusters,
                       resample_cluster, resample_cluster_grids)
from .settings import LesionSettings, PatchSpec, TextureResult
from .simulate import (ClusterRun, PresetSimulator, SimulatedCluster, check_stages,
                       colour_variation_term, irregularity_term, simulate_cluster)
from .texels import MeshArrays
from .tiles import count_nonzero

__all__ = ["DEPENDENCIES", "import_dependencies",
           "LesionSettings", "TextureResult", "PatchSpec", "TextureTarget", "Placement",
           "ResampledCluster", "LesionTexels", "place", "cluster", "simulate", "resample", "resample_stages",
           "composite", "pad", "write", "TargetsJob", "LesionJob", "texture_lesions",
           "texture_lesions_targets", "Cancelled", "irregularity_term", "colour_variation_term",
           "lesion_shades"]


#: What the stages import on first use (scipy's graphs, k-d trees, image filters and special
#: functions: ~0.3 s and ~47 MB at once): :func:`import_dependencies` imports them ahead.
DEPENDENCIES = ("scipy.sparse.csgraph", "scipy.spatial", "scipy.ndimage", "scipy.special")


def import_dependencies() -> None:
    """Import :data:`DEPENDENCIES` now (the add-on does it in a thread while Blender decodes
    and hands out the base colour's pixels, so a session's first click does not wait for
    them afterwards). Changes no result."""
    for name in DEPENDENCIES:
        importlib.import_module(name)


@dataclass(frozen=True)
class TextureTarget:
    """One texture the lesions are composited into.

    Attributes
    ----------
    base_rgb : (H, W, 3) or (H, W, 4) array, row 0 = top (v = 1): floats in [0, 1], or
        uint8 8-bit codes k standing for ``float32(k) * float32(1/255)``
        (:func:`core.io.codes.codes_to_float`, what Blender's ``pixels`` give for a byte
        image): the same base as either gives the same output bytes, and codes take a
        quarter of the memory (floats are made only at the lesion texels and in the colour
        map's tiles). Kept by reference, never modified.
    encoding : {"srgb", "linear"}, how ``base_rgb`` is encoded (Blender byte images: sRGB;
        float images: linear).
    triangles : (n,) int indices into ``mesh.triangles``, or None for all.
    tri_uvs : (n, 3, 2) UVs of those triangles in [0, 1] (a UDIM tile's shifted by its
        tile offset), or None for ``mesh.tri_uvs``. Islands must not overlap within a target.
    name : label carried to the :class:`TextureResult` (a material, a UDIM tile number).
    """

    base_rgb: np.ndarray
    encoding: str
    triangles: np.ndarray | None = None
    tri_uvs: np.ndarray | None = None
    name: str = ""

    def checked(self) -> np.ndarray:
        """The base image, after checking it and the encoding (ValueError naming them)."""
        img = np.asarray(self.base_rgb)
        if img.ndim != 3 or img.shape[2] not in (3, 4) or img.shape[0] < 2 or img.shape[1] < 2:
            raise ValueError(f"base_rgb must have shape (H, W, 3) or (H, W, 4) with H, W >= 2, "
                             f"got {img.shape}")
        if img.dtype.kind != "f" and img.dtype != np.uint8:
            raise ValueError(f"base_rgb must be a float image in [0, 1] or uint8 8-bit codes, "
                             f"got dtype {img.dtype}")
        if self.encoding not in ("srgb", "linear"):
            raise ValueError(f"encoding must be 'srgb' or 'linear', got {self.encoding!r}")
        return img


@dataclass
class Placement:
    """Stage 1's result: seed sites, their diameters and elements per mm, excluded skin."""

    sites: object                 # SurfaceSites
    diameters_mm: np.ndarray      # (n,)
    elements_per_mm: np.ndarray   # (n,) at each site (thesis §5.2)
    default_epm: float            # the settings' elements per mm (no site: the report's)
    exclusion: np.ndarray | None  # (V,) in [0, 1]: lesions fade to nothing there
    eligible_mm2: float
    requested: int
    warnings: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.sites)


def _elements_per_mm(region: str | None) -> float:
    from ..render.scale import elements_per_mm

    return float(elements_per_mm(region))


def place(mesh: MeshArrays, settings: LesionSettings) -> Placement:
    """Stage 1: seed sites (``settings.placement``), diameters (log-uniform in
    ``diameter_mm``, seeded) and elements per mm at each site (thesis §5.2)."""
    st = settings
    auto_region = st.elements_per_mm is None and st.body_region == "auto"
    epm = (float(st.elements_per_mm) if st.elements_per_mm is not None
           else _elements_per_mm(None if auto_region else st.body_region))
    placed = place_sites(mesh, st)
    n = len(placed.sites)
    rng = np.random.default_rng([st.seed, 0x5EED])
    lo, hi = st.diameter_mm
    diam = np.exp(rng.uniform(math.log(lo), math.log(hi), n)) if n else np.zeros(0)
    site_epm = np.full(n, epm)
    if auto_region and n:
        site_epm = np.array([_elements_per_mm(r)
                             for r in body_region_of_points(mesh, placed.sites.points_mm)])
    return Placement(placed.sites, diam, site_epm, epm, placed.exclusion, placed.eligible_mm2,
                     placed.requested, list(placed.warnings))


def cluster(placement: Placement, settings: LesionSettings, simulator) -> list[Cluster]:
    """Stage 2: group overlapping lesions and lay one patch grid per group (thesis §4.4)."""
    return plan_clusters(placement.sites, placement.diameters_mm, placement.elements_per_mm,
                         settings, simulator)


def simulate(cl: Cluster, simulator, settings: LesionSettings) -> SimulatedCluster:
    """Stage 3: one cluster's grid simulated and held to its size (one call; the chunked
    form is :class:`core.surface.simulate.ClusterRun`)."""
    return simulate_cluster(cl, simulator, settings)


@dataclass
class ResampledCluster:
    """Stage 4's result for one cluster: its prepared grid (None when no target shows the
    patch) and its lesion texels in each target."""

    field: PatchField | None
    texels: list[ClusterTexels]


def resample(geos: Sequence[SurfaceGeometry], cl: Cluster, simulated: SimulatedCluster,
             M_d: float, settings: LesionSettings,
             exclusion: np.ndarray | None = None) -> ResampledCluster:
    """Stage 4: the cluster's M at the texels of every target (thesis §5.2)."""
    fld, tex = resample_cluster(list(geos), cl, simulated.M, M_d, settings.normal_agreement,
                                vertex_exclusion=exclusion)
    return ResampledCluster(fld, tex)


def resample_stages(geos: Sequence[SurfaceGeometry], cl: Cluster, grids: Sequence[SimulatedCluster],
                    M_d: float, settings: LesionSettings,
                    exclusion: np.ndarray | None = None) -> list[ResampledCluster]:
    """Stage 4 for several grids of one cluster (growth stages of one run, thesis §4.4): the
    patch's texels are found once; each grid is prepared and sampled there as
    :func:`resample` does (the same arrays, grid by grid)."""
    return [ResampledCluster(fld, tex) for fld, tex in resample_cluster_grids(
        list(geos), cl, [sc.M for sc in grids], M_d, settings.normal_agreement,
        vertex_exclusion=exclusion)]


class LesionTexels:
    """The clusters' resampled texels gathered per target, with one lesion id per visible
    region of a grid (the same in every target; from the seeds it holds, :meth:`_ids_for`).

    ``stage_fraction``: the growth stage these texels show (k/N of a bake, 1 for a still);
    a record's ``target_diameter_mm`` is the seeds' diameters at that stage."""

    def __init__(self, n_targets: int, with_exclusion: bool, n_seeds: int = 0,
                 stage_fraction: float = 1.0):
        self.flat = [[] for _ in range(n_targets)]
        self.mval = [[] for _ in range(n_targets)]
        self.ids = [[] for _ in range(n_targets)]
        self.excl = [[] for _ in range(n_targets)] if with_exclusion else None
        self.sizes: dict[int, float] = {}
        self.meta: dict[int, dict] = {}
        self.n_seeds = int(n_seeds)
        self.stage_fraction = float(stage_fraction)
        self.next_fresh = 1

    def add(self, rc: ResampledCluster, cl: Cluster | None = None, steps: int | None = None) -> None:
        used = np.unique(np.concatenate([t.local_id for t in rc.texels]))
        new_ids = self._ids_for(used, rc.field, cl, steps)
        for i, t in enumerate(rc.texels):
            self.flat[i].append(t.flat)
            self.mval[i].append(t.mval)
            if self.excl is not None:
                self.excl[i].append(t.exclusion)
            ids = new_ids[np.searchsorted(used, t.local_id)] if t.local_id.size else t.local_id
            self.ids[i].append(np.asarray(ids, np.int32).ravel())
        if used.size:
            self.sizes.update(zip(new_ids.tolist(), rc.field.region_mm[used].tolist()))

    def _ids_for(self, used: np.ndarray, field, cl: Cluster | None, steps: int | None) -> np.ndarray:
        """The lesion id of each region label in ``used``, and its record in :attr:`meta`.

        A region's id is 1 + the index of the first placed seed it holds (stable across growth
        stages and re-runs with the same seed: lesions that coalesce keep the id of their
        first seed, thesis §4.4); a region holding no seed gets a fresh id after all seeds.
        """
        out = np.zeros(used.size, np.int64)
        held_by = [np.zeros(0, int)] * used.size
        if cl is not None and field is not None and self.n_seeds:
            n = field.labels.shape[0]
            rc = np.clip(np.rint(cl.spec.sites_rc).astype(int), 0, n - 1)
            seed_label = field.labels[rc[:, 0], rc[:, 1]]
            held_by = [np.flatnonzero(seed_label == label) for label in used.tolist()]
        for k, held in enumerate(held_by):
            if held.size:
                out[k] = 1 + int(cl.members[held].min())
            else:
                out[k] = self.n_seeds + self.next_fresh
                self.next_fresh += 1
            if cl is not None:
                self.meta[int(out[k])] = {
                    "seeds": sorted(int(cl.members[j]) for j in held),
                    "target_diameter_mm": [round(float(cl.spec.diameters_mm[j]) * self.stage_fraction, 3)
                                           for j in held],
                    "age_steps": None if steps is None else int(steps),
                    "elements_per_mm": round(float(cl.spec.elements_per_mm), 3),
                    "element_scale": round(float(cl.spec.element_scale), 4)}
        return out

    def merged(self, i: int, M_d: float) -> MergedTexels:
        """Target ``i``'s texels, one per texel: the stronger deviation from M_d wins."""
        out = merge_clusters(self.flat[i], self.mval[i], self.ids[i], M_d,
                             exclusion_parts=None if self.excl is None else self.excl[i])
        return MergedTexels(*out) if self.excl is not None else MergedTexels(*out, None)

    def lesion_sizes(self) -> np.ndarray:
        """(max id,) equal-area diameter in mm of each lesion at index id − 1 (0: no such id)."""
        out = np.zeros(max(self.sizes, default=0))
        for i, d in self.sizes.items():
            out[i - 1] = d
        return out


def composite(target: TextureTarget, merged: MergedTexels, sizes: np.ndarray, colour,
              settings: LesionSettings, M_d: float, M_max: float | None,
              timings: dict | None = None) -> tuple[dict[str, np.ndarray], CompositedTexels]:
    """Stage 5: colour one target's texels (thesis §5.3) and compute its output maps
    (``settings.outputs``). Returns ``(maps, coloured texels)``; the base is not modified.
    ``timings``, optional: seconds added to its "colour" and "output_arrays"."""
    t0 = time.perf_counter()
    tex = colour_texels(target.checked(), merged, sizes, colour, target.encoding, settings,
                        M_d, M_max)
    t1 = time.perf_counter()
    maps = compute_maps(tex, map_names(settings))
    if timings is not None:
        timings["colour"] = timings.get("colour", 0.0) + t1 - t0
        timings["output_arrays"] = timings.get("output_arrays", 0.0) + time.perf_counter() - t1
    return maps, tex


def pad(geo: SurfaceGeometry, maps: dict[str, np.ndarray], merged: MergedTexels,
        margin: int) -> None:
    """Stage 6: pad island borders near the changed texels, in place, every map."""
    if margin > 0 and merged.flat.size:
        pad_maps(geo, maps, merged.flat, margin)


def write(result: TextureResult, colour_path, data_path, fmt: str = "PNG8",
          alpha: bool = False) -> None:
    """Stage 7: write a result's maps (:func:`core.surface.outputs.write_maps`)."""
    write_maps(result.maps, colour_path, data_path, fmt, alpha)


class TargetsJob:
    """The stages for several texture targets, in slices for modal operators.

    ``advance(max_seconds)`` does a slice of the work and returns True when finished;
    ``progress`` runs 0..1; ``cancel()`` stops it and :meth:`result` then raises
    :class:`Cancelled`. The input arrays are never modified, so a cancelled job changes
    nothing.

    Parameters
    ----------
    mesh : MeshArrays
    targets : sequence of TextureTarget
    settings : LesionSettings
    simulator : object, optional
        Advanced/testing: the protocol of :class:`core.surface.simulate.PresetSimulator`
        (default: the preset's model).
    stages : sequence of float, optional
        Growth stages from one simulation (thesis §4.4): increasing fractions ending at 1
        (stage k of N: k/N). Every cluster is simulated once and recorded at each stage's
        step (:meth:`core.surface.simulate.ClusterRun.stage_steps`); each stage is then
        resampled and composited from its record with the last stage's M_max (one colour
        scale over the sequence). :meth:`stage_results` gives them; the last stage is the
        still of the same settings, byte for byte.
    """

    def __init__(self, mesh: MeshArrays, targets: Sequence[TextureTarget],
                 settings: LesionSettings = LesionSettings(), simulator=None,
                 stages: Sequence[float] = ()):
        self.stages = check_stages(stages)
        if not isinstance(mesh, MeshArrays):
            raise ValueError(f"mesh must be a MeshArrays, got {type(mesh).__name__}")
        self.targets = list(targets)
        if not self.targets:
            raise ValueError("targets is empty: give at least one TextureTarget")
        self.bases = [t.checked() for t in self.targets]
        self.mesh = mesh
        self.settings = settings.validate()
        self.simulator = simulator if simulator is not None else PresetSimulator(settings)
        # colour_model "preset": the preset's (simulator protocol: optional colour_model)
        self.settings = self.settings.with_colour_model(getattr(self.simulator, "colour_model", None))
        self.progress = 0.0
        self._slice = 0.05
        self._cancelled = False
        self._results: list[TextureResult] | None = None
        self._stage_results: list[list[TextureResult]] = []
        self._gen = self._run()

    def cancel(self) -> None:
        self._cancelled = True
        self._gen.close()

    @property
    def cancelled(self) -> bool:
        return self._cancelled

    def advance(self, max_seconds: float = 0.05) -> bool:
        """Work for about ``max_seconds``; True when finished (or cancelled)."""
        if self._results is not None or self._cancelled:
            return True
        self._slice = max(0.0, float(max_seconds))
        end = time.perf_counter() + self._slice
        for frac in self._gen:
            self.progress = frac
            if time.perf_counter() >= end:
                if self._results is not None:   # done at its last yield: free its frame now
                    self._gen.close()           # (the frame and self form a cycle)
                return self._results is not None
        return True

    def results(self) -> list[TextureResult]:
        """One TextureResult per target, in the targets' order."""
        if self._cancelled:
            raise Cancelled("lesion job was cancelled")
        if self._results is None:
            raise RuntimeError("result() called before advance() returned True")
        return self._results

    def stage_results(self) -> list[list[TextureResult]]:
        """With ``stages``: per stage, smallest first, one TextureResult per target (the
        last stage is :meth:`results`); without: ``[results()]``."""
        final = self.results()
        return self._stage_results[:-1] + [final] if self.stages else [final]


    # the driver: the stages in order, yielding progress between slices ----------------------
    def _run(self) -> Iterator[float]:
        st, sim, mesh = self.settings, self.simulator, self.mesh
        timings = dict(placement=0.0, simulation=0.0, rasterisation=0.0, output_arrays=0.0,
                       colour=0.0, padding=0.0)
        t_all = time.perf_counter()

        t0 = time.perf_counter()
        placement = place(mesh, st)
        warnings = placement.warnings
        index = SurfaceIndex.build(mesh)
        geos = [SurfaceGeometry.build(mesh, b.shape[:2], t.triangles, t.tri_uvs, index)
                for t, b in zip(self.targets, self.bases)]
        clusters = cluster(placement, st, sim)
        timings["placement"] += time.perf_counter() - t0
        yield 0.02

        M_d = float(sim.M_d)
        gathered = LesionTexels(len(geos), placement.exclusion is not None, len(placement))
        early = [LesionTexels(len(geos), placement.exclusion is not None, len(placement),
                              stage_fraction=f)
                 for f in self.stages[:-1]]        # growth stages before the last (the still)
        stage_steps = [[] for _ in early]
        steps_run, texel_mm = [], []
        total_work = sum(c.spec.steps * c.spec.shape[0] * c.spec.shape[1] for c in clusters) or 1
        done_work = 0
        for ci, cl in enumerate(clusters):
            t0 = time.perf_counter()
            work = cl.spec.steps * cl.spec.shape[0] * cl.spec.shape[1]
            run = ClusterRun(cl, sim, st, self.stages)
            base_frac = 0.02 + 0.88 * done_work / total_work
            while not run.advance(min(0.05, self._slice)):
                timings["simulation"] += time.perf_counter() - t0
                yield base_frac + 0.88 * work / total_work * run.progress
                t0 = time.perf_counter()
            simulated = run.result()
            steps_run.append(simulated.steps)
            timings["simulation"] += time.perf_counter() - t0
            done_work += work
            t0 = time.perf_counter()
            if self.stages:        # the patch's texels found once for every stage
                *rcs, rc = resample_stages(geos, cl, simulated.stages, M_d, st, placement.exclusion)
                for g, sc, ss, r in zip(early, simulated.stages, stage_steps, rcs):
                    g.add(r, cl, sc.steps)
                    ss.append(sc.steps)
            else:
                rc = resample(geos, cl, simulated, M_d, st, placement.exclusion)
            gathered.add(rc, cl, simulated.steps)
            if rc.field is not None:
                if rc.field.clipped:
                    warnings.append(f"cluster {ci + 1} grew to the edge of its patch and was "
                                    f"faded there (more steps than its diameter needs?)")
                tmm = rc.field.mm_per_texel
                texel_mm.append(tmm)
                smallest = float(cl.spec.diameters_mm.min())
                if smallest < 3 * tmm:
                    warnings.append(f"cluster {ci + 1}: {smallest:.1f} mm is under 3 texels "
                                    f"({tmm:.2f} mm per texel); use a larger texture")
            timings["rasterisation"] += time.perf_counter() - t0
            yield 0.02 + 0.88 * done_work / total_work

        results, M_max = self._finish(gathered, placement, geos, clusters, steps_run, texel_mm,
                                      warnings, timings, t_all, None)
        yield 0.95
        for k, (g, ss) in enumerate(zip(early, stage_steps)):   # the stages, from the same run
            stage = self._finish(g, placement, geos, clusters, ss, texel_mm, warnings, timings,
                                 None, M_max)[0]
            for r in stage:
                r.report.update(stage=k + 1, stages=len(self.stages))
            self._stage_results.append(stage)
            yield 0.95 + 0.05 * (k + 1) / len(self.stages)
        if self.stages:
            timings["total"] = time.perf_counter() - t_all
            for r in results:
                r.report.update(stage=len(self.stages), stages=len(self.stages))
        self._stage_results.append(results)
        self._results = results
        self.progress = 1.0
        yield 1.0


    def _finish(self, gathered: "LesionTexels", placement: Placement, geos, clusters, steps_run,
                texel_mm, warnings, timings: dict, t_all: float | None,
                M_max: float | None) -> tuple[list[TextureResult], float | None]:
        """Stages 5–6 and the report for the gathered texels of one simulation state (the
        still, or one growth stage with the still's ``M_max``): one TextureResult per target."""
        st, sim = self.settings, self.simulator
        M_d = float(sim.M_d)
        t0 = time.perf_counter()
        merged = [gathered.merged(i, M_d) for i in range(len(geos))]
        sizes = gathered.lesion_sizes()
        if M_max is None:            # (growth stages share the last stage's)
            M_max = common_M_max(merged, M_d)
        timings["rasterisation"] += time.perf_counter() - t0

        per_target = [composite(target, merged[i], sizes, sim.colour, st, M_d, M_max, timings)[0]
                      for i, target in enumerate(self.targets)]

        t0 = time.perf_counter()
        for geo, maps, mt in zip(geos, per_target, merged):
            pad(geo, maps, mt, st.padding)
        timings["padding"] += time.perf_counter() - t0
        if t_all is not None:
            timings["total"] = time.perf_counter() - t_all

        specs = [c.spec for c in clusters]
        n = len(placement)
        common = {
            "lesions_requested": int(placement.requested),
            "seeds_placed": n,
            "clusters": len(clusters),
            "diameters_mm": [round(float(d), 3) for d in placement.diameters_mm],
            "elements_per_mm": (sorted({round(s.elements_per_mm, 3) for s in specs})
                                or [placement.default_epm]),
            "element_scale": [round(s.element_scale, 4) for s in specs],
            "grid_shapes": [list(s.shape) for s in specs],
            "steps": steps_run,
            "mm_per_texel_median": float(np.median(texel_mm)) if texel_mm else None,
            "eligible_area_dm2": (placement.eligible_mm2 / 1e4
                                  if math.isfinite(placement.eligible_mm2) else None),
            "M_max": M_max,
            "timings": timings,
            "warnings": warnings,
            "targets": len(self.targets),
            "lesion_meta": {str(k): v for k, v in gathered.meta.items()},
        }
        results = []
        for i, maps in enumerate(per_target):
            lesions = int(np.unique(merged[i].ids).size)
            report = dict(common, lesions=lesions,
                          merged_seeds=int(n - lesions) if n else 0,
                          texels_changed=count_nonzero(maps["footprint"]))
            results.append(TextureResult(maps, report, self.targets[i].name))
        return results, M_max


class LesionJob(TargetsJob):
    """:class:`TargetsJob` for one texture (the mesh's UVs): ``result()`` is its
    TextureResult."""

    def __init__(self, mesh: MeshArrays, base_rgb: np.ndarray, encoding: str,
                 settings: LesionSettings = LesionSettings(), simulator=None,
                 stages: Sequence[float] = ()):
        super().__init__(mesh, [TextureTarget(base_rgb, encoding)], settings, simulator, stages)
        self.base = self.bases[0]
        self.encoding = encoding

    def result(self) -> TextureResult:
        return self.results()[0]


def _drive(job: TargetsJob, progress, cancel) -> None:
    while True:
        if cancel is not None and cancel():
            job.cancel()
            raise Cancelled("texture_lesions was cancelled")
        if job.advance(0.1):
            break
        if progress is not None:
            progress(job.progress)
    if progress is not None:
        progress(1.0)


def texture_lesions_targets(mesh: MeshArrays, targets: Sequence[TextureTarget],
                            settings: LesionSettings = LesionSettings(),
                            progress: Callable[[float], None] | None = None,
                            cancel: Callable[[], bool] | None = None,
                            simulator=None) -> list[TextureResult]:
    """Grow lesions on the mesh's skin once and composite them into several textures.

    One placement, one simulation per cluster; every target samples the same grids
    (prefiltered once for all targets' texels) with one M_max and one set of lesion ids,
    so a lesion across the border of two targets (two material slots, two UDIM tiles)
    continues from one texture into the other. Thesis §4.3–4.4 (simulation, merging
    lesions), §5.2 (scale), §5.3 (colour); docs/surface.md.

    Parameters
    ----------
    mesh : MeshArrays
        Positions in mm. Its ``tri_uvs`` are used only by targets without their own.
    targets : sequence of TextureTarget
    settings : LesionSettings
    progress : callable(float), optional — called with 0..1.
    cancel : callable() -> bool, optional — checked between work slices; True raises
        :class:`Cancelled` and nothing is returned (the inputs are never modified).
    simulator : optional, see :class:`TargetsJob`.

    Returns
    -------
    list of TextureResult, one per target, in order.
    """
    job = TargetsJob(mesh, targets, settings, simulator=simulator)
    _drive(job, progress, cancel)
    return job.results()


def texture_lesions(mesh: MeshArrays, base_rgb: np.ndarray, encoding: str,
                    settings: LesionSettings = LesionSettings(),
                    progress: Callable[[float], None] | None = None,
                    cancel: Callable[[], bool] | None = None, simulator=None) -> TextureResult:
    """Grow lesions on the mesh's skin and composite them into its base-colour texture.

    The single-target case of :func:`texture_lesions_targets`: the mesh's own UVs (in the
    0–1 tile, islands not overlapping, :func:`core.surface.texels.uv_islands_overlap`) on
    ``base_rgb`` ((H, W, 3) or (H, W, 4) float in [0, 1], or uint8 8-bit codes k standing
    for k·(1/255) as :class:`TextureTarget` says; row 0 = top) encoded as
    ``encoding`` ("srgb" or "linear"). Returns its TextureResult.
    """
    job = LesionJob(mesh, base_rgb, encoding, settings, simulator=simulator)
    _drive(job, progress, cancel)
    return job.result()
