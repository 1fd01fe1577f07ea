"""Find the base colour of a skin material, read its pixels, wire and restore nodes.

Wiring is non-destructive: the original image node stays; a Mix node
("Pigment Mix", factor = blend strength) is inserted on the link that carried
the base colour, with the original colour on A and the lesion texture on B. A
density image node (Non-Color, unlinked) holds the melanosome-density EXR. What
was changed is stored as JSON in the material's ``"pigment"`` custom property,
which ``restore()`` uses to put every link back and survives save/reopen.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from ..core.io.codes import float_buffer_to_codes
from ..core.io.images import texture_rows_parked
from ..core.surface.pipeline import import_dependencies
from .memory import return_freed_memory
from .mesh_io import PigmentInputError

__all__ = ["BaseColour", "find_base_colour", "read_pixels", "read_tile_pixels", "tile_file",
           "wire", "restore", "is_wired",
           "SkinTarget", "skin_targets", "NOT_SKIN",
           "output_format", "NODE_MIX", "NODE_COLOUR", "NODE_DENSITY", "NODE_UV",
           "NODE_CHROMOPHORES", "add_chromophores"]

from .node_trace import (NODE_CHROMOPHORES, NODE_COLOUR, NODE_DENSITY, NODE_MIX, NODE_UV,
                         OUR_NODES, Found, Tracer)
from .node_trace import find_principled as _principled
from .node_trace import input_link as _input_link
from .node_trace import socket as _sock
from .node_trace import tree_at as _tree_at

KEY = "pigment"


@dataclass
class BaseColour:
    """Where a material's base colour comes from.

    ``tree_path`` names the group nodes (outermost first) leading from the material's
    tree to the tree that holds the skin image (or, for a constant, the Principled BSDF):
    that is where the Pigment nodes go. ``link_to`` is the (node name, input identifier)
    in that tree that the skin image's colour fed.
    """
    material: object
    bsdf: object
    image_node: object | None          # ShaderNodeTexImage feeding Base Color, or None
    constant: tuple                    # Base Color's RGBA when no image feeds it
    link_to: tuple[str, str] | None    # (node name, input identifier) the image's colour fed
    uv_map: str | None                 # UV map named by a UV Map node on the image's Vector
    wired: bool                        # the material already carries Pigment nodes
    path: list = field(default_factory=list)
    tree_path: tuple = ()              # group node names, outermost first, to the wiring tree
    bsdf_path: tuple = ()              # the same for the tree holding the Principled BSDF

    @property
    def image(self):
        return None if self.image_node is None else self.image_node.image


def find_base_colour(obj, mat=None) -> BaseColour:
    """Locate the image (or constant) feeding the Principled BSDF's Base Color.

    Finds the Principled BSDF (in the material's tree or inside a node group), then follows
    Base Color upstream through reroutes, simple colour nodes (Hue/Saturation,
    Brightness/Contrast, Gamma, RGB Curves, Invert), both colour inputs of Mix / MixRGB
    nodes (the skin side is chosen by ``Tracer.pick``) and node groups, and a previous
    run's Pigment Mix (its A input). Raises ``PigmentInputError`` with a message for the
    user. ``mat`` defaults to the object's active material.
    """
    mat = obj.active_material if mat is None else mat
    if mat is None:
        raise PigmentInputError(f"'{obj.name}' has no material: give it one with a "
                                "Principled BSDF")
    if mat.library is not None:
        raise PigmentInputError(f"material '{mat.name}' is linked from a library; make it local")
    tree = mat.node_tree
    if tree is None or (bpy_version() < (5, 0) and not mat.use_nodes):
        raise PigmentInputError(f"material '{mat.name}' does not use nodes")
    found = _principled(tree)
    if found is None:
        raise PigmentInputError(f"material '{mat.name}' has no Principled BSDF (neither in "
                                "its node tree nor inside a node group)")
    bsdf, bctx = found
    sock = bsdf.inputs["Base Color"]
    wired = is_wired(mat)
    res = Tracer(mat).upstream(sock, bctx, [])
    if isinstance(res, Found):
        node = res.node
        if node.name == NODE_COLOUR:
            raise PigmentInputError(f"material '{mat.name}': the Pigment nodes were edited "
                                    "by hand; run Remove Lesions first")
        uv_map = None
        vlk = _input_link(node.inputs["Vector"])
        if vlk is not None and vlk.from_node.bl_idname == "ShaderNodeUVMap":
            uv_map = vlk.from_node.uv_map or None
        return BaseColour(mat, bsdf, node, tuple(sock.default_value), res.link, uv_map, wired,
                          res.path, res.ctx, bctx)
    if res.node is not None:
        n = res.node
        where = f" (inside node group '{_tree_at(mat, bctx).name}')" if bctx else ""
        if n.bl_idname == "ShaderNodeMix" and n.data_type != 'RGBA':
            raise PigmentInputError(f"material '{mat.name}': Mix node '{n.name}' on the "
                                    "base colour does not mix colours")
        raise PigmentInputError(
            f"material '{mat.name}': Base Color{where} is driven by a '{n.name}' "
            f"({n.bl_idname}) node; Pigment needs an image texture (directly or "
            "through Mix, simple colour nodes and node groups) or a constant colour")
    if res.path and res.path[-1] != NODE_MIX:
        raise PigmentInputError(f"material '{mat.name}': the colour nodes before Base "
                                    f"Color ({' -> '.join(reversed(res.path))}) lead to no "
                                    "image texture; connect the skin image or a constant")
    # a constant (after a previous run on a constant colour it lives on the Pigment Mix's A)
    const = res.constant if res.constant is not None else tuple(sock.default_value)
    return BaseColour(mat, bsdf, None, const, None, None, wired, res.path, bctx, bctx)


def bpy_version():
    import bpy

    return bpy.app.version[:2]


def image_file(image) -> str | None:
    """Absolute path of an image's file ('' for generated/packed-only images)."""
    import bpy

    if image.source not in ('FILE', 'SEQUENCE') or not image.filepath:
        return None
    return os.path.normpath(bpy.path.abspath(image.filepath, library=image.library))


def read_pixels(image):
    """Pixels of a base-colour image as (H, W, 3 or 4) with row 0 = top.

    Returns ``(rgb, alpha, encoding, fmt)``. For a byte image (8 bits a channel, Blender
    hands out code/255) ``rgb`` holds the uint8 codes (``core.io.codes``: a quarter of the
    float32 memory; the float buffer that ``foreach_get`` needs becomes them in place),
    else float32; either may be a flipped view of the RGBA buffer (the fourth channel is
    alpha). ``alpha`` says whether that alpha matters (not all 1). encoding is "linear" for float images (Blender hands out
    scene-linear values) and data/linear colour spaces, else "srgb" (byte images hand out
    their stored encoding); fmt is the output format matching the source ("PNG8", "PNG16",
    "EXR").
    """
    if image.source == 'TILED':
        raise PigmentInputError(f"image '{image.name}' uses UDIM tiles; Pigment supports "
                                "single-tile textures only for now")
    if image.source not in ('FILE', 'GENERATED'):
        raise PigmentInputError(f"image '{image.name}' is a {image.source.lower()}; "
                                "Pigment needs a still image")
    if image.packed_file is None and image.source == 'FILE':
        p = image_file(image)
        if not p or not os.path.isfile(p):
            raise PigmentInputError(f"the base-colour image file of '{image.name}' is "
                                    f"missing: {p or image.filepath!r}")
    w, h = image.size
    n = len(image.pixels)
    if w == 0 or h == 0 or n == 0:
        raise PigmentInputError(f"image '{image.name}' could not be loaded (no pixels)")
    c = n // (w * h)
    # (``len(pixels)`` made Blender decode the file; the first click's imports ran meanwhile,
    # engine.import_core_ahead: they finish before the float buffer is made, not beside it)
    import_dependencies()
    with texture_rows_parked():       # the PNG memo waits on disk while the floats exist
        return_freed_memory()
        buf = np.empty(n, np.float32)
        image.pixels.foreach_get(buf)
        alpha = False
        if c in (2, 4) and image.alpha_mode != 'NONE':
            alpha = float(buf[c - 1::c].min()) < 1.0
        codes = None if image.is_float else float_buffer_to_codes(buf, (h, w, c))
    # codes: the 256 MB float buffer of a 4K image shrank to its 64 MB of codes in place
    # (None: a value that is no code, never seen; the floats are kept)
    px = (buf.reshape(h, w, c) if codes is None else codes)[::-1]   # a view: top row first
    if c == 4 or c == 3:
        rgb = px if (c == 4 and alpha) else px[..., :3]   # views: the unused alpha is not copied
    else:
        rgb = np.repeat(px[..., :1], 3, axis=-1)
        if alpha:
            rgb = np.concatenate([rgb, px[..., 1:2]], axis=-1)
    cs = image.colorspace_settings
    linear_space = cs.is_data or cs.name in ("Non-Color", "Linear Rec.709", "Linear", "Raw",
                                             "Linear CIE-XYZ E", "Linear Rec.2020")
    encoding = "linear" if (image.is_float or linear_space) else "srgb"
    return rgb, alpha, encoding, output_format(image)


def tile_file(image, tile: int) -> str | None:
    """Absolute path of UDIM ``tile``'s file of a tiled image (its ``<UDIM>`` token filled),
    or None when the image has no such file on disk (packed, generated, missing)."""
    import bpy

    if image.source != 'TILED' or not image.filepath or image.packed_file is not None:
        return None
    raw = bpy.path.abspath(image.filepath, library=image.library)
    if "<UDIM>" in raw:
        path = raw.replace("<UDIM>", str(int(tile)))
    else:   # a path naming one tile: swap its number
        import re
        path = re.sub(r"(?<=[._])1\d{3}(?=\.[^.]+$)", str(int(tile)), raw)
    path = os.path.normpath(path)
    return path if os.path.isfile(path) else None


def read_tile_pixels(image, tile: int):
    """Pixels of UDIM ``tile`` of a tiled base-colour image, as :func:`read_pixels` returns
    them (Blender's ``pixels`` give tile 1001 only, so the tile's file is loaded from disk into
    a temporary image that is removed again)."""
    import bpy

    if not any(t.number == tile for t in image.tiles):
        raise PigmentInputError(f"tiled image '{image.name}' has no tile {tile}, but faces of "
                                f"its material lie in tile {tile}; add the tile or move the UVs")
    path = tile_file(image, tile)
    if path is None:
        raise PigmentInputError(f"tile {tile} of tiled image '{image.name}' is not a file on "
                                f"disk ({image.filepath!r}); save or unpack the tiles first")
    tmp = bpy.data.images.load(path, check_existing=False)
    try:
        try:
            tmp.colorspace_settings.name = image.colorspace_settings.name
        except TypeError:
            pass
        tmp.alpha_mode = image.alpha_mode
        rgb, alpha, encoding, fmt = read_pixels(tmp)
        rgb = np.array(rgb)          # own the pixels before the image goes
    finally:
        bpy.data.images.remove(tmp)
    return rgb, alpha, encoding, fmt


def output_format(image) -> str:
    """"PNG16" for 16-bit PNG/TIFF sources, "EXR" for other float images, else "PNG8"."""
    if image.is_float:
        return "PNG16" if image.file_format in ('PNG', 'TIFF') else "EXR"
    return "PNG8"


# --------------------------------------------------------------------------- wiring

def is_wired(mat) -> bool:
    return mat is not None and (KEY in mat.keys() or (
        mat.node_tree is not None and any(n.name in OUR_NODES for n in mat.node_tree.nodes)))


def _new(tree, kind, name, label, location):
    n = tree.nodes.new(kind)
    n.name = name
    n.label = label
    n.location = location
    n.select = False
    return n


def _make_local(mat, path) -> list:
    """Give the material its own copy of every node group on ``path`` that something else
    uses too (another material, another group node, a library), so that wiring inside it
    changes nothing else. Returns ``[[group node path], original name, copy name]`` per copy."""
    import bpy

    copies = []
    for i in range(len(path)):
        gnode = _tree_at(mat, path[:i]).nodes[path[i]]
        grp = gnode.node_tree
        if grp.users - int(grp.use_fake_user) <= 1 and grp.library is None:
            continue
        cp = grp.copy()
        cp.name = f"{grp.name} (Pigment)"
        if cp.library is None and cp.use_fake_user:
            cp.use_fake_user = False
        gnode.node_tree = cp
        copies.append([list(path[:i + 1]), grp.name, cp.name])
    return copies


def wire(base: BaseColour, colour_image, density_image, factor: float = 1.0,
         uv_map: str | None = None, sequence_frames: int = 0, frame_start: int = 1,
         extra: dict | None = None) -> list[str]:
    """Insert the Pigment nodes just after the skin image (before overlays); ``restore()``
    undoes it exactly.

    The nodes go into the tree that holds the skin image (``base.tree_path``): the material's
    own, or a node group's. A group that others share is first copied for this material
    (reported in the returned notes). ``sequence_frames`` > 0 wires the images as sequences
    (growth bake) whose frame 1 shows at ``frame_start``. ``uv_map`` names the UV map the
    lesion texture uses when it differs from the original's (a fresh atlas). Returns notes
    for the user (group copies made).
    """
    mat = base.material
    record = {"version": 2, "links": [], "images": [], "uv_layer": None,
              "tree": list(base.tree_path), "groups": []}
    notes = []
    if base.tree_path:
        record["groups"] = _make_local(mat, base.tree_path)
        for _, orig, cp in record["groups"]:
            notes.append(f"material '{mat.name}': node group '{orig}' is shared, so Pigment "
                         f"wired a local copy '{cp}' (Remove Lesions puts the original back)")
    tree = _tree_at(mat, base.tree_path)
    nodes, links = tree.nodes, tree.links
    active = mat.node_tree.nodes.active
    record["active"] = active.name if active is not None else None
    if extra:
        record.update(extra)
    src = None if base.image_node is None else nodes[base.image_node.name]
    bsdf = nodes.get(base.bsdf.name) if base.bsdf_path == base.tree_path else None
    if src is not None:
        x, y = src.location.x, src.location.y
    elif bsdf is not None:
        x, y = bsdf.location.x - 500, bsdf.location.y
    else:
        x, y = 0.0, 0.0

    mix = _new(tree, "ShaderNodeMix", NODE_MIX, "Pigment: lesions mix", (x + 320, y + 40))
    mix.data_type = 'RGBA'
    mix.blend_type = 'MIX'
    _sock(mix.inputs, "Factor_Float").default_value = factor
    tex = _new(tree, "ShaderNodeTexImage", NODE_COLOUR, "Pigment: lesion colour", (x, y + 320))
    tex.image = colour_image
    dens = _new(tree, "ShaderNodeTexImage", NODE_DENSITY, "Pigment: melanosome density (M)",
                (x, y + 620))
    dens.image = density_image
    for n in (tex, dens):
        if src is not None:
            n.interpolation = src.interpolation
            n.extension = src.extension
        if sequence_frames:
            n.image_user.frame_duration = sequence_frames
            n.image_user.frame_start = frame_start
            n.image_user.frame_offset = 0
            n.image_user.use_auto_refresh = True
    record["images"] = [colour_image.name, density_image.name]

    # UV: the new textures follow the original's UVs, or the fresh atlas.
    if uv_map:
        uvn = _new(tree, "ShaderNodeUVMap", NODE_UV, "Pigment: atlas UV", (x - 250, y + 450))
        uvn.uv_map = uv_map
        links.new(uvn.outputs["UV"], tex.inputs["Vector"])
        links.new(uvn.outputs["UV"], dens.inputs["Vector"])
    elif src is not None:
        vlk = _input_link(src.inputs["Vector"])
        if vlk is not None:
            links.new(vlk.from_socket, tex.inputs["Vector"])
            links.new(vlk.from_socket, dens.inputs["Vector"])

    if src is not None:
        to_node = nodes[base.link_to[0]]
        to_sock = _sock(to_node.inputs, base.link_to[1])
        lk = _input_link(to_sock)
        record["links"].append([lk.from_node.name, lk.from_socket.identifier,
                                to_node.name, to_sock.identifier])
        links.new(lk.from_socket, _sock(mix.inputs, "A_Color"))
    else:
        a = _sock(mix.inputs, "A_Color")
        a.default_value = base.constant
        to_sock = bsdf.inputs["Base Color"]
        lk = _input_link(to_sock)          # muted nodes may pass a constant through a link
        record["links"].append([None if lk is None else lk.from_node.name,
                                None if lk is None else lk.from_socket.identifier,
                                bsdf.name, to_sock.identifier])
    links.new(tex.outputs["Color"], _sock(mix.inputs, "B_Color"))
    links.new(_sock(mix.outputs, "Result_Color"), to_sock)
    if active is not None and active.name in mat.node_tree.nodes:
        mat.node_tree.nodes.active = mat.node_tree.nodes[active.name]
    mat[KEY] = json.dumps(record)
    return notes


def add_chromophores(base: BaseColour, image) -> None:
    """Place the chromophore image (R = melanin, G = hemoglobin volume fractions, Non-Color;
    docs/colour.md) beside the density node that :func:`wire` made, unlinked but for its
    UVs (the density's), ready to drive the user's own shader. Its image joins the run's
    record, so Remove Lesions (:func:`restore`, :func:`drop_run_data`) removes both."""
    mat = base.material
    tree = _tree_at(mat, base.tree_path)
    dens = tree.nodes[NODE_DENSITY]
    node = _new(tree, "ShaderNodeTexImage", NODE_CHROMOPHORES,
                "Pigment: melanin (R), hemoglobin (G)", (dens.location.x, dens.location.y + 300))
    node.image = image
    node.interpolation, node.extension = dens.interpolation, dens.extension
    iu, du = node.image_user, dens.image_user
    iu.frame_duration, iu.frame_start, iu.frame_offset = du.frame_duration, du.frame_start, du.frame_offset
    iu.use_auto_refresh = du.use_auto_refresh
    vlk = _input_link(dens.inputs["Vector"])
    if vlk is not None:
        tree.links.new(vlk.from_socket, node.inputs["Vector"])
    record = json.loads(mat[KEY])
    record["images"].append(image.name)
    mat[KEY] = json.dumps(record)


def restore(mat) -> dict | None:
    """Remove the Pigment nodes and put the original links (and node groups) back.

    Returns the stored record (image names, UV layer the run created) so the
    caller can drop those, or None when the material was not wired.
    """
    import bpy

    if mat is None or mat.node_tree is None:
        return None
    record = json.loads(mat[KEY]) if KEY in mat.keys() else {"links": [], "active": None}
    groups = record.get("groups") or []
    copies = []
    for gpath, orig, cp in reversed(groups):
        try:
            gnode = _tree_at(mat, gpath[:-1]).nodes[gpath[-1]]
        except (KeyError, AttributeError):
            continue
        original = bpy.data.node_groups.get(orig)
        if original is not None:
            gnode.node_tree = original
            copies.append(cp)
    trees = [mat.node_tree]
    if not groups:
        try:
            trees.insert(0, _tree_at(mat, record.get("tree") or ()))
        except (KeyError, AttributeError):
            pass
    tree = trees[0]
    for t in {id(t): t for t in trees}.values():
        for n in [n for n in t.nodes if n.name in OUR_NODES]:
            t.nodes.remove(n)
    if not groups:
        nodes, links = tree.nodes, tree.links
        for from_node, from_ident, to_node, to_ident in record.get("links", []):
            if from_node is None or from_node not in nodes or to_node not in nodes:
                continue
            links.new(_sock(nodes[from_node].outputs, from_ident),
                      _sock(nodes[to_node].inputs, to_ident))
    for cp in copies:
        g = bpy.data.node_groups.get(cp)
        if g is not None and g.users == 0:
            bpy.data.node_groups.remove(g)
    act = record.get("active")
    if act and act in mat.node_tree.nodes:
        mat.node_tree.nodes.active = mat.node_tree.nodes[act]
    if KEY in mat.keys():
        del mat[KEY]
    return record


def drop_run_data(record: dict, obj=None, keep_uv: str | None = None) -> None:
    """Delete the images (and the atlas UV map, unless it is ``keep_uv``: the next run paints
    on it) a previous run created."""
    import bpy

    for name in record.get("images", []):
        img = bpy.data.images.get(name)
        if img is not None and img.users - int(img.use_fake_user) <= 0:
            bpy.data.images.remove(img)
    uv = record.get("uv_layer")
    if uv and uv != keep_uv and obj is not None and obj.type == 'MESH':
        layer = obj.data.uv_layers.get(uv)
        if layer is not None:
            obj.data.uv_layers.remove(layer)


# --------------------------------------------------------------------------- skin targets

#: Material names that are not skin even when an image drives their Principled BSDF
#: (case-insensitive substrings; callers may pass their own).
NOT_SKIN = ("eye", "cornea", "iris", "pupil", "sclera", "tear", "lacrimal", "nail", "teeth",
            "tooth", "tongue", "mouth", "gum", "lash", "brow", "hair", "beard", "cloth",
            "occlusion", "shadow")


@dataclass
class SkinTarget:
    """One material slot of a mesh and whether Pigment would put lesions on it.

    ``base`` is where its skin colour comes from (None when it is not skin); ``tiles`` the
    UDIM tiles its visible faces' UVs fall in; ``why`` says why a slot is not skin.
    """
    slot: int
    material: object
    faces: int
    base: BaseColour | None
    tiles: tuple = ()
    why: str | None = None

    @property
    def is_skin(self) -> bool:
        return self.base is not None

    @property
    def image(self):
        return None if self.base is None else self.base.image


def _slot_tiles(obj, polys: np.ndarray, uv_name: str | None) -> tuple:
    """UDIM tiles (1001 + u + 10 v) of the faces ``polys``, from each face's mean UV."""
    me = obj.data
    layer = me.uv_layers.get(uv_name) if uv_name else None
    if layer is None:
        layer = next((u for u in me.uv_layers if u.active_render), None) or me.uv_layers.active
    if layer is None or polys.size == 0:
        return ()
    uv = np.empty(len(me.loops) * 2, np.float32)
    layer.uv.foreach_get("vector", uv)
    uv = uv.reshape(-1, 2)
    starts = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_start", starts)
    counts = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_total", counts)
    sums = np.add.reduceat(uv, starts, axis=0)[polys]
    c = sums / counts[polys, None]
    t = 1001 + np.floor(c[:, 0]).astype(np.int64) + 10 * np.floor(c[:, 1]).astype(np.int64)
    return tuple(sorted(set(t.tolist())))


def skin_targets(obj, not_skin=NOT_SKIN) -> list[SkinTarget]:
    """Every material slot of ``obj`` with visible faces, and whether it is skin.

    A slot is skin when its material's Base Color comes from an image found by
    :func:`find_base_colour` (through Mix nodes and node groups) and its name matches none of
    ``not_skin`` (eyes, nails, teeth, lashes …). Faces hidden in the mesh or by a Mask modifier
    do not count (``mesh_io.hidden_faces``). Changes nothing; for a pipeline that puts lesions
    on several materials of one mesh, each with its own image or UDIM tile set.
    """
    from .mesh_io import hidden_faces

    me = obj.data
    npoly = len(me.polygons)
    mi = np.empty(npoly, np.int32)
    me.polygons.foreach_get("material_index", mi)
    hidden, _ = hidden_faces(obj)
    out = []
    for i, slot in enumerate(obj.material_slots):
        polys = np.flatnonzero((mi == i) & ~hidden) if len(obj.material_slots) > 1 else \
            np.flatnonzero(~hidden)
        mat = slot.material
        if mat is None or polys.size == 0:
            continue
        name = mat.name.lower()
        hit = next((p for p in not_skin if p in name), None)
        if hit is not None:
            out.append(SkinTarget(i, mat, int(polys.size), None,
                                  _slot_tiles(obj, polys, None), f"named like '{hit}'"))
            continue
        try:
            base = find_base_colour(obj, mat)
        except PigmentInputError as exc:
            out.append(SkinTarget(i, mat, int(polys.size), None, _slot_tiles(obj, polys, None),
                                  str(exc)))
            continue
        if base.image_node is None:
            out.append(SkinTarget(i, mat, int(polys.size), None, _slot_tiles(obj, polys, None),
                                  "its Base Color is a constant, not a skin image"))
            continue
        out.append(SkinTarget(i, mat, int(polys.size), base,
                              _slot_tiles(obj, polys, base.uv_map)))
    return out
