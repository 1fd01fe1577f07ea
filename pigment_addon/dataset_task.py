"""One dataset variant, in one Blender process: textures, masks, records, renders, labels.

Run by the manifest batch (``dataset_batch.py``) as its own process, one per task::

    python pigment_addon/dataset_task.py SCENE.blend -- TASK.json        (bpy module)
    blender -b SCENE.blend --python pigment_addon/dataset_task.py -- TASK.json

TASK.json (written by the batch): ``out_dir`` (the variant's folder), ``variant``,
``objects`` (names; empty = every skin mesh), ``preset``, ``count``, ``density_per_dm2``,
``diameter_mm``, ``seed``, ``placement``, ``strength``, ``stages`` (a growth bake of that many
stages; absent or 0: one still), ``cameras`` (a list of ``{"name", "resolution", "samples"}``),
``clean`` (true: render the cameras without lesions only). The scene file is never saved.

The objects are planned as the operator plans them (``pipeline.plan_objects``): one object
with one skin material in tile 1001 is one texture; a character with several skin
materials, UDIM tiles or several objects is one character-wide run
(``pigment_addon.character``) with one texture per (object, image, tile). Writes into
``out_dir`` (paths in ``variant.json`` are relative to it; ``<stem>`` is the add-on's output
stem: ``<object>``, or ``<object>_<material>`` when an object has several skin images):

* ``textures/``: the add-on's outputs (``<stem>_pigment_color.png`` / ``_density.exr``; a
  UDIM tile ``<stem>_pigment_color.<tile>.png``; a growth bake
  ``<object>_pigment_growth_color.<stage>.png``); the EXR's ``lesion_id`` marks every texel
  a lesion changed, its faint fringe included;
* ``masks/<stem>[_stage<NNNN>]_instances[.<tile>].png`` (16-bit, the lesion ids where the
  colour visibly changed, ΔE00 ≥ 1.5: :func:`core.dataset.visible_lesion_id`; records, COCO
  and the rendered id pass use the same visible ids) and
  ``masks/<stem>[_stage<NNNN>]_<class>[.<tile>].png`` (ISIC-style 8-bit 0/255, one per
  lesion class): one set per texture (material / tile) and stage;
* ``renders/<camera>[_stage<NNNN>].png`` (Cycles) with ``..._instances.png`` (16-bit
  instance ids seen from that camera, from a second render pass of the ids through an
  emission shader, so every label is aligned with the picture) and ``..._<class>.png``; a
  growth bake renders every stage (the add-on's image sequence at its frame);
* ``variant.json``: the per-lesion records (:mod:`core.dataset.records`: one per lesion,
  texture and stage) and the COCO images (one per texture/tile/stage and camera/stage) and
  annotations. It is written last: a variant whose ``variant.json`` exists is finished.

Lesion ids are one run's (the same on every texture of a character, stable across stages:
1 + the first seed the lesion holds). Instance ids in renders are unique within the variant:
``instance_id`` = the lesion id plus the seeds of the runs before it (several objects that
are not one character); records carry both.
"""
from __future__ import annotations

import json
import os
import sys
import time

ID_MATERIAL = "Pigment ID Pass"
ID_IMAGE = "Pigment ID Image"
KILL_ENV = "PIGMENT_DATASET_KILL_ONCE"   # fault injection for the retry test (a folder path)


def _fault_injection(task: dict) -> None:
    """Tests only: die once per variant (SIGKILL-like exit) when ``PIGMENT_DATASET_KILL_ONCE``
    names a folder, so that the batch's retry can be checked."""
    folder = os.environ.get(KILL_ENV)
    if not folder or task.get("clean"):
        return
    marker = os.path.join(folder, f"killed_{task['variant']}")
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(137)


def _rel(path: str, root: str) -> str:
    return os.path.relpath(path, root).replace(os.sep, "/")


def _render_colour(bpy, scene, camera, path: str, resolution: int, samples: int) -> None:
    scene.camera = camera
    scene.render.resolution_x = scene.render.resolution_y = int(resolution)
    scene.render.resolution_percentage = 100
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = int(samples)
    scene.cycles.seed = 0                       # same noise in every variant: changes are lesions
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.color_depth = "8"
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)


