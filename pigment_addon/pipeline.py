"""One run for the operators and the batch script: plan (read, check), run, apply.

``plan_objects`` reads and checks everything first and changes nothing, so a
bad input or a cancelled run leaves the scene as it was. ``apply_plans`` writes
the files, then replaces a previous run's nodes and images and wires the new
ones (``material_io``).
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from . import engine, image_files, material_io, mesh_io
from .memory import return_freed_memory
from ..core.surface.outputs import CHROMOPHORE_MAPS, chromophore_path, reencoded_rgb, write_maps
from .mesh_io import PigmentInputError

ATLAS_UV = "Pigment Atlas"


@dataclass
class Plan:
    obj_name: str
    opts: engine.RunOptions
    mesh: object
    loops: np.ndarray
    rgb: np.ndarray
    alpha: bool             # write the base colour's alpha channel too
    encoding: str
    fmt: str
    colourspace: str
    alpha_mode: str
    out_dir: str            # absolute folder written to
    pack: bool              # unsaved .blend + relative folder: pack the images into it
    atlas: str | None       # why a fresh atlas was made (None: the mesh's UVs are used)
    source_file: str | None
    job: engine.Job | None = None
    uv_name: str | None = None  # UV map the lesions are painted on (before any fresh atlas)
    done: bool = False
    written: list = field(default_factory=list)   # (colour, density[, chromophores]) per stage
    timings: dict = field(default_factory=dict)


def linear_to_srgb(x) -> np.ndarray:
    """IEC 61966-2-1 encoding of linear values (colour-science), float32 out."""
    import colour

    return np.asarray(colour.cctf_encoding(np.asarray(x, np.float32), function="sRGB"), np.float32)


def is_data_colourspace(colourspace: str) -> bool:
    return colourspace in ("Non-Color", "Raw", "Linear", "Linear Rec.709", "Linear CIE-XYZ E",
                           "Linear Rec.2020")


def output_folder(out_dir: str) -> tuple[str, bool]:
    """Absolute output folder and whether images must be packed (unsaved .blend).

    Creates nothing: a refused or cancelled run leaves no folder behind. The folder (or, when
    packing, a temporary one) is made by ``write_files``; the nearest existing folder above it
    must be writable.
    """
    import bpy

    out_dir = out_dir or "//"
    if out_dir.startswith("//") and not bpy.data.filepath:
        return "", True
    folder = os.path.normpath(bpy.path.abspath(out_dir))
    probe_dir = folder
    while not os.path.exists(probe_dir):
        parent = os.path.dirname(probe_dir)
        if parent == probe_dir:
            break
        probe_dir = parent
    try:
        if not os.path.isdir(probe_dir):
            raise NotADirectoryError(20, "not a folder", probe_dir)
        if probe_dir == folder:
            probe = os.path.join(folder, ".pigment_write_test")
            with open(probe, "wb"):
                pass
            os.remove(probe)
        elif not os.access(probe_dir, os.W_OK | os.X_OK):
            raise PermissionError(13, "permission denied", probe_dir)
    except OSError as exc:
        raise PigmentInputError(f"output folder {folder!r} cannot be written: "
                                f"{exc.strerror or exc}") from exc
    return folder, False


def make_output_folder(out_dir: str, pack: bool) -> str:
    """The folder files are written to, made now (not before: a refused or cancelled run
    leaves none behind): ``out_dir``, or a temporary one when the images are packed."""
    try:
        if pack:
            return tempfile.mkdtemp(prefix="pigment_")
        os.makedirs(out_dir, exist_ok=True)
        return out_dir
    except OSError as exc:
        raise PigmentInputError(f"output folder {out_dir!r} cannot be written: "
                                f"{exc.strerror or exc}") from exc


def remove_packed_files(paths, folder: str) -> None:
    """The images live in the .blend now: leave no copies in the temporary ``folder``."""
    for path in paths:
        if path and os.path.isfile(path):
            os.remove(path)
    try:
        os.rmdir(folder)
    except OSError:
        pass


def file_names(obj_name: str, fmt: str, stage: int | None = None) -> tuple[str, str]:
    safe = image_files.safe_name(obj_name)
    ext = ".exr" if fmt == "EXR" else ".png"
    if stage is None:
        return f"{safe}_pigment_color{ext}", f"{safe}_pigment_density.exr"
    return (f"{safe}_pigment_growth_color.{stage:04d}{ext}",
            f"{safe}_pigment_growth_density.{stage:04d}.exr")


def plan_object(scene, obj, opts: engine.RunOptions, base=None) -> Plan:
    """One object, one material (the active one, or ``base``'s), one image."""
    t0 = time.perf_counter()
    mesh_io.check_object(obj)
    base = material_io.find_base_colour(obj) if base is None else base
    vg = opts.vertex_group if opts.settings.placement == "weights" else None
    read = mesh_io.read_mesh(obj, scene, base.uv_map, vg, material=base.material)
    t_mesh = time.perf_counter()
    src_file = None
    if base.image is not None:
        img = base.image
        if img.library is not None:
            raise PigmentInputError(f"image '{img.name}' is linked from a library; make it local")
        rgb, alpha, encoding, fmt = material_io.read_pixels(img)
        colourspace, alpha_mode = img.colorspace_settings.name, img.alpha_mode
        src_file = material_io.image_file(img)
    else:
        n = int(opts.resolution)
        c = linear_to_srgb(np.clip(base.constant[:3], 0, 1)).astype(np.float32)
        rgb = np.empty((n, n, 3), np.float32)
        rgb[:] = c
        alpha, encoding, fmt, colourspace, alpha_mode = False, "srgb", "PNG8", "sRGB", 'STRAIGHT'
    t1 = time.perf_counter()
    mesh = read.mesh
    atlas = engine.needs_atlas(mesh)
    if atlas:
        mesh, rgb_new = engine.make_atlas(mesh, rgb, transfer=base.image is not None,
                                          polygons=read.polygons)
        rgb = rgb_new
        alpha = alpha and rgb.shape[2] == 4
    folder, pack = output_folder(opts.out_dir)
    if pack and opts.stages:
        raise PigmentInputError("save the .blend (or choose an output folder) before baking "
                                "growth: image sequences cannot be packed")
    names = file_names(obj.name, fmt, 1 if opts.stages else None)
    if src_file and folder and any(os.path.normpath(os.path.join(folder, n)) == src_file
                                   for n in names):
        raise PigmentInputError(f"the output would overwrite the base-colour file {src_file!r}; "
                                "choose another output folder")
    plan = Plan(obj.name, opts, mesh, read.loops, rgb, alpha, encoding, fmt, colourspace,
                alpha_mode, folder, pack, atlas, src_file, uv_name=read.uv_name)
    plan.timings = {"mesh_s": t_mesh - t0, "pixels_s": t1 - t_mesh,
                    "atlas_s": time.perf_counter() - t1}
    return plan


def mesh_objects(objects) -> list:
    return [o for o in objects if o is not None]


def plan_objects(scene, objects, opts: engine.RunOptions) -> list[Plan]:
    """Check the options and every object; start one job per object. Changes nothing."""
    opts.validate()
    engine.import_core_ahead()     # a session's first click: scipy loads while pixels are read
    objects = mesh_objects(objects)
    if not objects:
        raise PigmentInputError("Nothing selected: select a skin mesh object")
    from . import character
    if character.needed(objects, opts.not_skin):  # several skin materials, tiles or objects
        return [character.plan(scene, objects, opts)]
    mats = {}
    plans = []
    for obj in objects:
        plan = plan_object(scene, obj, opts)
        mat = obj.active_material.name
        if mat in mats:
            raise PigmentInputError(f"'{obj.name}' and '{mats[mat]}' share material '{mat}'; "
                                    "texture one of them at a time")
        mats[mat] = obj.name
        plan.job = engine.start(plan.mesh, plan.rgb, plan.encoding, opts)
        if not _srgb_again(plan):      # the written rows are the base's rows where unchanged
            plan.job.warm_texture(plan.fmt, plan.alpha)
        plans.append(plan)
    return plans


def load_image(path: str, name: str, colourspace: str, pack: bool, sequence: bool,
          alpha_mode: str = 'STRAIGHT'):
    import bpy

    img = bpy.data.images.load(path, check_existing=False)
    img.name = name
    if sequence:
        img.source = 'SEQUENCE'
    try:
        img.colorspace_settings.name = colourspace
    except TypeError:
        img.colorspace_settings.name = "sRGB"
    img.alpha_mode = alpha_mode
    if pack and not sequence:
        img.pack()
    elif bpy.data.filepath:
        try:
            img.filepath = bpy.path.relpath(path)
        except ValueError:  # another drive on Windows
            pass
    return img


def _chromophore_file(res, data_path: str) -> tuple[str, ...]:
    """(path,) of the chromophore EXR ``write_maps`` wrote next to ``data_path``, or ()."""
    path = chromophore_path(data_path)
    return (path,) if all(m in res.maps for m in CHROMOPHORE_MAPS) and os.path.isfile(path) else ()


def _wire_chromophores(plan: Plan, base, written: list, name: str) -> None:
    """Load the melanin/hemoglobin EXR (Non-Color) beside the density node, if one was written."""
    if len(written[0]) < 3:
        return
    img = load_image(written[0][2], name, "Non-Color", plan.pack, bool(plan.opts.stages))
    material_io.add_chromophores(base, img)


def _remove_stale(folder: str, obj_name: str, fmt: str, keep: int) -> None:
    """Delete growth frames of an earlier, longer bake (only our own file names)."""
    k = keep + 1
    while True:
        names = [os.path.join(folder, n) for n in file_names(obj_name, fmt, k)]
        names.append(chromophore_path(names[1]))
        gone = [p for p in names if os.path.isfile(p)]
        if not gone:
            return
        for p in gone:
            os.remove(p)
        k += 1


def _srgb_again(plan: Plan) -> bool:
    """Whether the written PNG is re-encoded from Blender's linear values (16-bit sources)."""
    return plan.encoding == "linear" and plan.fmt != "EXR" and not is_data_colourspace(plan.colourspace)


def write_files(plan: Plan) -> None:
    """Write the colour texture(s) and density EXR(s); touches no Blender data."""
    import bpy

    t0 = time.perf_counter()
    obj = bpy.data.objects.get(plan.obj_name)
    if obj is None:
        raise PigmentInputError(f"object '{plan.obj_name}' was deleted during the run")
    stages = plan.opts.stages
    plan.out_dir = make_output_folder(plan.out_dir, plan.pack)
    plan.job.wait_warm()
    written = []
    for i, res in enumerate(plan.job.results):
        cname, dname = file_names(obj.name, plan.fmt, i + 1 if stages else None)
        cpath, dpath = os.path.join(plan.out_dir, cname), os.path.join(plan.out_dir, dname)
        maps = res.maps
        if _srgb_again(plan):
            # a 16-bit PNG that Blender linearised on load: store it sRGB-encoded again
            maps = reencoded_rgb(maps, linear_to_srgb)
        write_maps(maps, cpath, dpath, plan.fmt, plan.alpha)
        written.append((cpath, dpath, *_chromophore_file(res, dpath)))
    if stages and not plan.pack:
        _remove_stale(plan.out_dir, obj.name, plan.fmt, len(written))
    plan.written = written
    plan.timings["write_s"] = time.perf_counter() - t0


def wire_plan(plan: Plan) -> dict:
    """Replace a previous run's nodes and images, load the written files, wire them."""
    import bpy

    t1 = time.perf_counter()
    obj = bpy.data.objects[plan.obj_name]
    results, written, stages = plan.job.results, plan.written, plan.opts.stages
    mat = obj.active_material
    reuse = None   # a previous run's atlas that this run painted on (the mesh's only UV map)
    if material_io.is_wired(mat):
        record = material_io.restore(mat) or {}
        if not plan.atlas and record.get("uv_layer") and record["uv_layer"] == plan.uv_name:
            reuse = plan.uv_name
        material_io.drop_run_data(record, obj, keep_uv=reuse)
    base = material_io.find_base_colour(obj)
    uv_map = reuse
    if plan.atlas:
        uv_map = mesh_io.set_loop_uvs(obj, ATLAS_UV, plan.loops, plan.mesh.tri_uvs)
    label = "Growth" if stages else "Pigment"
    t_wire = time.perf_counter()
    cimg = load_image(written[0][0], f"{obj.name} {label} Colour", plan.colourspace,
                 plan.pack, bool(stages), plan.alpha_mode)
    dimg = load_image(written[0][1], f"{obj.name} {label} Density", "Non-Color", plan.pack,
                 bool(stages))
    notes = material_io.wire(base, cimg, dimg, plan.opts.mix_factor, uv_map,
                             sequence_frames=len(results) if stages else 0,
                             frame_start=plan.opts.frame_start,
                             extra={"uv_layer": uv_map, "object": obj.name,
                                    "files": [p for pair in written for p in pair]})
    _wire_chromophores(plan, base, written, f"{obj.name} {label} Chromophores")
    if plan.pack:
        remove_packed_files([p for pair in written for p in pair], plan.out_dir)
    t2 = time.perf_counter()
    final = results[-1]
    report = dict(final.report)
    lesions = report["lesions"]
    run = {"object": obj.name, "lesions": int(lesions), "simulate_s": plan.job.seconds,
           "wire_s": t2 - t1, "restore_s": t_wire - t1, "colour": written[-1][0],
           "density": written[-1][1],
           "chromophores": written[-1][2] if len(written[-1]) > 2 else None, "stages": len(results) if stages else 0,
           "atlas": plan.atlas, "packed": plan.pack, "report": report, "notes": notes,
           **plan.timings}
    store_run(mat, run)
    return run


def store_run(mat, run: dict) -> None:
    """Keep the run's figures in the material's Pigment record (removed with the lesions)."""
    record = json.loads(mat[material_io.KEY])
    record["run"] = run
    mat[material_io.KEY] = json.dumps(record)


def last_run(obj) -> dict | None:
    """The figures of the run that textured ``obj``'s material (object, lesions, timings,
    paths, the core's report), or None: for scripts and the benchmark that want more than
    the operator's report line."""
    mat = wired_materials(obj)
    if not mat:
        return None
    return json.loads(mat[0][material_io.KEY]).get("run")


def wired_materials(obj) -> list:
    """The materials of ``obj``'s slots that carry Pigment lesions, the active one first."""
    if obj is None:
        return []
    mats = [obj.active_material] + [s.material for s in getattr(obj, "material_slots", ())]
    out = []
    for m in mats:
        if m is not None and m not in out and material_io.is_wired(m):
            out.append(m)
    return out


def apply_plans(plans: list[Plan]) -> list[dict]:
    """Write every object's files first (the step that can fail on disk), then wire them all,
    so that a failed write leaves the Blender data of every object as it was."""
    from . import character
    for plan in plans:
        (character.write if isinstance(plan, character.CharacterPlan) else write_files)(plan)
    runs = [character.wire(plan) if isinstance(plan, character.CharacterPlan) else
            wire_plan(plan) for plan in plans]
    for plan in plans:
        release(plan)
    return_freed_memory()
    return runs


def release(plan) -> None:
    """Drop a written and wired plan's pixels and result maps (a 4096² base colour is a
    256 MB float32 buffer, which the result maps hold by reference): a modal operator keeps
    its plans after it finished, and the next click must not hold two buffers at once."""
    for p in (plan, *getattr(plan, "parts", ())):
        if hasattr(p, "rgb"):
            p.rgb = None
    if hasattr(plan, "job"):
        plan.job = None


def apply_plan(plan: Plan) -> dict:
    return apply_plans([plan])[0]


def remove(obj) -> bool:
    """Restore ``obj``'s materials (every wired slot) as before Pigment ran; False when
    nothing to remove."""
    mats = wired_materials(obj)
    if not mats:
        return False
    for mat in mats:
        if mat.library is not None:
            raise PigmentInputError(f"material '{mat.name}' is linked from a library")
    records = [material_io.restore(mat) or {} for mat in mats]
    for record in records:      # images shared by several materials go with the last user
        material_io.drop_run_data(record, obj)
    return True


def run_sync(scene, objects, opts: engine.RunOptions, progress=None) -> list[dict]:
    """Plan, run and apply synchronously (background mode, batch script, redo)."""
    plans = plan_objects(scene, objects, opts)
    out = []
    for i, plan in enumerate(plans):
        plan.job.run(progress=None if progress is None else
                     (lambda f, i=i: progress((i + f) / len(plans))))
    out.extend(apply_plans(plans))
    return out
