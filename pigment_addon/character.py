"""One character-wide run over several skin materials, UDIM tiles and objects (issue 12 §2-4).

A character is what the artist selected: one mesh whose skin is spread over several material
slots (CC4 Std_Skin_Head/Body/Arm/Leg, Daz Face/Torso/Legs/Arms) or UDIM tiles (a tiled image,
or one material per tile with a plain image), or several meshes (a MetaHuman head and body).
Every skin slot's faces of every object are joined into one ``MeshArrays`` (positions in one
world space in mm), so there is ONE placement (density per area and the body-shape judgement
of ``core.surface.placement`` on the union: sun exposure, lips and nails) and one simulation;
coincident vertices of different objects are welded (the neck seam), and
each (image, tile) is a texture target of ``core.surface.pipeline.TargetsJob`` (its triangles,
its UVs shifted into 0–1, its pixels), so a lesion that crosses a material, tile or object
border continues on the other texture with the same mm scale, one M_max and the same lesion
ids (thesis §5.2: size in mm per texel of every target).

Results are split back: one output pair per image (``<object>_<material>_pigment_color.png``,
today's ``<object>_pigment_color.png`` when an object has one skin image), UDIM tile sets
``<stem>_pigment_color.<tile>.png`` / ``<stem>_pigment_density.<tile>.exr`` wired as tiled
images, and every skin material wired to its image (``material_io.wire``). Non-skin slots
(``material_io.NOT_SKIN`` names, or no skin image) get nothing. Planning changes nothing.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from . import engine, image_files, material_io, mesh_io
from ..core.surface.outputs import reencoded_rgb, write_maps
from .mesh_io import PigmentInputError

__all__ = ["Part", "ObjectRead", "CharacterPlan", "needed", "plan", "write", "wire",
           "part_files"]


@dataclass
class Part:
    """One texture target: an image (or one UDIM tile of a tiled image) of one object, the
    skin materials that show it, and its triangles in the joined mesh."""
    obj_name: str
    materials: list
    image_name: str | None
    tile: int | None            # UDIM tile of a tiled image; None: a plain image
    stem: str                   # output file stem
    label: str                  # image datablock name stem
    rgb: np.ndarray
    alpha: bool
    encoding: str
    fmt: str
    colourspace: str
    alpha_mode: str
    src_file: str | None
    triangles: np.ndarray = None
    tri_uvs: np.ndarray = None
    mm_per_texel: float = 0.0   # from the geometry: sqrt(3-D area / texel area)
    written: tuple = ()


@dataclass
class ObjectRead:
    obj_name: str
    mesh: object                # the object's MeshArrays (atlas applied)
    loops: np.ndarray
    uv_name: str | None
    atlas: str | None
    materials: list = field(default_factory=list)


@dataclass
class CharacterPlan:
    opts: engine.RunOptions
    objects: list
    parts: list
    mesh: object                # the joined MeshArrays
    out_dir: str
    pack: bool
    notes: list = field(default_factory=list)
    job: engine.Job | None = None
    done: bool = False
    timings: dict = field(default_factory=dict)

    @property
    def obj_name(self) -> str:
        return ", ".join(o.obj_name for o in self.objects)


def _skin(obj, not_skin=None):
    pats = material_io.NOT_SKIN if not_skin is None else tuple(not_skin)
    return [t for t in material_io.skin_targets(obj, pats) if t.is_skin]


def _simple(t) -> bool:
    return t.tiles in ((), (1001,)) and t.image is not None and t.image.source != 'TILED'


def needed(objects, not_skin=None) -> bool:
    """True when the selection needs the character-wide run: several objects of which one
    has a skin image, or one object with several skin slots, a skin slot outside tile 1001,
    a tiled skin image, or its one skin slot not the active one."""
    try:
        skins = [_skin(o, not_skin) if o.type == 'MESH' and len(o.data.polygons) else []
                 for o in objects]
    except (PigmentInputError, ValueError, AttributeError):
        return False
    if not any(skins):
        return False      # constant colours, refusals: the one-object path says why
    if len(objects) > 1:
        return True
    (skin,) = skins
    return len(skin) > 1 or not _simple(skin[0]) or skin[0].material != objects[0].active_material


def part_files(part: Part, stage=None) -> tuple[str, str]:
    ext = ".exr" if part.fmt == "EXR" else ".png"
    safe = image_files.safe_name(part.stem)
    if part.tile is None:
        return f"{safe}_pigment_color{ext}", f"{safe}_pigment_density.exr"
    return f"{safe}_pigment_color.{part.tile}{ext}", f"{safe}_pigment_density.{part.tile}.exr"


def _texel_mm(mesh, tris, uvs, shape) -> float:
    """mm of skin per texel of a target from its geometry: sqrt(3-D area / (UV area · H·W))."""
    p = mesh.positions_mm[mesh.triangles[tris]]
    a3 = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    e1, e2 = uvs[:, 1] - uvs[:, 0], uvs[:, 2] - uvs[:, 0]
    a2 = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum() * shape[0] * shape[1]
    return float(np.sqrt(a3 / a2)) if a2 > 0 else 0.0


def _read_object(scene, obj, skin, opts, parts, notes) -> ObjectRead:
    """Read one object's skin faces and make its parts (triangles local to the object)."""
    from . import pipeline
    from ..core.surface.texels import MeshArrays, udim_tiles, uv_islands_overlap

    if len(skin) == 1 and _simple(skin[0]):
        p = pipeline.plan_object(scene, obj, opts, base=skin[0].base)
        n = len(p.mesh.triangles)
        parts.append(Part(obj.name, [skin[0].material.name], skin[0].image.name, None, obj.name,
                          f"{obj.name} Pigment", p.rgb, p.alpha, p.encoding, p.fmt,
                          p.colourspace, p.alpha_mode, p.source_file,
                          np.arange(n), p.mesh.tri_uvs))
        return ObjectRead(obj.name, p.mesh, p.loops, p.uv_name, p.atlas,
                          [skin[0].material.name])
    uvs = {t.base.uv_map for t in skin}
    if len(uvs) > 1:
        raise PigmentInputError(f"'{obj.name}': its skin materials read different UV maps "
                                f"({', '.join(sorted(str(u) for u in uvs))}); use one UV map")
    vg = opts.vertex_group if opts.settings.placement == "weights" else None
    read = mesh_io.read_mesh(obj, scene, uvs.pop(), vg, material=[t.material for t in skin],
                             udim=True)
    if read.uv_name is None or not np.any(read.uvs):
        raise PigmentInputError(f"'{obj.name}' has several skin materials but no UV map; "
                                "unwrap it (each material's faces on its own image)")
    me = obj.data
    mi = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("material_index", mi)
    slot_mat = [s.material.name if s.material else None for s in obj.material_slots]
    tri_mat = np.array([slot_mat[min(i, len(slot_mat) - 1)] for i in mi[read.polygons]])
    try:
        tiles = udim_tiles(read.uvs)
    except ValueError as exc:
        raise PigmentInputError(f"UV map '{read.uv_name}' of '{obj.name}': {exc}") from None
    tile_of = np.empty(len(tri_mat), np.int64)
    for t, (sel, _) in tiles.items():
        tile_of[sel] = t
    groups: dict = {}
    for t in skin:
        mine = np.flatnonzero(tri_mat == t.material.name)
        if mine.size == 0:
            continue
        img = t.image
        if img.source == 'TILED':
            for tile in np.unique(tile_of[mine]).tolist():
                g = groups.setdefault((img.name, int(tile)), {"mats": [], "tris": []})
                g["mats"].append(t.material.name)
                g["tris"].append(mine[tile_of[mine] == tile])
        else:
            used = np.unique(tile_of[mine]).tolist()
            if len(used) > 1:
                raise PigmentInputError(
                    f"material '{t.material.name}' of '{obj.name}' has faces in UDIM tiles "
                    f"{used} but its image '{img.name}' is one plain image; make it a tiled "
                    "image (Source: UDIM Tiles) or keep the material's UVs in one tile")
            g = groups.setdefault((img.name, None), {"mats": [], "tris": []})
            g["mats"].append(t.material.name)
            g["tris"].append(mine)
    images = {k[0] for k in groups}
    import bpy
    for (iname, tile), g in groups.items():
        img = bpy.data.images[iname]
        if img.library is not None:
            raise PigmentInputError(f"image '{img.name}' is linked from a library; make it local")
        tris = np.sort(np.concatenate(g["tris"]))
        if tile is None:
            rgb, alpha, encoding, fmt = material_io.read_pixels(img)
            src = material_io.image_file(img)
        else:
            rgb, alpha, encoding, fmt = material_io.read_tile_pixels(img, tile)
            src = material_io.tile_file(img, tile)
        local = read.mesh.tri_uvs[tris]
        sub = MeshArrays(read.mesh.positions_mm, read.mesh.triangles[tris], local)
        where = f"material '{g['mats'][0]}'" + (f", tile {tile}" if tile else "")
        if uv_islands_overlap(sub, resolution=512):
            raise PigmentInputError(f"'{obj.name}' {where}: UV islands overlap; lesions "
                                    "need each texel to show one place of skin (unwrap it "
                                    "without overlaps)")
        # the material with the most faces names the file (Daz: Face, not Ears or Lips)
        mats = sorted(dict.fromkeys(g["mats"]),
                      key=lambda m: -int(np.count_nonzero(tri_mat[tris] == m)))
        stem = obj.name if len(images) == 1 else f"{obj.name}_{mats[0]}"
        label = f"{obj.name} Pigment" if len(images) == 1 else f"{obj.name} {mats[0]} Pigment"
        parts.append(Part(obj.name, mats, iname, tile, stem, label, rgb, alpha, encoding, fmt,
                          img.colorspace_settings.name, img.alpha_mode, src, tris, local))
    skipped = sorted({t.material.name for t in skin} - set(tri_mat.tolist()))
    if skipped:
        notes.append(f"'{obj.name}': no visible faces of {', '.join(skipped)}")
    return ObjectRead(obj.name, read.mesh, read.loops, read.uv_name, None,
                      [t.material.name for t in skin])