def _id_material(bpy, image, uv_map: str | None, name: str = ID_MATERIAL):
    """Emission of the id image (Closest, Non-Color): each pixel shows its lesion id as a float.
    ``image`` None: black (a slot that is not textured skin shows id 0)."""
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Strength"].default_value = 1.0
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    if image is None:
        em.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
        return mat
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = "Closest"
    if uv_map:
        uv = nt.nodes.new("ShaderNodeUVMap")
        uv.uv_map = uv_map
        nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], em.inputs["Color"])
    return mat


def _render_ids(bpy, scene, camera, path: str, resolution: int, swaps: list, core) -> "np.ndarray":
    """Second pass: skin objects emit their instance ids, everything else is black (no
    lights, no world, no bounces), one sample at the pixel centre; returns (H, W) int.
    ``swaps``: (material slot, id material) pairs, restored afterwards."""
    import numpy as np

    saved = {"world": scene.world, "view": scene.view_settings.view_transform,
             "look": scene.view_settings.look, "exposure": scene.view_settings.exposure,
             "gamma": scene.view_settings.gamma, "samples": scene.cycles.samples,
             "denoise": scene.cycles.use_denoising, "filter": scene.cycles.filter_width,
             "bounces": scene.cycles.max_bounces, "format": scene.render.image_settings.file_format,
             "depth": scene.render.image_settings.color_depth,
             "mode": scene.render.image_settings.color_mode,
             "adaptive": scene.cycles.use_adaptive_sampling}
    hidden = [o for o in scene.objects if o.type == "LIGHT" and not o.hide_render]
    done = []
    try:
        for o in hidden:
            o.hide_render = True
        scene.world = None
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.look = "None"
        scene.view_settings.exposure = 0.0
        scene.view_settings.gamma = 1.0
        scene.cycles.samples = 1
        scene.cycles.use_adaptive_sampling = False
        scene.cycles.use_denoising = False
        scene.cycles.filter_width = 0.01
        scene.cycles.max_bounces = 0
        for slot, mat in swaps:
            done.append((slot, slot.material))
            slot.material = mat
        scene.camera = camera
        scene.render.resolution_x = scene.render.resolution_y = int(resolution)
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_depth = "32"
        scene.render.image_settings.color_mode = "RGB"
        scene.render.filepath = path
        bpy.ops.render.render(write_still=True)
    finally:
        for slot, mat in reversed(done):
            slot.material = mat
        for o in hidden:
            o.hide_render = False
        scene.world = saved["world"]
        scene.view_settings.view_transform = saved["view"]
        scene.view_settings.look = saved["look"]
        scene.view_settings.exposure = saved["exposure"]
        scene.view_settings.gamma = saved["gamma"]
        scene.cycles.samples = saved["samples"]
        scene.cycles.use_adaptive_sampling = saved["adaptive"]
        scene.cycles.use_denoising = saved["denoise"]
        scene.cycles.filter_width = saved["filter"]
        scene.cycles.max_bounces = saved["bounces"]
        scene.render.image_settings.file_format = saved["format"]
        scene.render.image_settings.color_depth = saved["depth"]
        scene.render.image_settings.color_mode = saved["mode"]
    ch = core.io.read_exr(path)
    ids = np.rint(ch["R"]).astype(np.int64)
    os.remove(path)
    return ids


def _class_name(preset: str) -> str:
    from_name = os.path.splitext(os.path.basename(preset))[0].lower()
    return from_name if from_name in ("lentigo", "melanoma", "igh") else "other"


def _triangle_materials(bpy, read) -> "np.ndarray":
    """(T,) material name of each triangle of a ``character.ObjectRead`` (slot of its face)."""
    import numpy as np

    me = bpy.data.objects[read.obj_name].data
    starts = np.empty(len(me.polygons), np.int64)
    me.polygons.foreach_get("loop_start", starts)
    mi = np.empty(len(me.polygons), np.int64)
    me.polygons.foreach_get("material_index", mi)
    slots = [s.material.name if s.material else "" for s in
             bpy.data.objects[read.obj_name].material_slots] or [""]
    poly = np.searchsorted(starts, np.asarray(read.loops)[:, 0], side="right") - 1
    names = np.array(slots, dtype=object)
    return names[np.clip(mi[poly], 0, len(slots) - 1)]


