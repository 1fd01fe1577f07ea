"""The add-on's one door into ``core/``: settings, jobs, presets, atlas (no bpy).

Operators and the batch script build a ``RunOptions`` and call ``start()``; a
job's ``advance(max_seconds)`` runs one chunk (modal operators call it on
timer ticks, background runs loop over it). A growth bake simulates the
lesions once and takes every stage from that run (core TargetsJob ``stages``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["RunOptions", "body_regions", "import_core_ahead", "start", "start_targets", "Job"]


@dataclass
class RunOptions:
    """A run: the core settings (``core.surface.settings.LesionSettings``, validated there)
    and what only the add-on needs (units in the names)."""
    settings: object = None            # LesionSettings; None = its defaults
    vertex_group: str | None = None    # placement "weights": the vertex group read
    mix_factor: float = 1.0
    stages: int = 0                    # growth bake: number of stages (0 = one still)
    frame_start: int = 1
    out_dir: str = "//"
    resolution: int = 2048             # texture size when the base colour is a constant
    not_skin: tuple | None = None      # material-name patterns that are not skin (None:
                                       # material_io.NOT_SKIN): eyes, nails, teeth, lashes …

    def __post_init__(self):
        if self.settings is None:
            from ..core.surface.settings import LesionSettings
            self.settings = LesionSettings()

    @classmethod
    def of(cls, **kw) -> "RunOptions":
        """RunOptions from keywords of both: LesionSettings names and the add-on's own."""
        from dataclasses import fields as dc_fields
        from ..core.surface.settings import LesionSettings
        own = {f.name for f in dc_fields(cls)} - {"settings"}
        core = {k: v for k, v in kw.items() if k not in own}
        return cls(LesionSettings(**core), **{k: v for k, v in kw.items() if k in own})

    def validate(self) -> None:
        """Refuse bad options with a message naming the setting (the core's validation for
        the lesion settings, then the add-on's own fields)."""
        from .mesh_io import PigmentInputError
        try:
            self.settings.validate()
        except ValueError as exc:
            raise PigmentInputError(str(exc)) from None
        if self.stages and not 2 <= self.stages <= 200:
            raise PigmentInputError(f"stages = {self.stages}: allowed 2 to 200")
        if not 0 <= self.mix_factor <= 1:      # also refuses NaN
            raise PigmentInputError(f"blend (mix factor) = {self.mix_factor}: allowed 0 to 1")
        if self.not_skin is not None and not all(isinstance(p, str) and p.strip()
                                                 for p in self.not_skin):
            raise PigmentInputError(f"not-skin name patterns = {self.not_skin!r}: give "
                                    "non-empty words (e.g. eye, nail, teeth)")
        if not 16 <= self.resolution <= 16384:
            raise PigmentInputError(f"resolution = {self.resolution}: allowed 16 to 16384")
        if self.settings.placement == "weights" and not self.vertex_group:
            raise PigmentInputError("placement 'weights' needs a vertex group")
        if "density" not in self.settings.outputs:
            raise PigmentInputError("outputs must include 'density': the material reads M "
                                    "from the density EXR")


def body_regions() -> list[str]:
    from ..core.render.scale import MELANOCYTE_DENSITY
    return sorted(MELANOCYTE_DENSITY)


def needs_atlas(mesh) -> str | None:
    """Why the mesh needs a fresh UV atlas ('no UV map', 'overlapping UV islands'), or None."""
    from ..core.surface.texels import uv_islands_overlap

    if not np.any(mesh.tri_uvs):
        return "no UV map"
    if uv_islands_overlap(mesh, resolution=512):
        return "overlapping UV islands"
    return None


def make_atlas(mesh, base_rgb: np.ndarray, transfer: bool = True, polygons=None):
    """(mesh on the new atlas, base colour transferred onto it) via core's xatlas wrapper.

    ``polygons`` (T,) is the Blender face of each triangle: the atlas keeps every face in one
    chart, as Blender's per-face-corner UVs need (``mesh_io.MeshRead.polygons``).
    """
    from ..core.surface.texels import make_atlas as core_make_atlas, transfer_base_colour

    tri_uvs, _ = core_make_atlas(mesh, polygons)
    if transfer:
        new_rgb = transfer_base_colour(mesh, base_rgb, tri_uvs).astype(np.float32)
    else:
        new_rgb = base_rgb  # a constant colour stays constant on any UVs
    return replace(mesh, tri_uvs=tri_uvs), new_rgb


