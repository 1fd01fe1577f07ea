"""Several skin materials and UDIM tiles on one mesh (issue 12 §2-3, fixtures of §8).

``material_io.skin_targets`` lists which slots are skin, with their image and tiles; a run
puts one placement over every skin slot (``pigment_addon.character``), each slot's lesions on
its own image; several selected objects (MetaHuman head + body) are one character-wide draw.
"""
from __future__ import annotations

import importlib.util
import os
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.bpy
NODE_COLOUR = "Pigment Lesions"   # pigment_addon.node_trace.NODE_COLOUR

_spec = importlib.util.spec_from_file_location(
    "pigment_test_characters", os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                            "characters.py"))
chars = sys.modules.get(_spec.name)
if chars is None:
    chars = importlib.util.module_from_spec(_spec)
    sys.modules[_spec.name] = chars
    _spec.loader.exec_module(chars)
_spec2 = importlib.util.spec_from_file_location(
    "pigment_test_multi_checks", os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                              "multi_checks.py"))
checks = sys.modules.get(_spec2.name)
if checks is None:
    checks = importlib.util.module_from_spec(_spec2)
    sys.modules[_spec2.name] = checks
    _spec2.loader.exec_module(checks)


def test_cc4_skin_targets_are_the_four_skin_slots_each_in_its_tile(addon, tmp_path):
    obj, tiles = chars.cc4_udim(str(tmp_path))
    targets = addon.pigment_addon.material_io.skin_targets(obj)
    skin = {t.material.name: t for t in targets if t.is_skin}
    assert sorted(skin) == ["Std_Skin_Arm", "Std_Skin_Body", "Std_Skin_Head", "Std_Skin_Leg"]
    for name, t in skin.items():
        assert t.tiles == (tiles[name],), (name, t.tiles)
        assert t.image.name == f"{name}_Diffuse.png"
        node, ident = t.base.link_to                               # wired outside the group
        assert node == "rl_skin_shader" and not t.base.tree_path
        assert chars.sock(t.material.node_tree.nodes[node].inputs, ident).name == "Diffuse Map"
    others = {t.material.name: t.why for t in targets if not t.is_skin}
    assert "nail" in others["Std_Nails"]
    assert "Std_Eye_L" in others
    assert sum(t.faces for t in targets) == len(obj.data.polygons)


def test_daz_g8_skin_targets_follow_the_genesis8_tile_table(addon, tmp_path):
    obj, tiles = chars.daz_g8_udim(str(tmp_path))
    targets = addon.pigment_addon.material_io.skin_targets(obj)
    skin = {t.material.name: t for t in targets if t.is_skin}
    assert sorted(skin) == ["Arms", "Ears", "Face", "Legs", "Lips", "Torso"]
    for name, t in skin.items():
        assert t.tiles == (tiles[name],)
        assert t.base.image_node.name == "Texture"
        assert t.base.link_to == ("Mix", "B_Color")      # the tint stays on top
    assert skin["Face"].image == skin["Lips"].image == skin["Ears"].image
    assert {t.material.name for t in targets if not t.is_skin} == {"Fingernails", "Toenails"}


def test_skin_targets_skip_hidden_faces_and_change_nothing(addon, h, tmp_path):
    import bpy

    obj, _ = chars.cc4_udim(str(tmp_path))
    head = bpy.data.materials["Std_Skin_Head"]
    for p in obj.data.polygons:
        if obj.material_slots[p.material_index].material == head:
            p.hide = True
    before = {m.name: chars.all_links(m) for m in bpy.data.materials}
    names = [t.material.name for t in addon.pigment_addon.material_io.skin_targets(obj)]
    assert "Std_Skin_Head" not in names
    assert {m.name: chars.all_links(m) for m in bpy.data.materials} == before


SKIN = {"cc4_udim": {"Std_Skin_Head": "Std_Skin_Head", "Std_Skin_Body": "Std_Skin_Body",
                     "Std_Skin_Arm": "Std_Skin_Arm", "Std_Skin_Leg": "Std_Skin_Leg"},
        # Face, Lips and Ears share the face map: one output named after Face
        "daz_g8_udim": {"Face": "Face", "Lips": "Face", "Ears": "Face", "Torso": "Torso",
                        "Legs": "Legs", "Arms": "Arms"}}
NOT_SKIN_OF = {"cc4_udim": ("Std_Nails", "Std_Eye_L"), "daz_g8_udim": ("Fingernails", "Toenails")}


