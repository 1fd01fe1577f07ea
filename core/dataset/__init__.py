"""Ground truth for synthetic-data users: per-lesion records, masks and COCO annotations.

Pure functions over the maps a texture run writes (``lesion_id``, colour before and after,
the mesh in mm): ``records`` (one JSON-ready record per lesion: size, area, 3-D centre, body
region, UV box, mean ΔL*a*b*, the five shape indices of thesis §4.5), ``masks`` (instance
and per-class masks, ISIC-style 8-bit and 16-bit PNG arrays) and ``coco`` (COCO instance
annotations with uncompressed RLE). Files are written by the callers (``core.io``).
"""
from .coco import CATEGORIES, coco_annotations, coco_dataset, mask_to_rle, rle_to_mask
from .masks import class_masks, instance_mask_u16, mask_file_name, visible_lesion_id
from .records import LesionRecord, lesion_records, merge_parts, udim_offset

__all__ = ["CATEGORIES", "coco_annotations", "coco_dataset", "mask_to_rle", "rle_to_mask",
           "class_masks", "instance_mask_u16", "mask_file_name", "visible_lesion_id", "LesionRecord",
           "lesion_records", "merge_parts", "udim_offset"]
