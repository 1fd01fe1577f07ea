"""Pigment settings: one PropertyGroup on the scene (``scene.pigment``)."""
from __future__ import annotations

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from . import engine

_PRESETS = [("lentigo", "Lentigo", "Solar lentigo (age spot): flat, brown, sharp border"),
            ("melanoma", "Melanoma", "Melanoma-like growth: irregular, variegated"),
            ("igh", "IGH", "Idiopathic guttate hypomelanosis: small white spots"),
            ("FILE", "JSON File", "A preset JSON file (see core/presets)")]

_REGIONS_FALLBACK = ["face", "head", "upper_limb", "lower_limb", "back", "abdomen", "chest"]


def _region_items(self, context):
    try:
        names = engine.body_regions()
    except Exception:
        names = _REGIONS_FALLBACK
    items = [("AUTO", "Unknown (14 el/mm)", "Intermediate element density, thesis §5.2")]
    items += [(n, n.replace("_", " ").title(), f"Melanocyte density of the {n.replace('_', ' ')}")
              for n in names]
    items.append(("EXPLICIT", "Explicit", "Give the elements per millimetre yourself"))
    _region_items.cache = items  # Blender needs the strings kept alive
    return items


class PIGMENT_PG_settings(bpy.types.PropertyGroup):
    """Settings of the Pigment lesion operators."""

    preset: EnumProperty(name="Preset", items=_PRESETS, default="lentigo",
                         description="Kind of pigmentation disorder to grow")
    preset_file: StringProperty(name="Preset File", subtype='FILE_PATH',
                                description="JSON preset used when Preset is JSON File")
    use_density: BoolProperty(name="By Density", default=False,
                              description="Set the number of lesions per skin area instead")
    count: IntProperty(name="Lesions", default=30, min=1, max=2000, soft_max=200,
                       description="Number of lesions (seed sites) on the mesh")
    density: FloatProperty(name="Per 100 cm²", default=1.0, min=0.0, max=100.0,
                           description="Lesions per 100 cm² of skin")
    seed: IntProperty(name="Seed", default=0, min=0, description="Random seed: same seed, same lesions")
    diameter_min: FloatProperty(name="Min Diameter", default=3.0, min=0.2, max=100.0,
                                description="Smallest lesion diameter in millimetres")
    diameter_max: FloatProperty(name="Max Diameter", default=20.0, min=0.2, max=100.0,
                                description="Largest lesion diameter in millimetres")
    use_steps: BoolProperty(name="Set Steps", default=False,
                            description="Advanced: set the simulation steps (lesion age) "
                                        "instead of deriving them from the diameter")
    steps: IntProperty(name="Steps", default=2000, min=1, max=200000,
                       description="Simulation steps (age) of every lesion")
    body_region: EnumProperty(name="Body Region", items=_region_items,
                              description="Melanocyte density sets the elements per mm")
    elements_per_mm: FloatProperty(name="Elements / mm", default=14.0, min=1.0, max=64.0,
                                   description="Simulation elements along one millimetre")
    strength: FloatProperty(name="Colour Strength", default=1.0, min=0.0, max=2.0,
                            description="Scale of the colour change of the lesions")
    use_shape: BoolProperty(name="Shape Controls", default=False,
                            description="Override the preset's border irregularity and colour "
                                        "variation")
    irregularity: FloatProperty(name="Border Irregularity", default=0.5, min=0.0, max=1.0,
                                subtype='FACTOR',
                                description="Diffusion control (thesis Fig. 4.2): rough to smooth borders")
    colour_variation: FloatProperty(name="Colour Variation", default=0.5, min=0.0, max=1.0,
                                    subtype='FACTOR',
                                    description="Growth-function control (thesis Fig. 4.3): "
                                                "uniform to variegated colour")
    placement: EnumProperty(name="Placement", default="SUN", items=[
        ("SUN", "Sun Exposed", "Random, weighted by how much the skin faces the sun"),
        ("WEIGHTS", "Vertex Group", "Random, weighted by a vertex group"),
        ("ALL", "All Skin", "Random, uniform over the whole mesh"),
        ("CURSOR", "3D Cursor", "One lesion at the 3D cursor"),
        ("POINTS", "Points", "One lesion at each object of a collection")],
        description="Where lesions are seeded")
    exclude_lips_nails: BoolProperty(name="Skip Lips and Nails", default=True,
                                     description="Sun-exposed placement seeds no lesion on the "
                                                 "lips or the fingertips that carry the nails")
    vertex_group: StringProperty(name="Vertex Group", description="Placement weights")
    points: PointerProperty(name="Points", type=bpy.types.Collection,
                            description="Each object in this collection seeds one lesion")
    mix_factor: FloatProperty(name="Blend", default=1.0, min=0.0, max=1.0, subtype='FACTOR',
                              description="Factor of the Mix node that blends the lesions in")
    stages: IntProperty(name="Stages", default=8, min=2, max=200,
                        description="Growth stages baked, one per frame")
    frame_start: IntProperty(name="Start Frame", default=1,
                             description="Frame that shows the first growth stage")
    out_dir: StringProperty(name="Output Folder", default="//", subtype='DIR_PATH',
                            description="Folder for the textures ('//' = next to the .blend; "
                                        "unsaved files get them packed)")
    resolution: IntProperty(name="Resolution", default=2048, min=16, max=16384,
                            description="Texture size when the base colour is a constant")
    show_advanced: BoolProperty(name="Advanced", default=False)


def options_from(props, context, stages: int = 0) -> engine.RunOptions:
    """``engine.RunOptions`` from the scene settings."""
    scene = context.scene
    mm = scene.unit_settings.scale_length * 1000.0
    placement = props.placement.lower()
    points = ()
    if placement == "cursor":
        points, placement = (tuple(v * mm for v in scene.cursor.location),), "points"
    elif placement == "points":
        coll = props.points
        points = tuple(tuple(v * mm for v in o.matrix_world.translation)
                       for o in (coll.all_objects if coll else ()))
    preset = props.preset_file if props.preset == "FILE" else props.preset
    region = props.body_region
    return engine.RunOptions(
        preset=bpy.path.abspath(preset) if props.preset == "FILE" else preset,
        count=props.count, density_per_100cm2=props.density if props.use_density else 0.0,
        seed=props.seed, diameter_mm=(props.diameter_min, props.diameter_max),
        steps=props.steps if props.use_steps else None, placement=placement,
        exclude_lips_nails=props.exclude_lips_nails,
        vertex_group=props.vertex_group or None, points_mm=points,
        body_region=None if region in ("AUTO", "EXPLICIT") else region,
        elements_per_mm=props.elements_per_mm if region == "EXPLICIT" else None,
        strength=props.strength,
        irregularity=props.irregularity if props.use_shape else None,
        colour_variation=props.colour_variation if props.use_shape else None, mix_factor=props.mix_factor,
        stages=stages, frame_start=props.frame_start, out_dir=props.out_dir,
        resolution=props.resolution)


classes = (PIGMENT_PG_settings,)
_register, _unregister = bpy.utils.register_classes_factory(classes)


def register():
    _register()
    bpy.types.Scene.pigment = PointerProperty(type=PIGMENT_PG_settings)


def unregister():
    del bpy.types.Scene.pigment
    _unregister()