def _lesion_shows(addon, mat, base_path, colour_path):
    """The material's Pigment Colour node reaches Base Color, and its written texture is
    darker than the skin image where the lesions changed it (lentigo)."""
    tex = mat.node_tree.nodes[NODE_COLOUR]
    assert chars.reaches_base_colour(mat, mat.node_tree, tex.outputs["Color"]), mat.name
    assert os.path.normpath(bpy_abspath(tex.image.filepath)) == os.path.normpath(colour_path)
    new = checks.read_png(addon, colour_path).rgb
    old = checks.read_png(addon, base_path).rgb
    diff = new - old
    changed = np.abs(diff).max(axis=-1) > 4 / 255
    assert changed.sum() > 50, (mat.name, int(changed.sum()))
    assert diff[changed].mean() < -0.02, (mat.name, float(diff[changed].mean()))


def bpy_abspath(p):
    import bpy

    return bpy.path.abspath(p)


@pytest.mark.parametrize("build", ["cc4_udim", "daz_g8_udim"])
def test_every_skin_material_gets_lesions_on_its_own_image_and_remove_restores_all(
        addon, tmp_path, build):
    """One placement over every skin slot (one material and one plain image per UDIM tile:
    each image covers its material's tile); non-skin slots and overlays are left alone."""
    import bpy

    obj, _ = getattr(chars, build)(str(tmp_path))
    before = {m.name: chars.all_links(m) for m in bpy.data.materials}
    images0 = sorted(i.name for i in bpy.data.images)
    bases = {m: os.path.normpath(bpy_abspath(addon.pigment_addon.material_io.find_base_colour(
        obj, bpy.data.materials[m]).image.filepath)) for m in SKIN[build]}
    res = addon.pigment_addon.pipeline.run_sync(
        bpy.context.scene, [obj],
        addon.pigment_addon.engine.RunOptions.of(count=40, placement="all", seed=1,
                                                 diameter_mm=(6.0, 20.0)))
    (run,) = res
    assert run["lesions"] <= 40
    assert set(run["materials"]) == set(SKIN[build])
    assert all(n >= 1 for n in run["materials"].values()), run["materials"]
    assert addon.pigment_addon.pipeline.last_run(obj)["lesions"] == run["lesions"]
    for m, stem in SKIN[build].items():
        mat = bpy.data.materials[m]
        colour = tmp_path / f"{obj.name}_{stem}_pigment_color.png"
        assert colour.is_file() and (tmp_path / f"{obj.name}_{stem}_pigment_density.exr").is_file()
        _lesion_shows(addon, mat, bases[m], str(colour))
    for m in NOT_SKIN_OF[build]:
        assert chars.all_links(bpy.data.materials[m]) == before[m]
    if build == "cc4_udim":   # wired outside the shared group: the AO multiply stays inside
        for m in SKIN[build]:
            mix = bpy.data.materials[m].node_tree.nodes["Pigment Mix"]
            (lk,) = chars.sock(mix.outputs, "Result_Color").links
            assert (lk.to_node.name, lk.to_socket.name) == ("rl_skin_shader", "Diffuse Map")
        assert chars.all_links(bpy.data.materials["Std_Skin_Head"])["rl_skin_shader"] == \
            before["Std_Skin_Head"]["rl_skin_shader"]
    else:                     # the Diffeomorphic MULTIPLY tint stays on top of the lesions
        for m in SKIN[build]:
            mix = bpy.data.materials[m].node_tree.nodes["Pigment Mix"]
            (lk,) = chars.sock(mix.outputs, "Result_Color").links
            assert (lk.to_node.name, lk.to_socket.identifier) == ("Mix", "B_Color")
    assert addon.pigment_addon.pipeline.remove(obj)
    assert {m.name: chars.all_links(m) for m in bpy.data.materials} == before
    assert sorted(i.name for i in bpy.data.images) == images0


def test_the_operator_textures_every_skin_slot_whichever_slot_is_active(addon, tmp_path):
    import bpy

    obj, _ = chars.cc4_udim(str(tmp_path))
    obj.active_material_index = next(i for i, s in enumerate(obj.material_slots)
                                     if s.material.name == "Std_Eye_L")
    before = {m.name: chars.all_links(m) for m in bpy.data.materials}
    assert bpy.ops.pigment.add_age_spots(count=12) == {'FINISHED'}
    for m in SKIN["cc4_udim"]:
        assert "Pigment Mix" in bpy.data.materials[m].node_tree.nodes
    assert "Pigment Mix" not in bpy.data.materials["Std_Eye_L"].node_tree.nodes
    for g in bpy.data.node_groups:
        assert "Pigment Mix" not in g.nodes
    # a second run replaces the first (no second Pigment Mix, no stale images)
    assert bpy.ops.pigment.add_age_spots(count=12, seed=2) == {'FINISHED'}
    assert sum(n.name.startswith("Pigment Mix") for m in bpy.data.materials
               for n in m.node_tree.nodes) == 4
    assert bpy.ops.pigment.remove_lesions() == {'FINISHED'}
    assert {m.name: chars.all_links(m) for m in bpy.data.materials} == before
    assert not [i.name for i in bpy.data.images if "Pigment" in i.name]


