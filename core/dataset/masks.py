"""Instance and per-class lesion masks from a ``lesion_id`` map.

ISIC-style binary masks are 8-bit, 0 outside and 255 inside (the ISIC challenge's
segmentation ground truth); instance masks keep each lesion's id (16-bit PNG, 0 = skin).

A run's ``lesion_id`` channel marks every texel the simulation changed, down to
|M − M_d| of 0.1 % of M_d (its faint melanosome fringe, and young lesions of a growth bake
that are not yet visible). Ground truth for a segmentation model is the lesion a viewer
sees: :func:`visible_lesion_id` keeps the ids where the colour changed by at least
:data:`core.validation.metrics.VISIBLE_DELTA_E` (CIEDE2000), the same "visible" the
validation segments real-size lesions with (thesis §4.5.1: the lesion is what lies above a
threshold; docs/validation.md).
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["instance_mask_u16", "class_masks", "mask_file_name", "visible_lesion_id"]


def visible_lesion_id(lesion_id: np.ndarray, base_rgb: np.ndarray, rgb: np.ndarray,
                      encoding: str = "srgb", delta_E: float | None = None) -> np.ndarray:
    """``lesion_id`` where the lesion visibly changed the colour, 0 elsewhere.

    Parameters
    ----------
    lesion_id : (H, W) int, 0 = skin.
    base_rgb, rgb : (H, W, ≥3) float in [0, 1] or uint8 8-bit codes
        (:func:`core.io.codes.codes_to_float`), the texture before and after (``encoding``:
        "srgb" or "linear").
    delta_E : CIEDE2000 difference that counts as visible (default
        :data:`core.validation.metrics.VISIBLE_DELTA_E`, 1.5).

    Returns a new (H, W) int64 array; only the lesion texels are converted to CIELAB.
    """
    import colour

    from ..io.codes import codes_to_float
    from ..render.colour_models.cielab import rgb_to_lab
    from ..validation.metrics import VISIBLE_DELTA_E

    ids = np.asarray(lesion_id)
    base, after = np.asarray(base_rgb)[..., :3], np.asarray(rgb)[..., :3]
    if ids.ndim != 2 or base.shape[:2] != ids.shape or after.shape[:2] != ids.shape:
        raise ValueError(f"lesion_id {ids.shape}, base_rgb {base.shape} and rgb {after.shape} "
                         "must cover the same (H, W)")
    out = np.zeros(ids.shape, np.int64)
    rows, cols = np.nonzero(ids > 0)
    if rows.size:
        lab0 = rgb_to_lab(codes_to_float(base[rows, cols], np.float64), encoding)
        lab1 = rgb_to_lab(codes_to_float(after[rows, cols], np.float64), encoding)
        dE = colour.delta_E(lab0, lab1, method="CIE 2000")
        vis = dE >= (VISIBLE_DELTA_E if delta_E is None else float(delta_E))
        out[rows[vis], cols[vis]] = ids[rows[vis], cols[vis]]
    return out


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