class Job:
    """Chunked run of one object's lesions: a still, or ``stages`` growth stages.

    ``advance(max_seconds)`` returns True when done; ``results`` then holds one
    ``core.surface_lesions.TextureResult`` per stage, smallest first (the last
    is the full-size lesions, the same as a still with these settings). The
    stages come from one simulation (``core.surface.pipeline.TargetsJob``
    ``stages``): stage k of N shows every lesion at the step where it had k/N of
    its final diameter by the growth calibration (with explicit steps, at k/N of
    the steps); lesions that meet while growing show separate before they touch.
    """

    def __init__(self, mesh, base_rgb, encoding, settings, stages: int = 0, targets=None):
        self.mesh, self.base_rgb, self.encoding = mesh, base_rgb, encoding
        # several texture targets (``core.surface.pipeline.TextureTarget``): each result is
        # then the list of the targets' TextureResults (one placement, one simulation)
        self.targets = None if targets is None else list(targets)
        self.settings = settings
        self.stages = int(stages)
        self.results: list = []
        self._job = None
        self.seconds = 0.0
        self.cancelled = False
        self._warm = None            # (thread, stop event) of warm_texture

    def stage_fractions(self) -> tuple:
        """The growth stages of one run: k/N for k = 1 … N (() for a still)."""
        return tuple(k / self.stages for k in range(1, self.stages + 1)) if self.stages > 1 else ()

    @property
    def progress(self) -> float:
        if self.results:
            return 1.0
        return 0.0 if self._job is None else min(1.0, float(getattr(self._job, "progress", 0.0)))

    def warm_texture(self, fmt: str, alpha: bool) -> None:
        """Compress the base colour's PNG rows in a background thread while the job runs
        (``core.io.images.remember_texture_rows``): the rows the lesions leave as they were
        are then written without compressing them again. Results are the same bytes."""
        import threading

        from ..core.io.images import remember_texture_rows

        if self._warm is not None or fmt not in ("PNG8", "PNG16"):
            return
        stop = threading.Event()
        t = threading.Thread(target=remember_texture_rows, args=(self.base_rgb, fmt, alpha, stop),
                             name="pigment-warm-png", daemon=True)
        t.start()
        self._warm = (t, stop)

    def wait_warm(self, stop: bool = False) -> None:
        """Wait for ``warm_texture``'s thread (``stop``: end it first)."""
        if self._warm is not None:
            if stop:
                self._warm[1].set()
            self._warm[0].join()
            self._warm = None

    def cancel(self) -> None:
        """Stop: the next ``advance`` returns True and ``results`` stays incomplete."""
        self.wait_warm(stop=True)
        if self._job is not None:
            self._job.cancel()
        self._job = None
        self.cancelled = True

    def advance(self, max_seconds: float = 0.05) -> bool:
        from ..core.surface import pipeline as surface_lesions

        if self.cancelled or self.results:
            return True
        t0 = time.perf_counter()
        if self._job is None:
            if self.targets is not None:
                self._job = surface_lesions.TargetsJob(self.mesh, self.targets, self.settings,
                                                       stages=self.stage_fractions())
            else:
                self._job = surface_lesions.LesionJob(self.mesh, self.base_rgb, self.encoding,
                                                      self.settings, stages=self.stage_fractions())
        done = self._job.advance(max_seconds)
        self.seconds += time.perf_counter() - t0
        if not done:
            return False
        stages = self._job.stage_results()       # per stage, one result per target
        self.results.extend(st if self.targets is not None else st[0] for st in stages)
        self._job = None
        return True

    def run(self, progress=None) -> list:
        """Synchronous loop (background mode, batch script)."""
        while not self.advance(0.5):
            if progress is not None:
                progress(self.progress)
        return self.results


def import_core_ahead() -> None:
    """Import what core's stages import on first use (``core.surface.pipeline.DEPENDENCIES``,
    ~0.3 s) in a background thread, once per session: started when a click begins, it runs
    while Blender decodes and hands out the pixels (which lets other threads run), so the
    first click does not wait for it in placement. Nothing when they are imported already."""
    import sys
    import threading

    from ..core.surface import pipeline as surface_lesions

    if all(name in sys.modules for name in surface_lesions.DEPENDENCIES):
        return
    threading.Thread(target=surface_lesions.import_dependencies, name="pigment-imports",
                     daemon=True).start()


def start(mesh, base_rgb, encoding, opts: RunOptions) -> Job:
    return Job(mesh, base_rgb, encoding, opts.settings, stages=opts.stages)


def start_targets(mesh, targets, opts: RunOptions) -> Job:
    """A job over several texture targets of one mesh (``core.surface.pipeline.TargetsJob``):
    several skin materials, UDIM tiles, objects joined into one character."""
    return Job(mesh, None, None, opts.settings, stages=opts.stages, targets=targets)