def _part_tile(bpy, read, local_tris) -> int:
    """UDIM tile of a character part on a plain image (its faces lie in one tile, which
    ``character`` checks; ``Part.tile`` is None then): from the object's own UVs."""
    import numpy as np

    uv_layer = bpy.data.objects[read.obj_name].data.uv_layers.get(read.uv_name or "")
    if uv_layer is None or len(local_tris) == 0:
        return 1001
    uv = np.empty(len(uv_layer.uv) * 2, np.float32)
    uv_layer.uv.foreach_get("vector", uv)
    c = uv.reshape(-1, 2)[np.asarray(read.loops)[local_tris]].mean(axis=1)   # (n, 2) centres
    tiles = 1001 + np.clip(np.floor(c[:, 0]), 0, 9).astype(np.int64) + 10 * np.maximum(
        np.floor(c[:, 1]), 0).astype(np.int64)
    vals, counts = np.unique(tiles, return_counts=True)
    return int(vals[np.argmax(counts)])


def _textures(bpy, plans, character, image_files, MeshArrays) -> list[dict]:
    """One entry per texture the run paints (an object's image, or one material's image or
    UDIM tile of a character): its mesh with the texture's UVs, base colour, per-stage
    results, and what the records name (object, materials, tile)."""
    import numpy as np

    out = []
    for plan in plans:
        stages = plan.job.results          # one entry per stage (a still: one)
        seeds = max([int(r.report.get("seeds_placed", 0)) for st in stages
                     for r in (st if isinstance(st, list) else [st])] + [0])
        top = max(int(np.max(r.lesion_id, initial=0)) for st in stages
                  for r in (st if isinstance(st, list) else [st]))
        group = {"span": max(seeds, top)}   # instance ids: lesion id + ids of plans before
        if isinstance(plan, character.CharacterPlan):
            reads = {r.obj_name: r for r in plan.objects}
            # the joined mesh's triangles are the objects' in order (character.plan)
            tri_mat = np.concatenate([_triangle_materials(bpy, r) for r in plan.objects])
            first = np.cumsum([0] + [len(r.mesh.triangles) for r in plan.objects])
            first = {r.obj_name: int(f) for r, f in zip(plan.objects, first)}
            for j, part in enumerate(plan.parts):
                r = reads[part.obj_name]
                udim = part.tile if part.tile is not None else _part_tile(
                    bpy, r, np.asarray(part.triangles) - first[part.obj_name])
                out.append({"udim": udim,
                    "plan": plan, "group": group, "part": part, "object": part.obj_name,
                    "materials": list(part.materials), "tile": part.tile,
                    "stem": image_files.safe_name(part.stem),
                    "mesh": MeshArrays(plan.mesh.positions_mm, plan.mesh.triangles[part.triangles],
                                       part.tri_uvs),
                    "tri_material": tri_mat[part.triangles], "base": part.rgb,
                    "encoding": part.encoding, "results": [st[j] for st in stages],
                    "uv_map": None if r.atlas is None else "atlas", "uv_name": r.uv_name,
                    "image_key": (part.obj_name, part.image_name), "shape": part.rgb.shape[:2]})
        else:
            obj = bpy.data.objects[plan.obj_name]
            mat = obj.active_material.name if obj.active_material else None
            out.append({
                "udim": 1001,                 # the one-object path: its skin is in tile 1001
                "plan": plan, "group": group, "part": None, "object": obj.name,
                "materials": [mat], "tile": None, "stem": image_files.safe_name(obj.name),
                "mesh": plan.mesh, "tri_material": None, "base": plan.rgb,
                "encoding": plan.encoding, "results": list(stages),
                "uv_map": "atlas" if plan.atlas else None, "uv_name": plan.uv_name,
                "image_key": (obj.name, mat), "shape": plan.rgb.shape[:2]})
    offset = 0
    seen = {}
    for t in out:
        g = id(t["group"])
        if g not in seen:
            seen[g] = offset
            offset += t["group"]["span"]
        t["offset"] = seen[g]
    return out


