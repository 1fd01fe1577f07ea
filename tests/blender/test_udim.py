"""UDIM tiles (issue 12 §3): a tiled image set (one material over tiles 1001-1004) and the
textures-per-tile layout (one material and one plain image per tile), lesions continuous
across tile borders at one mm scale, written as tile sets and wired as a tiled image."""
from __future__ import annotations

import importlib.util
import math
import os
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.bpy


def load_image(name, file):
    spec = importlib.util.spec_from_file_location(
        name, os.path.join(os.path.dirname(os.path.abspath(__file__)), file))
    mod = sys.modules.get(spec.name)
    if mod is None:
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
    return mod


chars = load_image("pigment_test_characters", "characters.py")
checks = load_image("pigment_test_multi_checks", "multi_checks.py")

R_MM = 120.0     # the stand-ins' sphere radius


def _ring_point(lat_deg):
    a = math.radians(lat_deg)
    return np.array([R_MM * math.cos(a), 0.0, R_MM * math.sin(a)])


@pytest.mark.parametrize("build, lat, sides", [
    # CC4 Std_Skin_Body | Std_Skin_Head meet on the 22.5° vertex ring (tiles 1002 | 1001)
    ("cc4_udim", 22.5, ("Std_Skin_Body", "Std_Skin_Head")),
    # Genesis 8 merged to one tiled material: torso 1002 | face 1001 on the 33.75° ring
    ("daz_g8_tiled", 33.75, (1002, 1001)),
    # Genesis 8, one material per tile: Torso (1002) | Ears (1001, on the face map that Face,
    # Lips and Ears share: one target named after Face) on the 33.75° ring
    ("daz_g8_udim", 33.75, ("Torso", "Face"))])
def test_a_lesion_across_a_tile_border_has_one_size_on_both_sides(addon, tmp_path, build, lat,
                                                                   sides):
    import bpy

    obj, _ = getattr(chars, build)(str(tmp_path))
    seed = _ring_point(lat)
    d = 16.0
    cp, results = checks.plan_and_run(addon, bpy.context.scene, [obj], placement="points",
                                      points_mm=(tuple(seed),), diameter_mm=(d, d), count=1,
                                      irregularity=0.0)
    measured = checks.lesion_sides(addon, cp, results, seed)
    key = [p.tile if isinstance(sides[0], int) else p.materials[0] for p in cp.parts]
    a, b = (measured[key.index(s)] for s in sides)
    print(build, a, b)
    # the lesion continues across the border: a sizeable share on each side ...
    assert min(a[0], b[0]) > 0.3 * max(a[0], b[0]), (a, b)
    # ... with the same radius in mm on both sides (±15 %) ...
    assert abs(a[1] - b[1]) <= 0.15 * max(a[1], b[1]), (a, b)
    # ... and one lesion: the same id in both targets, none anywhere else
    ids = [set(np.unique(r.maps["lesion_id"]).tolist()) - {0} for r in results]
    assert ids[key.index(sides[0])] == ids[key.index(sides[1])] == {1}
    others = [i for i, k in enumerate(key) if k not in sides]
    assert all(not ids[i] for i in others)
    # the same lesion away from any border (inside the first side's tile) has the same area
    # as the two halves together (±15 %): one mm scale on both textures
    inner = _ring_point(lat - 11.0)
    cp2, res2 = checks.plan_and_run(addon, bpy.context.scene, [obj], placement="points",
                                    points_mm=(tuple(inner),), diameter_mm=(d, d), count=1,
                                    irregularity=0.0)
    whole = sum(a for a, _ in checks.lesion_sides(addon, cp2, res2, inner))
    assert abs(a[0] + b[0] - whole) <= 0.15 * whole, (a[0] + b[0], whole)