WELD_MM = 0.05


def weld(positions: np.ndarray, triangles: np.ndarray, weights=None, tol_mm: float = WELD_MM):
    """Merge vertices closer than ``tol_mm`` (the seam where a MetaHuman head meets its
    body: coincident vertices of two objects), so the joined mesh is connected there and a
    lesion grows across it (core's patches follow mesh connectivity,
    ``core.surface.resample.SurfaceIndex.connected_candidates``). Returns (positions,
    triangles, weights); a merged vertex keeps the first position and the largest weight."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(positions).query_pairs(tol_mm, output_type="ndarray")
    if pairs.size == 0:
        return positions, triangles, weights
    n = len(positions)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    first = np.full(lab.max() + 1, n, np.int64)
    np.minimum.at(first, lab, np.arange(n))
    keep = np.unique(first)
    new_id = np.searchsorted(keep, first[lab])
    out_w = None
    if weights is not None:
        out_w = np.zeros(len(keep))
        np.maximum.at(out_w, new_id, np.asarray(weights, np.float64))
    return positions[keep], new_id[triangles].astype(np.int32), out_w


def plan(scene, objects, opts: engine.RunOptions) -> CharacterPlan:
    """Read every selected object's skin, join it, start one job. Changes nothing."""
    from . import pipeline
    from ..core.surface.pipeline import TextureTarget
    from ..core.surface.texels import MeshArrays

    t0 = time.perf_counter()
    if opts.stages:
        raise PigmentInputError("growth bakes work on one skin material of one object; select "
                                "one object whose skin is one material in tile 1001")
    reads, parts, notes, owner = [], [], [], {}
    for obj in objects:
        mesh_io.check_object(obj)
        skin = _skin(obj, opts.not_skin)
        if not skin:
            material_io.find_base_colour(obj)     # refuses with the reason (no material …)
            why = "; ".join(f"{t.material.name}: {t.why}" for t in material_io.skin_targets(
                obj, material_io.NOT_SKIN if opts.not_skin is None else tuple(opts.not_skin))) \
                or "no skin material"
            notes.append(f"'{obj.name}' has no skin material ({why}): left alone")
            continue
        for t in skin:
            if t.material.name in owner:
                raise PigmentInputError(f"'{obj.name}' and '{owner[t.material.name]}' share "
                                        f"material '{t.material.name}'; texture one of them at "
                                        "a time")
            owner[t.material.name] = obj.name
        first = len(parts)
        reads.append(_read_object(scene, obj, skin, opts, parts, notes))
        for p in parts[first:]:
            p.obj_name = obj.name
    # join the objects: one world space in mm, triangles and parts offset
    pos, tris, uvs, wts = [], [], [], []
    voff = toff = 0
    k = 0
    for r in reads:
        m = r.mesh
        pos.append(m.positions_mm)
        tris.append(m.triangles + voff)
        uvs.append(m.tri_uvs)
        wts.append(m.vertex_weights)
        while k < len(parts) and parts[k].obj_name == r.obj_name:
            parts[k].triangles = parts[k].triangles + toff
            k += 1
        voff += len(m.positions_mm)
        toff += len(m.triangles)
    weights = None
    if any(w is not None for w in wts):
        weights = np.concatenate([np.zeros(len(p)) if w is None else w for p, w in zip(pos, wts)])
    pos, tris = np.concatenate(pos), np.concatenate(tris).astype(np.int32)
    if len(reads) > 1:     # several objects: one surface where their seams coincide
        pos, tris, weights = weld(pos, tris, weights)
    joined = MeshArrays(pos, tris, np.concatenate(uvs), weights)
    for p in parts:
        p.mm_per_texel = _texel_mm(joined, p.triangles, p.tri_uvs, p.rgb.shape[:2])
    folder, pack = pipeline.output_folder(opts.out_dir)
    if pack and any(p.tile is not None for p in parts):
        raise PigmentInputError("save the .blend (or choose an output folder) first: UDIM tile "
                                "sets cannot be packed into an unsaved file")
    names = {}
    for p in parts:
        for n in part_files(p):
            if n in names and names[n] is not p:
                raise PigmentInputError(f"two textures would be written to {n!r}; rename "
                                        "one of the objects or materials")
            names[n] = p
            if p.src_file and folder and os.path.normpath(os.path.join(folder, n)) == p.src_file:
                raise PigmentInputError(f"the output would overwrite the base-colour file "
                                        f"{p.src_file!r}; choose another output folder")
    targets = [TextureTarget(p.rgb, p.encoding, p.triangles, p.tri_uvs,
                             f"{p.obj_name}/{'+'.join(p.materials)}"
                             + (f"/{p.tile}" if p.tile else "")) for p in parts]
    cp = CharacterPlan(opts, reads, parts, joined, folder, pack, notes)
    cp.timings = {"plan_s": time.perf_counter() - t0}
    cp.job = engine.start_targets(joined, targets, opts)
    return cp


