"""Output maps of the surface pipeline: what a texture target's result holds and where it goes.

A registry in colour-science's style: :data:`OUTPUT_MAPS` maps a map's name to an
:class:`OutputMap` (a function computing the full-size map from the coloured texels,
:class:`core.surface.composite.CompositedTexels`, and where the map is written);
:func:`compute_maps` dispatches on the names of ``LesionSettings.outputs``. The result's
``maps`` dict (:class:`core.surface.settings.TextureResult`) is padded
(:func:`core.surface.composite.pad_maps`) and written (:func:`write_maps`) by one loop each.

Adding a map is one entry: ``OUTPUT_MAPS["name"] = OutputMap(function, channels, text)``,
``function(texels: CompositedTexels) -> (H, W) or (H, W, C) array`` (a new array, exact
healthy values away from the lesions, so padding and the image edges stay clean). The
built-in maps but the chromophores are :class:`core.surface.tiles.TiledMap`: the healthy
value (or the base colour, by reference) plus the 64² tiles the lesions touched, so a click's
memory and work follow the changed area; they read, pad and write like the dense arrays they
stand for, bit for bit (``np.asarray(m)`` is the dense map).

The chromophore maps ``melanin`` and ``hemoglobin`` (issue 15; docs/colour.md) are the
volume fractions of the biophysical skin model that explain each texel's final colour,
healthy or lesion (:func:`chromophore_maps`). They are written once, into an EXR of their
own next to the data EXR, ``…_chromophores.exr`` (:func:`chromophore_path`), as R = melanin
and G = hemoglobin: Blender's image loader shows only the R, G, B, A and Y channels of an
EXR, so named channels in the data EXR would be invisible to a shader, and a copy in both
files would double the writing time. They are computed when
``LesionSettings.outputs`` names them and, by default, when the colour model is
"biophysical" (:func:`map_names`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..io.exr import write_exr
from ..io.images import write_texture
from .composite import CompositedTexels
from .tiles import TiledMap

__all__ = ["OutputMap", "OUTPUT_MAPS", "REQUIRED_MAPS", "CHROMOPHORE_MAPS", "chromophore_maps",
           "chromophore_path", "map_names", "compute_maps", "data_channels", "reencoded_rgb",
           "write_maps"]


@dataclass(frozen=True)
class OutputMap:
    """One output map.

    Attributes
    ----------
    compute : function(CompositedTexels) -> ndarray, the full-size map.
    channels : names of the data EXR's channels that store the map (cast to float32 a band
        of rows at a time by the writer);
        ``()`` for the maps written to files of their own: the colour texture, and the
        chromophore maps (the visible chromophore EXR, :func:`write_maps`).
    description : one line for the panel and ``--help``.
    """

    compute: Callable[[CompositedTexels], np.ndarray]
    channels: tuple[str, ...]
    description: str


def colour_map(t: CompositedTexels) -> TiledMap:
    """(H, W, C) float32: the base colour with the lesions, same encoding and alpha; the
    base held by reference with the changed tiles (:class:`core.surface.tiles.TiledMap`)."""
    out = TiledMap(t.base.shape, np.float32, background=t.base)     # the input untouched
    out.scatter(t.rows, t.cols, t.new_px, channels=slice(0, 3))
    return out


def density_map(t: CompositedTexels) -> TiledMap:
    """(H, W) float32 melanosome concentration M (thesis §4.3); exactly M_d where healthy."""
    out = TiledMap(t.shape, np.float32, fill=np.float32(t.M_d))
    out.scatter(t.rows, t.cols, t.mval)
    return out


def lesion_id_map(t: CompositedTexels) -> TiledMap:
    """(H, W) int32 lesion id, 0 = none; seeds that merged share one id."""
    out = TiledMap(t.shape, np.int32, fill=0)
    out.scatter(t.rows, t.cols, t.ids)
    return out


def footprint_map(t: CompositedTexels) -> TiledMap:
    """(H, W) bool: texels whose colour the lesions changed (padding added later)."""
    out = TiledMap(t.shape, bool, fill=False)
    out.scatter(t.rows, t.cols, np.any(t.new_px != t.base_px, axis=1))
    return out


def chromophore_maps(t: CompositedTexels) -> dict[str, np.ndarray]:
    """(H, W) float32 ``melanin`` and ``hemoglobin`` volume fractions of every texel.

    The biophysical model's inversion (:mod:`core.render.colour_models.biophysical`,
    Jimenez et al. 2010) of the texture as it comes out: the base colour per 8-bit colour
    (:func:`~core.render.colour_models.biophysical.invert_image`; exact for 8-bit
    textures); on lesion texels the skin's blood is kept and the melanin is the one that,
    with the skin's blood and residual, explains the new colour
    (:func:`~core.render.colour_models.biophysical.lesion_melanin_of`), so the maps
    explain the written texture whatever colour model, strength and shade made it. ``melanin``:
    epidermal melanin volume fraction f_mel, 0–0.5 (light skin ≈ 0.02–0.06, dark
    ≈ 0.2–0.45; Jacques 1998); ``hemoglobin``: dermal blood volume fraction f_blood
    (whole blood of 150 g Hb/L per dermal volume), 0.005–0.10. Dimensionless.
    """
    from ..render.colour_models.biophysical import invert_image, lesion_melanin_of

    melanin, blood = invert_image(t.base[..., :3], t.encoding)
    if t.rows.size:
        mel_l, blood_l = lesion_melanin_of(t.new_px, t.base_px, t.encoding)
        melanin[t.rows, t.cols] = mel_l
        blood[t.rows, t.cols] = blood_l
    return {"melanin": melanin, "hemoglobin": blood}


def _chromophore(t: CompositedTexels, name: str) -> np.ndarray:
    """One of :func:`chromophore_maps`; the other is kept on ``t`` for its map's call, so
    the two maps cost one inversion."""
    spare = vars(t).setdefault("_chromophores", {})
    if name in spare:
        return spare.pop(name)
    maps = chromophore_maps(t)
    spare.update((k, v) for k, v in maps.items() if k != name)
    return maps[name]


def melanin_map(t: CompositedTexels) -> np.ndarray:
    """(H, W) float32 epidermal melanin volume fraction (:func:`chromophore_maps`)."""
    return _chromophore(t, "melanin")


def hemoglobin_map(t: CompositedTexels) -> np.ndarray:
    """(H, W) float32 dermal blood volume fraction (:func:`chromophore_maps`)."""
    return _chromophore(t, "hemoglobin")


#: name → OutputMap. ``Y`` repeats M because Blender's image loader knows only R, G, B, A
#: and Y, so M shows in shader nodes.
OUTPUT_MAPS: dict[str, OutputMap] = {
    "rgb": OutputMap(colour_map, (), "Base colour with the lesions"),
    "density": OutputMap(density_map, ("M", "Y"), "Melanosome density M (M_d where healthy)"),
    "lesion_id": OutputMap(lesion_id_map, ("lesion_id",), "Lesion id per texel (0 = none)"),
    "footprint": OutputMap(footprint_map, ("mask",), "Texels the lesions changed"),
    # in the density EXR as named float32 channels (for scripts and compositors) and, because
    # Blender's image loader shows only R, G, B, A, Y, also as R, G of the chromophore EXR
    "melanin": OutputMap(melanin_map, ("melanin",),
                         "Epidermal melanin volume fraction (0-0.5), healthy and lesion"),
    "hemoglobin": OutputMap(hemoglobin_map, ("hemoglobin",),
                            "Dermal blood volume fraction (0.005-0.10), healthy and lesion"),
}
#: maps every run computes: the colour, and the footprint that padding starts from.
REQUIRED_MAPS = ("rgb", "footprint")
#: the maps of the visible chromophore EXR, in channel order R, G
CHROMOPHORE_MAPS = ("melanin", "hemoglobin")


def map_names(settings) -> tuple[str, ...]:
    """The maps a run computes: ``settings.outputs``, plus :data:`CHROMOPHORE_MAPS` when
    ``settings.colour_model`` is "biophysical" (the model that defines them) or when
    ``outputs`` names one of them (they come from one inversion and go into one file)."""
    names = tuple(settings.outputs)
    if (getattr(settings, "colour_model", None) == "biophysical"
            or any(m in names for m in CHROMOPHORE_MAPS)):
        names += tuple(m for m in CHROMOPHORE_MAPS if m not in names)
    return names


def chromophore_path(data_path: str | os.PathLike) -> str:
    """The visible chromophore EXR next to a data EXR: the last "density" of its file name
    becomes "chromophores" (``X_pigment_density.exr`` → ``X_pigment_chromophores.exr``,
    ``…_growth_density.0003.exr`` → ``…_growth_chromophores.0003.exr``); a name without
    "density" gets ``_chromophores`` before its extension."""
    folder, name = os.path.split(os.fspath(data_path))
    stem, dot, tail = name.rpartition("density")
    if dot:
        return os.path.join(folder, f"{stem}chromophores{tail}")
    root, ext = os.path.splitext(name)
    return os.path.join(folder, f"{root}_chromophores{ext or '.exr'}")


def compute_maps(texels: CompositedTexels, names) -> dict[str, np.ndarray]:
    """The output maps ``names`` (plus :data:`REQUIRED_MAPS`), in registry order."""
    wanted = set(names) | set(REQUIRED_MAPS)
    unknown = sorted(wanted - set(OUTPUT_MAPS))
    if unknown:
        raise ValueError(f"output maps {unknown} are unknown; registered: {', '.join(OUTPUT_MAPS)}")
    return {name: om.compute(texels) for name, om in OUTPUT_MAPS.items() if name in wanted}


def data_channels(maps: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The data EXR's channels of a result's maps: each map into its channels, as it is
    (no copies: :func:`core.io.exr.write_exr` casts to float32 a band of rows at a time)."""
    out: dict[str, np.ndarray] = {}
    for name, arr in maps.items():
        for ch in OUTPUT_MAPS[name].channels:
            out[ch] = arr
    return out