def run_task(task: dict) -> dict:
    """Run one task inside Blender (see the module docstring); returns the variant summary."""
    import bpy
    import numpy as np

    here = os.path.dirname(os.path.abspath(__file__))
    import importlib

    sys.path.insert(0, here)
    try:
        import batch  # noqa: E402  (sibling script: package loading and skin-mesh discovery)
    finally:
        sys.path.remove(here)

    t0 = time.perf_counter()
    pkg = batch.load_package()
    core, addon = pkg.core, pkg.pigment_addon
    dataset = importlib.import_module(pkg.__name__ + ".core.dataset")
    write_png = importlib.import_module(pkg.__name__ + ".core.io.images").write_png
    MeshArrays = importlib.import_module(pkg.__name__ + ".core.surface.texels").MeshArrays
    character = importlib.import_module(pkg.__name__ + ".pigment_addon.character")
    engine, pipeline, material_io, image_files = (addon.engine, addon.pipeline,
                                                  addon.material_io, addon.image_files)
    scene = bpy.context.scene
    root = os.path.abspath(task["out_dir"])
    os.makedirs(root, exist_ok=True)
    if task.get("objects"):
        missing = [n for n in task["objects"] if n not in bpy.data.objects]
        if missing:
            raise ValueError(f"no object named {', '.join(missing)} in {bpy.data.filepath}")
        objects = [bpy.data.objects[n] for n in task["objects"]]
    else:
        objects = batch.skin_meshes(bpy, material_io)
    cameras = []
    for cam in task.get("cameras", []):
        if cam["name"] not in bpy.data.objects or bpy.data.objects[cam["name"]].type != "CAMERA":
            raise ValueError(f"camera {cam['name']!r} is not a camera object in {bpy.data.filepath}")
        cameras.append(cam)
    summary = {"variant": task["variant"], "seed": task.get("seed"), "preset": task.get("preset"),
               "task": task, "images": [], "annotations": [], "records": []}
    scene.render.threads_mode = "FIXED"          # the batch shares the cores between workers
    scene.render.threads = max(1, int(task.get("threads", 1)))
    if task.get("clean"):
        for cam in cameras:
            path = os.path.join(root, f"{cam['name']}.png")
            _render_colour(bpy, scene, bpy.data.objects[cam["name"]], path, cam["resolution"],
                           cam["samples"])
            summary["images"].append({"file_name": _rel(path, root), "kind": "render_clean",
                                      "camera": cam["name"], "height": cam["resolution"],
                                      "width": cam["resolution"]})
        _finish(root, summary, t0)
        return summary
    _fault_injection(task)

    kind = _class_name(task["preset"])
    n_stages = int(task.get("stages") or 0)
    opts = engine.RunOptions.of(preset=task["preset"], count=int(task["count"]),
                                density_per_dm2=task.get("density_per_dm2"),
                                seed=int(task["seed"]), diameter_mm=tuple(task["diameter_mm"]),
                                placement=task.get("placement", "sun"),
                                strength=float(task.get("strength", 1.0)), stages=n_stages,
                                out_dir=os.path.join(root, "textures"))
    plans = pipeline.plan_objects(scene, objects, opts)
    for plan in plans:
        plan.job.run()
    textures = _textures(bpy, plans, character, image_files, MeshArrays)
    staged = n_stages > 1

    def stage_of(k):
        return k + 1 if staged else None

    # records and id maps before the files are written: writing quantises the result in place
    for t in textures:
        t["ids"], t["records"] = [], []
        tile = t["udim"]
        key = t["key"] = t["stem"] + (f".{t['tile']}" if t["tile"] is not None else "")
        for k, res in enumerate(t["results"]):
            # ground truth is the lesion a viewer sees (the id channel also marks the faint
            # fringe: ~35 % of a still's id texels, all of a young stage's)
            ids = dataset.visible_lesion_id(res.lesion_id, t["base"][..., :3], res.rgb[..., :3],
                                            t["encoding"])
            lesion_meta = res.report.get("lesion_meta", {})
            meta = {}
            for i in np.unique(ids[ids > 0]).tolist():
                m = {"kind": kind, "preset": task["preset"], "seed": int(task["seed"]),
                     "variant": task["variant"], "object": t["object"], "material": t["materials"][0],
                     "texture": key, "stage": stage_of(k), "stages": n_stages if staged else 0,
                     "lesion_id": int(i), "instance_id": int(i) + t["offset"]}
                m.update(lesion_meta.get(str(i), {}))      # seeds, target diameters, age
                meta[int(i)] = m
            recs = dataset.lesion_records(t["mesh"], ids, t["base"][..., :3], res.rgb[..., :3],
                                          t["encoding"], meta=meta, kind=kind, udim_tile=tile,
                                          tri_material=t["tri_material"], skip_off_surface=True)
            ids[~np.isin(ids, [r.id for r in recs])] = 0     # (ids only in the padding)
            t["ids"].append(ids)
            t["records"].append([r.to_dict() for r in recs])
    pipeline.apply_plans(plans)
    os.makedirs(os.path.join(root, "masks"), exist_ok=True)
    for t in textures:
        part, plan = t["part"], t["plan"]
        for k, (ids, recs) in enumerate(zip(t["ids"], t["records"])):
            if part is not None:
                colour, density = part.written[:2]
            else:
                colour, density = plan.written[k][:2]
            stage = stage_of(k)
            inst = os.path.join(root, "masks", dataset.mask_file_name(t["stem"], "instances",
                                                                      t["tile"], stage))
            write_png(inst, dataset.instance_mask_u16(ids))
            class_files = {}
            for name, m in dataset.class_masks(ids, {r["lesion_id"]: r["kind"] for r in recs},
                                               classes=(kind,)).items():
                p = os.path.join(root, "masks", dataset.mask_file_name(t["stem"], name, t["tile"],
                                                                       stage))
                write_png(p, m)
                class_files[name] = _rel(p, root)
            H, W = ids.shape
            summary["records"].extend(recs)
            summary["images"].append({
                "file_name": _rel(colour, root), "kind": "texture", "texture": t["key"],
                "object": t["object"],
                "material": t["materials"][0], "materials": t["materials"],
                "udim_tile": t["udim"],
                "stage": stage, "stages": n_stages if staged else 0, "height": H, "width": W,
                "density": _rel(density, root), "instances": _rel(inst, root),
                "class_masks": class_files})
            summary["annotations"].append(dataset.coco_annotations(
                ids, len(summary["images"]), {r["lesion_id"]: r["kind"] for r in recs},
                attributes={r["lesion_id"]: r for r in recs}))
    if cameras:
        _render_views(bpy, scene, core, dataset, write_png, pipeline, material_io, textures,
                      cameras, kind, root, summary, n_stages if staged else 0, opts.frame_start)
    summary["lesions"] = len(summary["records"])
    _finish(root, summary, t0)
    return summary