def write(cp: CharacterPlan) -> None:
    """Write every part's colour texture and density EXR; touches no Blender data."""
    import bpy
    from .pipeline import is_data_colourspace, linear_to_srgb, make_output_folder

    t0 = time.perf_counter()
    for r in cp.objects:
        if bpy.data.objects.get(r.obj_name) is None:
            raise PigmentInputError(f"object '{r.obj_name}' was deleted during the run")
    cp.out_dir = make_output_folder(cp.out_dir, cp.pack)
    results = cp.job.results[-1]
    for part, res in zip(cp.parts, results):
        cname, dname = part_files(part)
        cpath, dpath = os.path.join(cp.out_dir, cname), os.path.join(cp.out_dir, dname)
        maps = res.maps
        if part.encoding == "linear" and part.fmt != "EXR" and not is_data_colourspace(part.colourspace):
            maps = reencoded_rgb(maps, linear_to_srgb)
        write_maps(maps, cpath, dpath, part.fmt, part.alpha)
        part.written = (cpath, dpath)
    cp.timings["write_s"] = time.perf_counter() - t0


def _load_tiled(path: str, name: str, colourspace: str, alpha_mode: str = 'STRAIGHT'):
    """A tile set written as ``stem.<tile>.ext``, loaded as one tiled image."""
    import bpy

    img = bpy.data.images.load(path, check_existing=False)
    img.source = 'TILED'
    img.name = name
    try:
        img.colorspace_settings.name = colourspace
    except TypeError:
        img.colorspace_settings.name = "sRGB"
    img.alpha_mode = alpha_mode
    if bpy.data.filepath:
        try:
            img.filepath = bpy.path.relpath(img.filepath)
        except ValueError:
            pass
    return img