def test_metahuman_head_and_body_are_one_character_wide_draw(addon, h, tmp_path):
    """Two objects, two materials, two texture-logic groups: one draw over the union (the
    head is not over-seeded), each object's texture gets its lesions, Remove restores both."""
    import bpy
    from importlib import import_module

    head, body = chars.metahuman_head_and_body(str(tmp_path))
    mats = [o.active_material for o in (head, body)]
    links0 = [chars.all_links(m) for m in mats]
    mio = addon.pigment_addon.material_io
    assert mio.find_base_colour(head).image_node.name == "head_color_map"
    assert mio.find_base_colour(body).image_node.name == "body_color_map"
    # density per area over the union: sites per dm² on the head and on the body agree
    pl, eng = addon.pigment_addon.pipeline, addon.pigment_addon.engine
    (cp,) = pl.plan_objects(bpy.context.scene, [head, body], eng.RunOptions.of(count=30))
    core = import_module(addon.__name__ + ".core.surface.pipeline")
    settings = import_module(addon.__name__ + ".core.surface.settings")
    n_head = len(cp.objects[0].mesh.triangles)
    areas = []
    for o in cp.objects:
        p = o.mesh.positions_mm[o.mesh.triangles]
        areas.append(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]),
                                          axis=1).sum() / 1e4)
    on_head = np.concatenate([core.place(cp.mesh, settings.LesionSettings(
        count=3000, placement="all", seed=s)).sites.triangles < n_head for s in (1, 2, 3)])
    ratio = (on_head.sum() / areas[0]) / ((~on_head).sum() / areas[1])
    print("head/body sites per dm2", ratio)
    assert 0.75 < ratio < 1.33, ratio          # separate draws of 30 each: x12 here
    assert bpy.ops.pigment.add_age_spots(count=30) == {'FINISHED'}
    res = [pl.last_run(o) for o in (head, body)]
    assert res[0]["targets"] == res[1]["targets"], (res[0], res[1])   # one run, on both
    assert res[0]["lesions"] <= 30
    assert set(res[0]["per_object"]) == {"head_lod0_mesh", "body_lod0_mesh"}
    # a lesion across the neck counts on both objects, once in the total
    assert max(res[0]["per_object"].values()) <= res[0]["lesions"] <= \
        sum(res[0]["per_object"].values())
    for o, m in zip((head, body), mats):
        assert "Pigment Mix" in m.node_tree.nodes
        assert (tmp_path / f"{o.name}_pigment_color.png").is_file()   # one image: today's name
        tex = m.node_tree.nodes[NODE_COLOUR]
        assert chars.reaches_base_colour(m, m.node_tree, tex.outputs["Color"])
    for k in (1, 2, 3):   # the animated colour maps still mix in on top
        assert head.active_material.node_tree.nodes[f"head_cm{k}_color_map"].outputs[0].links
    assert bpy.ops.pigment.remove_lesions() == {'FINISHED'}
    assert [chars.all_links(m) for m in mats] == links0


