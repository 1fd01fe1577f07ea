"""Per-lesion records: size in mm on a known plane, centre, UV box, colour change, indices."""
from __future__ import annotations

import numpy as np

import pytest

from core.dataset import lesion_records, merge_parts
from tests.core.surface.meshes import grid_plane


def test_records_measure_a_known_disk_on_a_flat_plane():
    mesh = grid_plane(two_islands=False)          # 100 mm square on UVs 0.05–0.95
    H = W = 256
    mm_per_texel = 100.0 / (0.9 * W)
    yy, xx = np.mgrid[0:H, 0:W]
    disk = (yy - 100.5) ** 2 + (xx - 60.5) ** 2 <= 20 ** 2
    ids = disk.astype(np.int32)
    base = np.full((H, W, 3), 0.7, np.float32)
    after = base.copy(); after[disk] = (0.55, 0.45, 0.35)
    (rec,) = lesion_records(mesh, ids, base, after, "srgb",
                            meta={1: {"kind": "lentigo", "seed": 4, "age_steps": 300}})
    d = rec.to_dict()
    assert d["id"] == 1 and d["kind"] == "lentigo" and d["seed"] == 4 and d["age_steps"] == 300
    assert abs(d["area_mm2"] - disk.sum() * mm_per_texel ** 2) / d["area_mm2"] < 0.02
    assert abs(d["diameter_mm"] - 2 * 20.1 * mm_per_texel) / d["diameter_mm"] < 0.03
    assert d["delta_lab"][0] < -10                # darker, and browner (b* up)
    assert d["delta_lab"][2] > 0
    u0, v0, u1, v1 = d["uv_bbox"]
    assert abs((u0 + u1) / 2 - 61 / W) < 0.01 and abs((v0 + v1) / 2 - (1 - 101 / H)) < 0.01
    assert 1.0 <= d["shape"]["roundness_index"] < 1.2 and d["shape"]["convex_hull_index"] < 1.05
    assert d["texels"] == int(disk.sum())


def test_no_lesion_no_record():
    mesh = grid_plane()
    z = np.zeros((32, 32), np.int32)
    assert lesion_records(mesh, z, np.zeros((32, 32, 3)), np.zeros((32, 32, 3))) == []


def _two_disks():
    """Disk 1 left of x = 0 (texels u < 0.5), disk 2 straddling the line x = 0."""
    H = W = 256
    yy, xx = np.mgrid[0:H, 0:W]
    ids = np.zeros((H, W), np.int32)
    ids[(yy - 100.5) ** 2 + (xx - 60.5) ** 2 <= 15 ** 2] = 1
    ids[(yy - 180.5) ** 2 + (xx - 128.5) ** 2 <= 20 ** 2] = 2
    base = np.full((H, W, 3), 0.7, np.float32)
    after = base.copy(); after[ids > 0] = (0.55, 0.45, 0.35)
    return ids, base, after


def test_records_name_their_tile_and_the_material_under_most_texels():
    mesh = grid_plane(two_islands=False)
    ids, base, after = _two_disks()
    left = mesh.tri_uvs[:, :, 0].mean(axis=1) < 0.5          # triangles left of u = 0.5
    mats = np.where(left, "Std_Skin_Arm", "Std_Skin_Body")
    recs = [r.to_dict() for r in lesion_records(mesh, ids, base, after, udim_tile=1013,
                                                tri_material=mats)]
    assert [r["udim_tile"] for r in recs] == [1013, 1013]
    for r in recs:                       # tile 1013 is u + 2, v + 1; the box within it kept
        u0, v0, u1, v1 = r["uv_bbox"]
        assert r["uv_bbox_udim"] == pytest.approx([u0 + 2, v0 + 1, u1 + 2, v1 + 1], abs=1e-6)
    assert recs[0]["material"] == "Std_Skin_Arm" and recs[0]["materials"] == ["Std_Skin_Arm"]
    assert set(recs[1]["materials"]) == {"Std_Skin_Arm", "Std_Skin_Body"}
    # disk 2's centre column 128.5 of 256 lies on u = 0.5 + 0.5/256: a little more on the right
    cols = np.nonzero(ids == 2)[1]
    right = int(((cols + 0.5) / 256 > 0.5).sum())
    assert recs[1]["material"] == ("Std_Skin_Body" if right > cols.size - right else "Std_Skin_Arm")
    with pytest.raises(ValueError, match="triangles"):
        lesion_records(mesh, ids, base, after, tri_material=mats[:-1])
    with pytest.raises(ValueError, match="1001 to 1999"):
        lesion_records(mesh, ids, base, after, udim_tile=1000)


def test_merge_parts_joins_a_lesion_across_textures_and_keeps_single_ones():
    a = {"instance_id": 5, "lesion_id": 5, "texels": 300, "area_mm2": 30.0, "diameter_mm": 6.18,
         "centre_mm": [0.0, 0.0, 0.0], "delta_lab": [-10.0, 2.0, 6.0], "material": "Head",
         "udim_tile": 1001, "uv_bbox": [0.9, 0.1, 1.0, 0.2], "shape": {"x": 1}, "kind": "lentigo"}
    b = dict(a, texels=100, area_mm2=10.0, centre_mm=[4.0, 0.0, 0.0], delta_lab=[-6.0, 2.0, 2.0],
             material="Body", udim_tile=1002, uv_bbox=[0.0, 0.1, 0.05, 0.2], shape=None)
    c = dict(a, instance_id=7, lesion_id=7)
    m = merge_parts([b, a, c])
    assert m[7] == c
    j = m[5]
    assert j["material"] == "Head" and j["udim_tile"] == 1001 and j["shape"] == {"x": 1}
    assert j["area_mm2"] == 40.0 and j["texels"] == 400
    assert j["diameter_mm"] == pytest.approx(2 * np.sqrt(40 / np.pi), abs=1e-4)
    assert j["centre_mm"] == [1.0, 0.0, 0.0]                 # area-weighted
    assert j["delta_lab"] == [-9.0, 2.0, 5.0]                # texel-weighted
    assert [p["udim_tile"] for p in j["parts"]] == [1001, 1002]


def test_an_id_only_in_the_padding_gets_no_record_when_asked():
    mesh = grid_plane(two_islands=False)          # UVs 0.05–0.95: texels 0–11 are padding
    ids = np.zeros((256, 256), np.int32)
    ids[100:110, 100:110] = 1                     # on the plane
    ids[2:6, 2:6] = 2                             # outside every triangle
    base = np.full((256, 256, 3), 0.7, np.float32)
    after = base.copy(); after[ids > 0] = 0.5
    assert [r.id for r in lesion_records(mesh, ids, base, after)] == [1, 2]
    assert [r.id for r in lesion_records(mesh, ids, base, after, skip_off_surface=True)] == [1]