class _Encoded:
    """A base colour read through ``encode`` on its first three channels (window by window)."""

    def __init__(self, base, encode: Callable[[np.ndarray], np.ndarray]):
        self.base, self.encode, self.shape = base, encode, np.shape(base)

    def __getitem__(self, key) -> np.ndarray:
        a = np.array(self.base[key], np.float32, copy=True)
        a[..., :3] = self.encode(a[..., :3])
        return a


def reencoded_rgb(maps: dict, encode: Callable[[np.ndarray], np.ndarray]) -> dict:
    """``maps`` with ``"rgb"``'s colour channels passed through the elementwise ``encode``
    (the add-on stores 16-bit PNGs that Blender linearised on load sRGB-encoded again).

    A :class:`~core.surface.tiles.TiledMap` stays tiled: its background is encoded a window
    at a time as the writer reads it, so no full-size copy is made; a dense map is copied.
    ``maps`` itself is not modified."""
    rgb = maps["rgb"]
    if isinstance(rgb, TiledMap):
        out = TiledMap(rgb.shape, np.float32, background=_Encoded(
            rgb.background if rgb.background is not None else np.full(rgb.shape, rgb.fill),
            encode))
        for k, t in rgb.tiles.items():
            out.tiles[k] = _Encoded(t, encode)[...]
    else:
        out = np.array(rgb, np.float32, copy=True)
        out[..., :3] = encode(out[..., :3])
    return dict(maps, rgb=out)


