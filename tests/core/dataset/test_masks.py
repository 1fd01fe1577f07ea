"""Instance and ISIC-style class masks agree with the lesion_id channel."""
from __future__ import annotations

import numpy as np
import pytest

from core.dataset import class_masks, instance_mask_u16


def test_class_masks_are_0_255_and_partition_the_lesions():
    ids = np.zeros((6, 6), np.int32)
    ids[1:3, 1:3] = 1; ids[4, 4] = 2; ids[0, 5] = 3
    masks = class_masks(ids, {1: "lentigo", 2: "igh", 3: "lentigo"}, classes=("lentigo", "igh", "melanoma"))
    assert set(masks) == {"lentigo", "igh", "melanoma"}
    assert masks["lentigo"].dtype == np.uint8 and set(np.unique(masks["lentigo"])) == {0, 255}
    assert ((masks["lentigo"] > 0) == np.isin(ids, [1, 3])).all()
    assert ((masks["igh"] > 0) == (ids == 2)).all()
    assert not masks["melanoma"].any()
    with pytest.raises(ValueError, match="no class"):
        class_masks(ids, {1: "lentigo"})


def test_instance_mask_keeps_ids_and_refuses_what_16_bits_cannot_hold():
    ids = np.array([[0, 1], [70000, 2]])
    with pytest.raises(ValueError, match="65535"):
        instance_mask_u16(ids)
    ok = instance_mask_u16(np.array([[0, 1], [65535, 2]]))
    assert ok.dtype == np.uint16 and ok[1, 0] == 65535


def test_mask_file_names_say_stage_and_tile():
    from core.dataset import mask_file_name

    assert mask_file_name("Character", "instances") == "Character_instances.png"
    assert mask_file_name("Body", "igh", tile=1002) == "Body_igh.1002.png"
    assert mask_file_name("Character", "lentigo", stage=3) == "Character_stage0003_lentigo.png"
    assert (mask_file_name("G8", "instances", tile=1001, stage=12)
            == "G8_stage0012_instances.1001.png")
    with pytest.raises(ValueError, match="stem"):
        mask_file_name("a/b", "instances")


def test_visible_lesion_id_keeps_the_ids_where_the_colour_changed_by_delta_e_1_5():
    import colour

    from core.dataset import visible_lesion_id

    base = np.broadcast_to(np.array([0.80, 0.62, 0.52]), (6, 40, 3)).copy()
    after = base.copy()
    after[:, :, :] *= np.linspace(1.0, 0.9, 40)[None, :, None]      # darker to the right
    ids = np.zeros((6, 40), int)
    ids[1:5, 2:38] = 7
    cs = colour.RGB_COLOURSPACES["sRGB"]
    lab = [colour.XYZ_to_Lab(colour.RGB_to_XYZ(x, cs, apply_cctf_decoding=True)) for x in (base, after)]
    dE = colour.delta_E(*lab, method="CIE 2000")
    vis = visible_lesion_id(ids, base, after)
    assert vis.dtype == np.int64 and set(np.unique(vis)) == {0, 7}
    np.testing.assert_array_equal(vis, np.where(dE >= 1.5, ids, 0))
    assert 0 < (vis == 7).sum() < (ids == 7).sum()                   # the faint left part goes
    # a higher level keeps fewer; ids outside lesion_id never appear
    assert (visible_lesion_id(ids, base, after, delta_E=3.0) == 7).sum() < (vis == 7).sum()
    assert not vis[ids == 0].any()
    with pytest.raises(ValueError, match="same"):
        visible_lesion_id(ids[:5], base, after)
    # a byte image's codes stand for float32(k) / 255 (core.io.codes)
    codes = np.rint(base * 255).astype(np.uint8)
    from core.io.codes import codes_to_float
    np.testing.assert_array_equal(visible_lesion_id(ids, codes, after),
                                  visible_lesion_id(ids, codes_to_float(codes), after))
