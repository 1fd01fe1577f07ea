"""Dataset task on real character layouts (issue 16 §1-2 with issue 12's fixtures): a CC4 body
(one material and one plain image per UDIM tile) and a Genesis 8 merged to one material over
a tiled image. The task plans them as the operator does (``pigment_addon.character``): each
record names the material and tile its lesion lies on, masks are written per material/tile
and equal that texture's lesion_id channel, COCO has one texture image per material/tile."""
from __future__ import annotations

import importlib.util
import json
import os
import sys

import numpy as np
import pytest

pytestmark = [pytest.mark.bpy, pytest.mark.slow]
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = sys.modules.get(spec.name)
    if mod is None:
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
    return mod


chars = _load("pigment_test_characters", os.path.join(ROOT, "tests", "blender", "characters.py"))
task_mod = _load("pigment_dataset_task", os.path.join(ROOT, "pigment_addon", "dataset_task.py"))
batch_mod = _load("pigment_dataset_batch", os.path.join(ROOT, "pigment_addon", "dataset_batch.py"))


def _camera_and_light(z=0.0, distance=0.6):
    """A camera ``distance`` m in front of the axis at height ``z`` (looking +Y) and a sun."""
    import math

    import bpy

    cam = bpy.data.objects.new("Camera_Front", bpy.data.cameras.new("Camera_Front"))
    cam.location = (0.0, -distance, z)
    cam.rotation_euler = (math.pi / 2, 0.0, 0.0)
    bpy.context.scene.collection.objects.link(cam)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.rotation_euler = (math.pi / 2, 0.0, 0.0)
    bpy.context.scene.collection.objects.link(sun)


def _run(folder, obj, camera=(0.0, 0.6), **over):
    _camera_and_light(*camera)
    objs = [o.name for o in obj] if isinstance(obj, tuple) else [obj.name]
    task = {"variant": "0000", "out_dir": os.path.join(folder, "out"), "objects": objs,
            "preset": "lentigo", "count": 40, "density_per_dm2": None, "diameter_mm": [10, 22],
            "seed": 5, "placement": "all", "strength": 1.0,
            "cameras": [{"name": "Camera_Front", "resolution": 64, "samples": 1}], **over}
    return task["out_dir"], task_mod.run_task(task)


def _png(path):
    import imageio.v3 as iio

    return iio.imread(path)


def _check(out, summary, expect_tile):
    """The shared checks; ``expect_tile(record)`` is the tile the fixture put its material in."""
    from pycocotools.coco import COCO

    sys.path.insert(0, ROOT)
    from core.io import read_exr

    textures = [im for im in summary["images"] if im["kind"] == "texture"]
    present = set()                      # (lesion id, tile, material) seen in the id maps
    for im in textures:
        lid = np.rint(read_exr(os.path.join(out, im["density"]))["lesion_id"]).astype(np.int64)
        inst = _png(os.path.join(out, im["instances"]))
        # the instance mask is the visible part of lesion_id (ΔE00 ≥ 1.5)
        assert inst.dtype == np.uint16 and ((inst == lid) | (inst == 0)).all(), im["instances"]
        assert inst.any() or not lid.any(), im["instances"]
        lid = inst.astype(np.int64)
        cls = _png(os.path.join(out, im["class_masks"]["lentigo"]))
        assert ((cls == 255) == (lid > 0)).all() and set(np.unique(cls)) <= {0, 255}
        present |= {(int(i), im["texture"], im["udim_tile"]) for i in np.unique(lid[lid > 0])}
    recs = summary["records"]
    assert {(r["lesion_id"], r["texture"], r["udim_tile"]) for r in recs} == present
    for r in recs:
        assert r["udim_tile"] == expect_tile(r), r
        u0, v0, u1, v1 = r["uv_bbox"]
        assert 0 <= u0 < u1 <= 1 and 0 <= v0 < v1 <= 1                       # within its tile
        du, dv = (r["udim_tile"] - 1001) % 10, (r["udim_tile"] - 1001) // 10
        assert r["uv_bbox_udim"] == pytest.approx([u0 + du, v0 + dv, u1 + du, v1 + dv], abs=1e-6)
    # COCO over the variant, as the batch merges it: loads, one annotation per texture record
    coco, lesions = batch_mod.merge(os.path.dirname(out), [dict(summary, variant="0000")])
    path = os.path.join(os.path.dirname(out), "annotations.json")
    with open(path, "w") as f:
        json.dump(coco, f)
    c = COCO(path)
    n_tex = sum(len(c.getAnnIds(imgIds=[im["id"]])) for im in c.dataset["images"]
                if im["kind"] == "texture")
    assert n_tex == len(recs) and len({r["uid"] for r in lesions}) == len(lesions)
    # the render's ids are the lesions' instance ids, each annotated once
    (render,) = [im for im in summary["images"] if im["kind"] == "render"]
    rid = _png(os.path.join(out, render["instances"])).astype(np.int64)
    seen = set(np.unique(rid[rid > 0]).tolist())
    assert seen and seen <= {r["instance_id"] for r in recs}
    return textures, recs