def write_maps(maps: dict[str, np.ndarray], colour_path: str | os.PathLike | None,
               data_path: str | os.PathLike | None, fmt: str = "PNG8", alpha: bool = False,
               chromophores_path: str | os.PathLike | None = "auto") -> None:
    """Pipeline stage 7: write a result's maps, the colour texture and the data EXR.

    ``fmt`` and ``alpha`` as :func:`core.io.images.write_texture` (the colour array is used
    as scratch for PNG); a path of None skips that file. The data EXR holds every map's
    channels (:data:`OUTPUT_MAPS`). With the chromophore maps among ``maps``, the
    chromophore EXR (R = melanin, G = hemoglobin) goes to ``chromophores_path``
    ("auto": :func:`chromophore_path` of ``data_path``; None: not written), as half floats
    with PIZ compression: a step of at most 2⁻¹¹ of the value (melanin 0.05 ± 0.00003, far
    below the inversion's own error) and several times faster and smaller than float32 ZIP
    for maps that carry the skin texture's per-texel noise (figures in docs/colour.md).
    """
    if colour_path is not None:
        write_texture(colour_path, maps["rgb"], fmt, alpha)
    chans = data_channels(maps)
    if data_path is not None and chans:
        write_exr(data_path, chans)
    if chromophores_path == "auto":
        chromophores_path = None if data_path is None else chromophore_path(data_path)
    if chromophores_path is not None and all(m in maps for m in CHROMOPHORE_MAPS):
        write_exr(chromophores_path, {c: np.asarray(maps[m], np.float32)
                                      for c, m in zip("RG", CHROMOPHORE_MAPS)},
                  half=True, compression="PIZ")