def _ids(res) -> np.ndarray:
    lid = res.maps.get("lesion_id")
    if lid is None:
        return np.arange(1, int(res.report.get("lesions", 0)) + 1)
    u = np.unique(lid)
    return u[u > 0]


def wire(cp: CharacterPlan) -> dict:
    """Replace previous runs on every skin material, load the written images, wire them."""
    import bpy
    from . import pipeline

    t1 = time.perf_counter()
    results = cp.job.results[-1]
    # 1. restore every wired material of the character (a previous run), then drop its data
    uv_of = {}
    for r in cp.objects:
        obj = bpy.data.objects[r.obj_name]
        records = []
        for mat in pipeline.wired_materials(obj):
            records.append(material_io.restore(mat) or {})
        keep = None
        for rec in records:
            if not r.atlas and rec.get("uv_layer") and rec["uv_layer"] == r.uv_name:
                keep = r.uv_name
        for rec in records:
            material_io.drop_run_data(rec, obj, keep_uv=keep)
        uv_of[r.obj_name] = keep
        if r.atlas:
            uv_of[r.obj_name] = mesh_io.set_loop_uvs(obj, pipeline.ATLAS_UV, r.loops,
                                                     r.mesh.tri_uvs)
    # 2. one colour and one density image per (object, stem); tile sets as tiled images
    images = {}
    for part in cp.parts:
        key = (part.obj_name, part.stem)
        if key in images:
            continue
        if part.tile is None:
            cimg = pipeline.load_image(part.written[0], f"{part.label} Colour", part.colourspace,
                                  cp.pack, False, part.alpha_mode)
            dimg = pipeline.load_image(part.written[1], f"{part.label} Density", "Non-Color",
                                  cp.pack, False)
        else:
            cimg = _load_tiled(part.written[0], f"{part.label} Colour", part.colourspace,
                               part.alpha_mode)
            dimg = _load_tiled(part.written[1], f"{part.label} Density", "Non-Color")
        images[key] = (cimg, dimg)
    # 3. lesion counts: ids are the same in every target, so unions count across borders
    all_ids, per_mat, per_obj = [], {}, {}
    for part, res in zip(cp.parts, results):
        ids = _ids(res)
        all_ids.append(ids)
        for m in part.materials:
            per_mat.setdefault(m, []).append(ids)
        per_obj.setdefault(part.obj_name, []).append(ids)

    def count(lst):
        return int(np.unique(np.concatenate(lst)).size) if lst else 0

    total = count(all_ids)
    report = dict(results[0].report)
    report["lesions"] = total
    report["merged_seeds"] = int(report.get("seeds_placed", 0) - total) if total else 0
    report["texels_changed"] = int(sum(r.report.get("texels_changed", 0) for r in results))
    notes = list(cp.notes)
    files = [p for part in cp.parts for p in part.written]
    targets = [{"object": p.obj_name, "materials": p.materials, "image": p.image_name,
                "tile": p.tile, "colour": p.written[0], "density": p.written[1],
                "lesions": int(_ids(res).size), "mm_per_texel": p.mm_per_texel,
                "size": list(p.rgb.shape[:2])} for p, res in zip(cp.parts, results)]
    # 4. wire every skin material to its image
    wired = set()
    for part in cp.parts:
        obj = bpy.data.objects[part.obj_name]
        cimg, dimg = images[(part.obj_name, part.stem)]
        for mname in part.materials:
            if mname in wired:
                continue
            wired.add(mname)
            mat = bpy.data.materials[mname]
            base = material_io.find_base_colour(obj, mat)
            notes += material_io.wire(base, cimg, dimg, cp.opts.mix_factor, uv_of[part.obj_name],
                                      extra={"uv_layer": uv_of[part.obj_name],
                                             "object": obj.name, "files": files})
    if cp.pack:
        pipeline.remove_packed_files(files, cp.out_dir)
    t2 = time.perf_counter()
    atlas = "; ".join(f"{r.obj_name}: {r.atlas}" for r in cp.objects if r.atlas) or None
    run = {"object": cp.obj_name, "objects": [r.obj_name for r in cp.objects],
           "lesions": total, "materials": {m: count(v) for m, v in per_mat.items()},
           "per_object": {o: count(v) for o, v in per_obj.items()}, "targets": targets,
           "simulate_s": cp.job.seconds, "wire_s": t2 - t1, "colour": cp.parts[0].written[0],
           "density": cp.parts[0].written[1], "stages": 0, "atlas": atlas,
           "packed": cp.pack, "report": report, "notes": notes, **cp.timings}
    for mname in wired:
        pipeline.store_run(bpy.data.materials[mname], run)
    return run