def test_a_tiled_image_gets_a_tile_set_wired_as_a_tiled_image(addon, tmp_path):
    """Daz Genesis 8 merged to one material over a UDIM tile set: every tile's own pixels
    (read from its file: Blender's ``pixels`` hold tile 1001 only) get the lesions of their
    faces, written as ``NAME_pigment_color.<UDIM>.png`` + ``NAME_pigment_density.<UDIM>.exr``
    and loaded as one tiled image; the fingernails and the tint are left alone."""
    import bpy

    obj, colours = chars.daz_g8_tiled(str(tmp_path))
    before = {m.name: chars.all_links(m) for m in bpy.data.materials}
    images0 = sorted(i.name for i in bpy.data.images)
    (run,) = addon.pigment_addon.pipeline.run_sync(
        bpy.context.scene, [obj],
        addon.pigment_addon.engine.RunOptions.of(count=40, placement="all", seed=1,
                                                 diameter_mm=(6.0, 20.0)))
    assert sorted(t["tile"] for t in run["targets"]) == [1001, 1002, 1003, 1004]
    assert all(t["lesions"] >= 1 for t in run["targets"]), run["targets"]
    assert run["materials"] == {"Skin": run["lesions"]}
    mat = bpy.data.materials["Skin"]
    tex = mat.node_tree.nodes["Pigment Lesions"]
    assert chars.reaches_base_colour(mat, mat.node_tree, tex.outputs["Color"])
    img = tex.image
    assert img.source == 'TILED' and "<UDIM>" in img.filepath
    assert sorted(t.number for t in img.tiles) == [1001, 1002, 1003, 1004]
    dens = mat.node_tree.nodes["Pigment Density"].image
    assert dens.source == 'TILED' and sorted(t.number for t in dens.tiles) == [1001, 1002, 1003, 1004]
    (lk,) = chars.sock(mat.node_tree.nodes["Pigment Mix"].outputs, "Result_Color").links
    assert (lk.to_node.name, lk.to_socket.identifier) == ("Mix", "B_Color")   # tint on top
    for tile, rgb in colours.items():
        new = checks.read_png(addon, str(tmp_path / f"{obj.name}_pigment_color.{tile}.png")).rgb
        old = checks.read_png(addon, str(tmp_path / f"G8FBaseMapD.{tile}.png")).rgb
        assert (tmp_path / f"{obj.name}_pigment_density.{tile}.exr").is_file()
        # each tile keeps its own skin (its own shade, not tile 1001's) ...
        same = np.abs(new - old).max(axis=-1) <= 1 / 255
        assert same.mean() > 0.8, (tile, float(same.mean()))
        np.testing.assert_allclose(np.median(new.reshape(-1, 3), axis=0) * 255, rgb, atol=3)
        # ... and its lesions, darker than the skin
        changed = ~same
        # (at least 10 visibly changed texels per lesion on the tile: the arm tile is a thin
        # band that may hold one 6 mm lesion, about 25 texels of this 256² fixture)
        n_les = {t["tile"]: t["lesions"] for t in run["targets"]}[tile]
        assert changed.sum() >= 10 * n_les and (new - old)[changed].mean() < -0.02, \
            (tile, int(changed.sum()), n_les)
    # Blender shows tile 1001 of the wired image: the written file's pixels
    np.testing.assert_allclose(checks.image_pixels(img)[..., :3],
                               checks.read_png(addon, str(tmp_path / f"{obj.name}_pigment_color.1001.png")).rgb,
                               atol=1 / 255)
    assert chars.all_links(bpy.data.materials["Fingernails"]) == before["Fingernails"]
    assert addon.pigment_addon.pipeline.remove(obj)
    assert {m.name: chars.all_links(m) for m in bpy.data.materials} == before
    assert sorted(i.name for i in bpy.data.images) == images0


def test_a_plain_image_under_faces_in_several_tiles_is_refused(addon, tmp_path):
    import bpy

    obj, _ = chars.daz_g8_tiled(str(tmp_path))
    mat = bpy.data.materials["Skin"]
    plain = bpy.data.images.load(str(tmp_path / "G8FBaseMapD.1002.png"), check_existing=False)
    mat.node_tree.nodes["Texture"].image = plain
    before = {m.name: chars.all_links(m) for m in bpy.data.materials}
    with pytest.raises(RuntimeError, match=r"faces in UDIM tiles \[1001, 1002, 1003, 1004\] "
                                           r"but its image .* is one plain image"):
        bpy.ops.pigment.add_age_spots(count=4)
    assert {m.name: chars.all_links(m) for m in bpy.data.materials} == before



def test_a_missing_tile_file_is_refused_naming_the_tile(addon, tmp_path):
    import bpy

    obj, _ = chars.daz_g8_tiled(str(tmp_path))
    os.remove(tmp_path / "G8FBaseMapD.1003.png")
    before = {m.name: chars.all_links(m) for m in bpy.data.materials}
    with pytest.raises(RuntimeError, match=r"tile 1003 of tiled image 'G8FBaseMapD' is not a "
                                           r"file on disk"):
        bpy.ops.pigment.add_age_spots(count=4)
    assert {m.name: chars.all_links(m) for m in bpy.data.materials} == before
    assert not list(tmp_path.glob("*_pigment_*"))


def test_the_report_line_counts_lesions_per_material(addon):
    line = addon.pigment_addon.reporting.summary(
        {"object": "CC_Base_Body", "lesions": 5,
         "materials": {"Std_Skin_Head": 2, "Std_Skin_Body": 3}})
    assert line == "CC_Base_Body: 5 lesions (per material: Std_Skin_Head 2, Std_Skin_Body 3)"


def test_a_second_run_on_a_tile_set_replaces_the_first(addon, tmp_path):
    import bpy

    obj, _ = chars.daz_g8_tiled(str(tmp_path))
    before = {m.name: chars.all_links(m) for m in bpy.data.materials}
    images0 = sorted(i.name for i in bpy.data.images)
    assert bpy.ops.pigment.add_age_spots(count=6) == {'FINISHED'}
    first = checks.read_png(addon, str(tmp_path / f"{obj.name}_pigment_color.1002.png")).rgb
    assert bpy.ops.pigment.add_age_spots(count=6, seed=5) == {'FINISHED'}
    second = checks.read_png(addon, str(tmp_path / f"{obj.name}_pigment_color.1002.png")).rgb
    assert not np.array_equal(first, second)
    mat = bpy.data.materials["Skin"]
    assert sum(n.name.startswith("Pigment") for n in mat.node_tree.nodes) == 3   # mix + 2 images
    pig = sorted(i.name for i in bpy.data.images if "Pigment" in i.name)
    assert pig == ["Genesis8Female Pigment Colour", "Genesis8Female Pigment Density"]
    assert mat.node_tree.nodes["Pigment Lesions"].image.source == 'TILED'
    assert bpy.ops.pigment.remove_lesions() == {'FINISHED'}
    assert {m.name: chars.all_links(m) for m in bpy.data.materials} == before
    assert sorted(i.name for i in bpy.data.images) == images0
