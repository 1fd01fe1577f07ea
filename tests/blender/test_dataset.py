"""Dataset batch (issue 16): 4 variants on a 2-worker LocalCluster, COCO that loads in
pycocotools, masks equal to the lesion_id channel where the colour visibly changed, rendered masks on the rendered changes,
a killed task retried, a second run resumed with the same bytes."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytestmark = [pytest.mark.bpy, pytest.mark.slow]

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BATCH = os.path.join(ROOT, "pigment_addon", "batch.py")


def _batch(*args, env=None):
    return subprocess.run([sys.executable, BATCH, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=900, env=env)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("dataset")
    r = subprocess.run([sys.executable, os.path.join(ROOT, "sample_scenes", "build_character.py"),
                        "--out", str(d / "character.blend"), "--texture-size", "256"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    manifest = {"scene": "character.blend", "objects": ["Character"], "variants": 4, "seed": 3,
                "presets": ["lentigo", "lentigo", "lentigo", "igh"], "count": 12,
                "diameter_mm": [8, 25], "retries": 2, "render_clean": True,
                "cameras": [{"name": "Camera_Face", "resolution": 96, "samples": 2}]}
    (d / "manifest.json").write_text(json.dumps(manifest))
    kills = d / "kills"
    kills.mkdir()
    env = dict(os.environ, PIGMENT_DATASET_KILL_ONCE=str(kills))
    r = _batch("--manifest", str(d / "manifest.json"), "--out-dir", str(d / "out"), "--workers", "2",
               env=env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return d, r.stdout


def _png(path):
    import imageio.v3 as iio

    return iio.imread(path)


def test_every_variant_finished_although_each_was_killed_once(dataset):
    d, out = dataset
    assert sorted(os.listdir(d / "kills")) == [f"killed_{k:04d}" for k in range(4)]
    for k in range(4):
        assert (d / "out" / "variants" / f"{k:04d}" / "variant.json").is_file()
    assert out.count("lesions,") == 5 and "FAILED" not in out      # 4 variants + clean renders


def test_coco_loads_and_annotations_match_the_masks(dataset):
    from pycocotools.coco import COCO

    d, _ = dataset
    coco = COCO(str(d / "out" / "annotations.json"))
    kinds = {c["id"]: c["name"] for c in coco.loadCats(coco.getCatIds())}
    textures = [im for im in coco.dataset["images"] if im["kind"] == "texture"]
    renders = [im for im in coco.dataset["images"] if im["kind"] == "render"]
    assert len(textures) == 4 and len(renders) == 4
    lesions = json.loads((d / "out" / "lesions.json").read_text())
    assert len({r["uid"] for r in lesions}) == len(lesions) > 0
    for im in textures + renders:
        inst = _png(d / "out" / im["instances"]).astype(np.int64)
        anns = coco.loadAnns(coco.getAnnIds(imgIds=[im["id"]]))
        union = np.zeros(inst.shape, bool)
        for a in anns:
            m = coco.annToMask(a).astype(bool)
            key = "lesion_id" if im["kind"] == "texture" else "instance_id"
            assert (m == (inst == a["attributes"][key])).all()
            assert kinds[a["category_id"]] == a["attributes"]["kind"]
            union |= m
        assert (union == (inst > 0)).all()
        for name, path in im["class_masks"].items():
            cm = _png(d / "out" / path)
            assert cm.dtype == np.uint8 and set(np.unique(cm)) <= {0, 255}
    igh = [r for r in lesions if r["variant"] == "0003"]
    assert igh and all(r["kind"] == "igh" and r["delta_lab"][0] > 0 for r in igh)
    assert all(r["delta_lab"][0] < 0 for r in lesions if r["kind"] == "lentigo")


def test_texture_instance_mask_is_the_lesion_id_where_the_colour_visibly_changed(dataset):
    """The instance mask is the density EXR's lesion_id on the texels whose colour changed by
    ΔE00 ≥ 1.5 against the base texture, and 0 elsewhere (the id channel's faint fringe is
    not ground truth a viewer could see)."""
    import colour

    sys.path.insert(0, ROOT)
    from core.io import read_exr

    d, _ = dataset
    base = _png(d / "character_skin.png")[..., :3] / 255.0
    fringe = 0
    for k in range(4):
        v = d / "out" / "variants" / f"{k:04d}"
        lid = np.rint(read_exr(v / "textures" / "Character_pigment_density.exr")["lesion_id"])
        new = _png(v / "textures" / "Character_pigment_color.png")[..., :3] / 255.0
        cs = colour.RGB_COLOURSPACES["sRGB"]
        lab = [colour.XYZ_to_Lab(colour.RGB_to_XYZ(x, cs, apply_cctf_decoding=True)) for x in (base, new)]
        dE = colour.delta_E(*lab, method="CIE 2000")
        visible = dE >= 1.5
        inst = _png(v / "masks" / "Character_instances.png")
        assert inst.any()
        # (the masks are made from the unquantised result: texels within 0.5 of the level
        # may fall either way once the texture is written in 8 bits, ±0.5/255 a channel)
        sure = np.abs(dE - 1.5) > 0.5
        np.testing.assert_array_equal(inst[sure], np.where(visible, lid, 0)[sure])
        assert np.isin(inst[~sure], [0]).sum() + (inst[~sure] == lid[~sure]).sum() == (~sure).sum()
        fringe += int(((lid > 0) & ~visible).sum())
    assert fringe > 0        # the id channel does reach past the visible lesion


def test_rendered_masks_lie_on_the_rendered_colour_changes(dataset):
    d, _ = dataset
    clean = _png(d / "out" / "clean" / "Camera_Face.png")[..., :3].astype(int)
    inside = outside = changed_total = 0
    for k in range(4):
        v = d / "out" / "variants" / f"{k:04d}" / "renders"
        img = _png(v / "Camera_Face.png")[..., :3].astype(int)
        inst = _png(v / "Camera_Face_instances.png") > 0
        grown = inst.copy()                           # one pixel of slack for antialiasing
        grown[1:] |= inst[:-1]; grown[:-1] |= inst[1:]; grown[:, 1:] |= inst[:, :-1]; grown[:, :-1] |= inst[:, 1:]
        changed = np.abs(img - clean).max(axis=2) > 8
        inside += int((changed & grown).sum()); outside += int((changed & ~grown).sum())
        changed_total += int(changed.sum())
    assert changed_total > 20, "the lesions should show in the renders"
    print("changed pixels inside the masks", inside, "outside", outside)
    assert inside >= 0.9 * changed_total, (inside, outside)


def test_a_second_run_resumes_and_writes_the_same_bytes(dataset):
    d, _ = dataset
    before = (d / "out" / "annotations.json").read_bytes()
    r = _batch("--manifest", str(d / "manifest.json"), "--out-dir", str(d / "out"), "--workers", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "5 already finished, 0 to run" in r.stdout
    assert (d / "out" / "annotations.json").read_bytes() == before


def test_bad_manifest_names_the_key(tmp_path):
    (tmp_path / "m.json").write_text(json.dumps({"scene": "nope.blend", "variants": 2}))
    r = _batch("--manifest", str(tmp_path / "m.json"), "--out-dir", str(tmp_path / "o"))
    assert r.returncode == 1 and "nope.blend" in r.stderr and "does not exist" in r.stderr
    (tmp_path / "m.json").write_text(json.dumps({"scene": "m.json", "variantz": 2}))
    r = _batch("--manifest", str(tmp_path / "m.json"), "--out-dir", str(tmp_path / "o"))
    assert r.returncode == 1 and "variantz" in r.stderr
    assert not (tmp_path / "o").exists()


def test_the_shipped_example_manifest_is_valid(tmp_path):
    sys.path.insert(0, os.path.join(ROOT, "pigment_addon"))
    import dataset_batch

    m = json.loads(open(os.path.join(ROOT, "sample_scenes", "dataset_manifest.json")).read())
    (tmp_path / "character.blend").write_bytes(b"")       # the demo builds the real one
    m["scene"] = "character.blend"
    (tmp_path / "m.json").write_text(json.dumps(m))
    got = dataset_batch.load_manifest(str(tmp_path / "m.json"))
    assert got["variants"] == 8 and [c["name"] for c in got["cameras"]] == ["Camera_Face", "Camera_Hand"]
    tasks = dataset_batch.plan_tasks(got, str(tmp_path / "out"))
    assert [t["variant"] for t in tasks][:2] == ["clean", "0000"] and len(tasks) == 9
    assert len({t["key"] for t in tasks}) == 9


@pytest.fixture(scope="module")
def growth(dataset):
    """One lentigo variant baked in 3 growth stages on the same scene, one camera."""
    d, _ = dataset
    manifest = {"scene": "character.blend", "objects": ["Character"], "variants": 1, "seed": 3,
                "presets": ["lentigo"], "count": 12, "diameter_mm": [8, 25], "stages": 3,
                "retries": 0, "cameras": [{"name": "Camera_Face", "resolution": 96, "samples": 2}]}
    (d / "growth.json").write_text(json.dumps(manifest))
    r = _batch("--manifest", str(d / "growth.json"), "--out-dir", str(d / "growth"), "--workers", "1")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return d / "growth"


def test_growth_stages_give_masks_records_and_coco_images_per_stage(growth):
    from pycocotools.coco import COCO

    sys.path.insert(0, ROOT)
    from core.io import read_exr

    coco = COCO(str(growth / "annotations.json"))
    lesions = json.loads((growth / "lesions.json").read_text())
    tex = sorted((im for im in coco.dataset["images"] if im["kind"] == "texture"),
                 key=lambda im: im["stage"])
    ren = sorted((im for im in coco.dataset["images"] if im["kind"] == "render"),
                 key=lambda im: im["stage"])
    assert [im["stage"] for im in tex] == [im["stage"] for im in ren] == [1, 2, 3]
    assert all(im["stages"] == 3 for im in tex + ren)
    by_stage = {}
    for im in tex:
        k = im["stage"]
        assert im["file_name"] == f"variants/0000/textures/Character_pigment_growth_color.{k:04d}.png"
        assert im["instances"] == f"variants/0000/masks/Character_stage{k:04d}_instances.png"
        lid = np.rint(read_exr(growth / im["density"])["lesion_id"]).astype(np.int64)
        inst = _png(growth / im["instances"]).astype(np.int64)
        assert ((inst == lid) | (inst == 0)).all() and inst.any()   # the visible part of lesion_id
        lid = inst
        assert ((_png(growth / im["class_masks"]["lentigo"]) == 255) == (lid > 0)).all()
        recs = {r["lesion_id"]: r for r in lesions if r["stage"] == k}
        assert set(recs) == set(np.unique(lid[lid > 0]).tolist())
        assert len(coco.getAnnIds(imgIds=[im["id"]])) == len(recs)
        assert all(r["stages"] == 3 and r["uid"].endswith(f":stage{k}") for r in recs.values())
        by_stage[k] = (recs, lid)
    # ids are stable: a lesion of stage 1 lies where the lesion with its id lies at stage 3,
    # and the lesions grow (measured diameter, as the targets scale by k/N)
    r1, _ = by_stage[1]
    r3, lid3 = by_stage[3]
    # (visible ids: lesions darken as they age, so a young stage shows fewer; none vanishes)
    visible = [len(by_stage[k][0]) for k in (1, 2, 3)]
    print("visible lesions by stage", visible)
    assert 0 < visible[0] <= visible[1] <= visible[2]
    assert set(r1) <= set(by_stage[2][0]) <= set(r3)
    common = sorted(set(r1) & set(r3))
    for i in common:
        row0, col0, row1, col1 = r1[i]["texel_bbox"]
        assert (lid3[row0:row1, col0:col1] == i).sum() >= 0.8 * r1[i]["texels"]
        assert r3[i]["target_diameter_mm"][0] == pytest.approx(3 * r1[i]["target_diameter_mm"][0],
                                                               rel=0.02)
    d1 = np.median([r1[i]["diameter_mm"] for i in common])
    d2 = np.median([by_stage[2][0][i]["diameter_mm"] for i in common if i in by_stage[2][0]])
    d3 = np.median([r3[i]["diameter_mm"] for i in common])
    print("median measured diameter by stage", d1, d2, d3)
    assert d1 < d2 < d3
    # every stage is rendered at its own size: the rendered masks grow, and the render
    # darkens inside the last stage's mask as the lesions grow
    inst = [_png(growth / im["instances"]) > 0 for im in ren]
    grey = [_png(growth / im["file_name"])[..., :3].astype(float).mean(axis=2) for im in ren]
    assert inst[0].sum() < inst[1].sum() < inst[2].sum()
    inside = [float(g[inst[2]].mean()) for g in grey]
    print("render grey inside the stage-3 mask by stage", inside)
    assert inside[0] > inside[2] + 1.0


def test_a_bad_stages_value_is_refused_by_name(tmp_path):
    (tmp_path / "m.json").write_text(json.dumps({"scene": "m.json", "stages": 1}))
    r = _batch("--manifest", str(tmp_path / "m.json"), "--out-dir", str(tmp_path / "o"))
    assert r.returncode == 1 and "stages = 1" in r.stderr and "2 to 200" in r.stderr


def test_the_growth_example_manifest_is_valid(tmp_path):
    sys.path.insert(0, os.path.join(ROOT, "pigment_addon"))
    import dataset_batch

    m = json.loads(open(os.path.join(ROOT, "sample_scenes", "dataset_manifest_growth.json")).read())
    (tmp_path / "character.blend").write_bytes(b"")
    m["scene"] = "character.blend"
    (tmp_path / "m.json").write_text(json.dumps(m))
    got = dataset_batch.load_manifest(str(tmp_path / "m.json"))
    tasks = dataset_batch.plan_tasks(got, str(tmp_path / "out"))
    assert got["stages"] == 6 and [t.get("stages") for t in tasks] == [None, 6, 6]