def _id_images(bpy, core, textures, k: int, folder: str) -> dict:
    """The instance ids of stage ``k`` as float images, one per (object, image): a plain
    image, or a tiled (UDIM) image whose tiles are the character's tile targets."""
    import numpy as np

    os.makedirs(folder, exist_ok=True)
    groups: dict = {}
    for t in textures:
        groups.setdefault(t["image_key"], []).append(t)
    out = {}
    for n, (key, ts) in enumerate(groups.items()):
        paths = []
        for t in ts:
            ids = t["ids"][k]
            inst_f = np.where(ids > 0, ids + t["offset"], 0).astype(np.float32)
            name = f"ids{n}" + (f".{t['tile']}" if t["tile"] is not None else "") + ".exr"
            path = os.path.join(folder, name)
            core.io.write_exr(path, {"R": inst_f, "G": inst_f, "B": inst_f})
            paths.append(path)
        img = bpy.data.images.load(sorted(paths)[0], check_existing=False)
        if ts[0]["tile"] is not None:
            img.source = "TILED"      # the other tiles are found beside the first
        img.name = ID_IMAGE
        img.colorspace_settings.is_data = True
        out[key] = (img, paths, ts)
    return out


def _render_views(bpy, scene, core, dataset, write_png, pipeline, material_io, textures,
                  cameras, kind, root, summary, stages: int, frame_start: int) -> None:
    """Each camera's colour render and its aligned instance and class masks, per stage (a
    growth bake shows stage k at frame ``frame_start + k - 1``)."""
    import numpy as np

    os.makedirs(os.path.join(root, "renders"), exist_ok=True)
    frame = scene.frame_current
    for k in range(max(stages, 1)):
        stage = k + 1 if stages else None
        if stages:
            scene.frame_set(frame_start + k)
        images = _id_images(bpy, core, textures, k, os.path.join(root, ".ids"))
        mats, swaps = [], []
        black = _id_material(bpy, None, None)
        mats.append(black)
        by_object: dict = {}
        for key, (img, _, ts) in images.items():
            t = ts[0]
            uv = pipeline.ATLAS_UV if t["uv_map"] == "atlas" else (
                t["uv_name"] or material_io.find_base_colour(bpy.data.objects[t["object"]]).uv_map)
            mat = _id_material(bpy, img, uv)
            mats.append(mat)
            for t in ts:
                for m in t["materials"]:
                    by_object.setdefault(t["object"], {})[m] = mat
        for oname, of_mat in by_object.items():
            for slot in bpy.data.objects[oname].material_slots:
                name = slot.material.name if slot.material else None
                swaps.append((slot, of_mat.get(name, black)))
        recs = [r for t in textures for r in t["records"][k]]
        by_instance = dataset.merge_parts(recs)
        kinds = {i: r["kind"] for i, r in by_instance.items()}
        suffix = f"_stage{stage:04d}" if stage else ""
        try:
            for cam in cameras:
                cobj = bpy.data.objects[cam["name"]]
                path = os.path.join(root, "renders", f"{cam['name']}{suffix}.png")
                _render_colour(bpy, scene, cobj, path, cam["resolution"], cam["samples"])
                ids = _render_ids(bpy, scene, cobj, os.path.join(root, "renders",
                                                                 f".{cam['name']}_ids.exr"),
                                  cam["resolution"], swaps, core) if swaps else np.zeros(
                                      (cam["resolution"],) * 2, np.int64)
                inst = os.path.join(root, "renders",
                                    dataset.mask_file_name(cam["name"], "instances", None, stage))
                write_png(inst, dataset.instance_mask_u16(ids))
                class_files = {}
                for name, m in dataset.class_masks(ids, kinds, classes=(kind,)).items():
                    p = os.path.join(root, "renders",
                                     dataset.mask_file_name(cam["name"], name, None, stage))
                    write_png(p, m)
                    class_files[name] = _rel(p, root)
                summary["images"].append({
                    "file_name": _rel(path, root), "kind": "render", "camera": cam["name"],
                    "stage": stage, "stages": stages, "height": cam["resolution"],
                    "width": cam["resolution"], "instances": _rel(inst, root),
                    "class_masks": class_files})
                summary["annotations"].append(dataset.coco_annotations(
                    ids, len(summary["images"]), kinds, attributes=by_instance))
        finally:
            for img, paths, _ in images.values():
                bpy.data.images.remove(img)
                for p in paths:
                    os.remove(p)
            for m in mats:
                bpy.data.materials.remove(m)
    try:
        os.rmdir(os.path.join(root, ".ids"))
    except OSError:
        pass
    if stages:
        scene.frame_set(frame)


def _finish(root: str, summary: dict, t0: float) -> None:
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    tmp = os.path.join(root, "variant.json.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=1)
    os.replace(tmp, os.path.join(root, "variant.json"))   # atomic: present = finished


def main(argv: list[str]) -> int:
    import bpy

    args = argv[argv.index("--") + 1:] if "--" in argv else []
    if not args:
        print("dataset task: error: give the task JSON after --", file=sys.stderr)
        return 1
    task = json.load(open(args[0], encoding="utf-8"))
    if not bpy.app.binary_path:       # bpy module: the .blend comes before --
        blend = next((a for a in argv[1:argv.index("--")] if a.endswith(".blend")), None)
        if blend is None:
            print("dataset task: error: no .blend given", file=sys.stderr)
            return 1
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(blend))
    try:
        s = run_task(task)
    except ValueError as exc:
        print(f"dataset task: error: {exc}", file=sys.stderr)
        return 1
    print(f"dataset task: variant {s['variant']}: {s.get('lesions', 0)} lesions, "
          f"{len(s['images'])} images, {s['seconds']:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    here = os.path.dirname(os.path.abspath(__file__))
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != here]
    code = main(sys.argv)
    if code:
        raise SystemExit(code)