def test_cc4_udim_records_masks_and_coco_per_material_and_tile(addon, tmp_path):
    obj, tiles = chars.cc4_udim(str(tmp_path))
    out, s = _run(str(tmp_path), obj)
    textures, recs = _check(out, s, lambda r: tiles[r["material"]])
    skin = {"Std_Skin_Head", "Std_Skin_Body", "Std_Skin_Arm", "Std_Skin_Leg"}
    assert {im["material"] for im in textures} == skin            # one texture per skin material
    assert {im["udim_tile"]: im["material"] for im in textures} == {tiles[m]: m for m in skin}
    assert sorted(os.listdir(os.path.join(out, "masks"))) == sorted(
        f"CC_Base_Body_{m}_{w}.png" for m in skin for w in ("instances", "lentigo"))
    assert len({r["udim_tile"] for r in recs}) >= 3               # lesions on several tiles
    # one run: a lesion on two materials has the same id on both, and one render record
    ids = {}
    for r in recs:
        ids.setdefault(r["lesion_id"], set()).add(r["material"])
    crossing = [i for i, m in ids.items() if len(m) > 1]
    print("records per tile", {t: sum(r["udim_tile"] == t for r in recs) for t in sorted(tiles.values())},
          "lesions on two materials", len(crossing))
    assert crossing, "seed 5 puts lesions across a material border"
    ann = [a for a in s["annotations"][-1] if a["lesion_id"] in crossing]
    assert ann and all(len(a["attributes"]["parts"]) >= 2 for a in ann)


def test_daz_tiled_image_gives_one_texture_and_mask_set_per_tile(addon, tmp_path):
    obj, colours = chars.daz_g8_tiled(str(tmp_path))
    out, s = _run(str(tmp_path), obj)
    textures, recs = _check(out, s, lambda r: r["udim_tile"])
    assert sorted(im["udim_tile"] for im in textures) == sorted(colours)
    assert all(im["material"] == "Skin" for im in textures)
    for im in textures:
        t = im["udim_tile"]
        assert im["file_name"] == f"textures/Genesis8Female_pigment_color.{t}.png"
        assert im["instances"] == f"masks/Genesis8Female_instances.{t}.png"
    assert all(r["material"] == "Skin" for r in recs)
    # each record's tile holds its lesion: the id is in that tile's instance mask
    maps = {im["udim_tile"]: _png(os.path.join(out, im["instances"])) for im in textures}
    for r in recs:
        assert (maps[r["udim_tile"]] == r["lesion_id"]).sum() == r["texels"]


def test_daz_face_lips_ears_share_one_texture_and_records_name_the_material_under_them(
        addon, tmp_path):
    obj, tiles = chars.daz_g8_udim(str(tmp_path))
    out, s = _run(str(tmp_path), obj)
    textures, recs = _check(out, s, lambda r: tiles[r["material"]])
    face = [im for im in textures if im["udim_tile"] == 1001]
    assert len(face) == 1 and set(face[0]["materials"]) == {"Face", "Lips", "Ears"}
    on_face = {r["material"] for r in recs if r["udim_tile"] == 1001}
    print("materials of the lesions on the face map", on_face)
    assert on_face <= {"Face", "Lips", "Ears"} and len(on_face) >= 2
    assert all(r["material"] in r["materials"] for r in recs)


def test_metahuman_head_and_body_objects_are_one_run_with_a_texture_each(addon, tmp_path):
    head, body = chars.metahuman_head_and_body(str(tmp_path))
    out, s = _run(str(tmp_path), (head, body), camera=(1.5, 0.8))
    mats = {"head_lod0_mesh": "head_shader", "body_lod0_mesh": "body_shader"}
    textures, recs = _check(out, s, lambda r: 1001)
    assert {(im["object"], im["material"]) for im in textures} == set(mats.items())
    assert all(mats[r["object"]] == r["material"] for r in recs)
    assert {r["object"] for r in recs} == set(mats)
    # one draw: lesion ids are unique over both objects except where a lesion crosses the neck
    per_obj = {o: {r["lesion_id"] for r in recs if r["object"] == o} for o in mats}
    assert all(r["instance_id"] == r["lesion_id"] for r in recs)
    print("lesions on head, body, both:", len(per_obj["head_lod0_mesh"]),
          len(per_obj["body_lod0_mesh"]), len(per_obj["head_lod0_mesh"] & per_obj["body_lod0_mesh"]))


def test_growth_stages_on_a_several_material_character_are_refused_by_name(addon, tmp_path):
    obj, _ = chars.cc4_udim(str(tmp_path))
    with pytest.raises(ValueError, match="growth bakes"):
        _run(str(tmp_path), obj, stages=3)