def test_batch_objects_head_body_is_one_draw(addon, tmp_path):
    """``--objects A B`` in the batch: one character-wide draw, one line, one file pair per
    object's texture."""
    import re
    import subprocess

    chars.metahuman_head_and_body(str(tmp_path))
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    user = tmp_path / "user"
    user.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    r = subprocess.run([sys.executable, os.path.join(root, "pigment_addon", "batch.py"),
                        str(tmp_path / "character.blend"), "--", "--objects", "head_lod0_mesh",
                        "body_lod0_mesh", "--count", "12", "--no-save"],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    m = re.search(r"^head_lod0_mesh, body_lod0_mesh: (\d+) lesions?", r.stdout, re.M)
    assert m and 1 <= int(m.group(1)) <= 12, r.stdout[-2000:]
    for o in ("head_lod0_mesh", "body_lod0_mesh"):
        assert (tmp_path / f"{o}_pigment_color.png").is_file()
        assert (tmp_path / f"{o}_pigment_density.exr").is_file()


def test_a_lesion_at_the_neck_continues_from_the_body_onto_the_head(addon, tmp_path):
    """The joined mesh is one world space in mm, welded where the head's neck ring meets the
    body's top ring: a lesion seeded on the seam lands on both objects' textures with one id
    and the same radius in mm on both sides (±15 %)."""
    import bpy

    head, body = chars.metahuman_head_and_body(str(tmp_path))
    a = np.radians(45.0)
    seed = np.array([100.0 * np.cos(a) * np.cos(np.radians(5.6)),
                     100.0 * np.cos(a) * np.sin(np.radians(5.6)), 1600.0 - 100.0 * np.sin(a)])
    cp, results = checks.plan_and_run(addon, bpy.context.scene, [head, body],
                                      placement="points", points_mm=(tuple(seed),),
                                      diameter_mm=(16.0, 16.0), count=1, irregularity=0.0)
    assert [p.obj_name for p in cp.parts] == ["head_lod0_mesh", "body_lod0_mesh"]
    ids = [set(np.unique(r.maps["lesion_id"]).tolist()) - {0} for r in results]
    assert ids == [{1}, {1}], ids
    (ah, rh), (ab, rb) = checks.lesion_sides(addon, cp, results, seed)
    print("neck", ah, rh, ab, rb)
    assert min(ah, ab) > 0.3 * max(ah, ab), (ah, ab)
    assert abs(rh - rb) <= 0.15 * max(rh, rb), (rh, rb)


def test_the_not_skin_words_are_a_setting_the_user_can_edit(addon, tmp_path):
    import bpy

    props = bpy.context.scene.pigment
    assert addon.pigment_addon.properties.not_skin_of(props) == \
        addon.pigment_addon.material_io.NOT_SKIN
    obj, _ = chars.cc4_udim(str(tmp_path))
    props = bpy.context.scene.pigment
    props.not_skin += ", Skin_Arm"
    assert bpy.ops.pigment.add_age_spots(count=12) == {'FINISHED'}
    for m in ("Std_Skin_Head", "Std_Skin_Body", "Std_Skin_Leg"):
        assert "Pigment Mix" in bpy.data.materials[m].node_tree.nodes
    assert "Pigment Mix" not in bpy.data.materials["Std_Skin_Arm"].node_tree.nodes
    assert "Std_Skin_Arm" not in addon.pigment_addon.pipeline.last_run(obj)["materials"]


def test_the_modal_path_runs_the_character_and_escape_changes_nothing(addon, tmp_path):
    """Timer ticks advance the one character-wide job (CC4, four skin materials); Esc
    cancels it with nothing written or wired."""
    import types

    import bpy

    ops = addon.pigment_addon.operators
    opts = addon.pigment_addon.engine.RunOptions.of(count=8, placement="all", seed=1)

    class Run(ops._LesionRun):
        def __init__(self):
            self.reports = []

        def report(self, kind, msg):
            self.reports.append((set(kind), msg))

        def run_options(self, context):
            return opts

    class WM:
        def progress_begin(self, a, b): pass
        def progress_update(self, v): pass
        def progress_end(self): pass
        def event_timer_remove(self, t): pass

    obj, _ = chars.cc4_udim(str(tmp_path))
    before = {m.name: chars.all_links(m) for m in bpy.data.materials}
    files0 = sorted(os.listdir(tmp_path))
    ctx = types.SimpleNamespace(window_manager=WM(), scene=bpy.context.scene,
                                workspace=types.SimpleNamespace(status_text_set=lambda s: None),
                                selected_objects=[obj], active_object=obj)
    tick = types.SimpleNamespace(type='TIMER')
    run = Run()
    run._plans = run._plan(ctx)
    assert run.modal(ctx, tick) == {'RUNNING_MODAL'}
    assert run.modal(ctx, types.SimpleNamespace(type='ESC')) == {'CANCELLED'}
    assert {m.name: chars.all_links(m) for m in bpy.data.materials} == before
    assert sorted(os.listdir(tmp_path)) == files0
    run = Run()
    run._plans = run._plan(ctx)
    ret, n = {'RUNNING_MODAL'}, 0
    while ret == {'RUNNING_MODAL'}:
        ret = run.modal(ctx, tick)
        n += 1
        assert n < 10000
    assert ret == {'FINISHED'}, run.reports
    info = [m for k, m in run.reports if k == {'INFO'}]
    assert info and "per material: " in info[0], info
    for m in SKIN["cc4_udim"]:
        assert "Pigment Mix" in bpy.data.materials[m].node_tree.nodes


def test_the_body_shape_is_judged_on_the_whole_character(addon, tmp_path):
    """The top of a headless body is judged as the head when the body is read alone; in the
    character-wide mesh the head is above it, so the neck base is not the head."""
    import bpy
    from importlib import import_module

    head, body = chars.metahuman_head_and_body(str(tmp_path))
    pl, eng = addon.pigment_addon.pipeline, addon.pigment_addon.engine
    (cp,) = pl.plan_objects(bpy.context.scene, [head, body], eng.RunOptions.of(count=30))
    placement = import_module(addon.__name__ + ".core.surface.placement")
    neck_base = np.array([[70.0, 0.0, 1450.0]])          # on the body, 8 cm below the seam
    alone = placement.body_region_of_points(cp.objects[1].mesh, neck_base)
    union = placement.body_region_of_points(cp.mesh, neck_base)
    assert list(alone) == ["head"] and list(union) != ["head"], (alone, union)
