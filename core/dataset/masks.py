"""Instance and per-class lesion masks from a ``lesion_id`` map.

ISIC-style binary masks are 8-bit, 0 outside and 255 inside (the ISIC challenge's
segmentation ground truth); instance masks keep each lesion's id (16-bit PNG, 0 = skin).
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["instance_mask_u16", "class_masks", "mask_file_name"]


def instance_mask_u16(lesion_id: np.ndarray) -> np.ndarray:
    """``lesion_id`` (H, W) int as uint16, 0 = no lesion.

    Raises
    ------
    ValueError
        If an id is negative or above 65535 (a 16-bit PNG cannot hold it).
    """
    ids = np.asarray(lesion_id)
    if ids.ndim != 2 or not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"lesion_id must be a 2-D integer array, got {ids.dtype} {ids.shape}")
    if ids.size and (ids.min() < 0 or ids.max() > 65535):
        raise ValueError(f"lesion ids must lie in 0..65535 for a 16-bit mask, got "
                         f"{int(ids.min())}..{int(ids.max())}")
    return ids.astype(np.uint16)


def class_masks(lesion_id: np.ndarray, class_of: Mapping[int, str],
                classes: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """One ISIC-style uint8 mask (0 / 255) per lesion class.

    Parameters
    ----------
    lesion_id : (H, W) int, 0 = no lesion.
    class_of : lesion id → class name (``"lentigo"``, ``"melanoma"``, ``"igh"``, …).
    classes : names to return even when empty (default: the classes in ``class_of``).

    Every id present in ``lesion_id`` must have a class; the masks of different classes never
    overlap because each texel carries one id.
    """
    ids = np.asarray(lesion_id)
    present = np.unique(ids[ids > 0])
    missing = [int(i) for i in present if int(i) not in class_of]
    if missing:
        raise ValueError(f"lesion ids {missing[:5]} have no class in class_of")
    names = tuple(classes) if classes is not None else tuple(sorted(set(class_of.values())))
    lut_size = int(max([0, *class_of.keys(), *(present.tolist() or [0])])) + 1
    out = {}
    for name in names:
        lut = np.zeros(lut_size, np.uint8)
        for i, c in class_of.items():
            if c == name and 0 < i < lut_size:
                lut[i] = 255
        out[name] = lut[np.clip(ids, 0, lut_size - 1)]
    return out


def mask_file_name(stem: str, what: str, tile: int | None = None, stage: int | None = None,
                   ext: str = ".png") -> str:
    """File name of one mask: ``<stem>[_stage<NNNN>]_<what>[.<tile>]<ext>``.

    ``what`` is ``instances`` or a class name; ``stage`` (1-based) names a growth stage,
    ``tile`` a UDIM tile (last before the extension, as UDIM tile sets are named, so a tile
    set of masks loads as one tiled image).
    """
    if not stem or "/" in stem or "\\" in stem:
        raise ValueError(f"mask file stem {stem!r} must be a non-empty file name")
    name = stem + (f"_stage{int(stage):04d}" if stage is not None else "") + f"_{what}"
    return name + (f".{int(tile)}" if tile is not None else "") + ext
