"""Does a preset's lesion measure and look like a real one? Prints the figures (issue 13).

    python benchmarks/realism.py shapes [--presets lentigo validation melanoma igh] [--seed 0]
    python benchmarks/realism.py scales [--seed 0]          # lentigo on coarse elements
    python benchmarks/realism.py appearance [--seed 0]      # grid renders on light skin
    python benchmarks/realism.py texture OUT_DIR BASE.png   # an add-on texture run

``shapes``: the five §4.5 indices (centroid as d_max/d_min) of 31 lesions per preset against
thesis Table 4.2's real lentigines, as offsets in σ_real and σ ratios. ``scales``: the same
for lentigo grown on elements 1×, 2×, 4× the thesis' (the add-on's coarse elements,
core.model.growth.choose_element_scale), segmented on the coarse grid. ``appearance``: each
preset's 31 lesions rendered at 14 elements/mm on light skin (L*a*b* 65, 7.1, 13.3) with one
colour normaliser for all (as the surface pipeline): centre ΔL*, 10–90 % edge ramp in mm,
interior L* σ, shades, diameter. ``texture``: every lesion of a ``pigment_addon/batch.py``
output, segmented by its lesion_id and the visible change (ΔE00 ≥ 1.5) against the base
texture: shape indices, centre ΔL*, edge ramp (texels), interior L* σ against the skin ring's.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from core.validation import appearance as ap  # noqa: E402
from core.validation.metrics import REPORTED_KEYS, largest_region, shape_indices  # noqa: E402

REAL = {"horizontal_asymmetry": (0.178, 0.066), "vertical_asymmetry": (0.187, 0.075),
        "centroid_ratio": (1.397, 0.409), "roundness_index": (1.410, 0.365),
        "convex_hull_index": (1.097, 0.120)}
SKIN = (65.0, 7.1, 13.3)


def table(name: str, values: dict[str, list[float]]) -> str:
    """One row: mean ± σ per index with [offset in σ_real, σ / σ_real]."""
    cells = []
    for k, (m, sd) in REAL.items():
        v = np.asarray(values[k], float)
        mu, s = float(v.mean()), float(v.std(ddof=1))
        cells.append(f"{mu:.3f} ± {s:.3f} [{(mu - m) / sd:+.2f}, {s / sd:.2f}]")
    return f"| {name} | " + " | ".join(cells) + " |"


def header() -> str:
    return ("| series | " + " | ".join(REAL) + " |\n|---|" + "---|" * len(REAL) + "\n"
            "| real lentigines (Table 4.2) | " + " | ".join(f"{m:.3f} ± {s:.3f}" for m, s in REAL.values())
            + " |")


def cmd_shapes(args) -> None:
    from core.validation.experiment import ExperimentConfig, run_experiment
    print(header())
    for p in args.presets:
        r = run_experiment(31, args.seed, ExperimentConfig(preset=p))
        print(table(f"`{p}` (M_n > {r.margin:.3g})", {k: list(r.values(k)) for k in REPORTED_KEYS}))


def _lentigo_lesions(seed: int, k: float, n: int = 31):
    """(M, centre, margin) of lentigo's n lesions grown on elements k× the thesis'."""
    from core.model.presets import load_preset
    from core.model.seeding import Seed
    from core.model.simulation import run
    from core.model.variety import draw_lesion
    from core.validation.experiment import lesion_seeds, preset_level
    from dataclasses import replace
    pr = load_preset("lentigo")
    level = preset_level(pr)
    H = int(np.ceil(pr.default_shape[0] / k))
    for s in lesion_seeds(seed, n):
        d = draw_lesion(pr.model, pr.variety, s, pr.default_steps)
        prk = replace(pr, model=d.model)
        base = prk.seeds_for((H, H), k)
        frac = float(pr.variety.get("coalescence", {}).get("fraction", 1.0))
        extra = [Seed(b.population, b.row + dr / k, b.col + dc / k, b.fraction * frac, b.radius)
                 for dr, dc in d.extra_seeds for b in base[:1]]
        res = run(prk.model_at(k), (H, H), prk.steps_at(d.age, k), seed=s, seeds=tuple(base) + tuple(extra))
        yield np.asarray(res.M), (H // 2, H // 2), level


def cmd_scales(args) -> None:
    from core.validation.metrics import segment_simulation
    print(header())
    for k in (1.0, 2.0, 4.0):
        vals = {key: [] for key in REAL}
        failed = 0
        for M, c, level in _lentigo_lesions(args.seed, k):
            try:
                idx = shape_indices(segment_simulation(M, "hyper", 60.0, margin=level, at=c))
            except ValueError:
                failed += 1
                continue
            for key in REAL:
                vals[key].append(getattr(idx, key))
        print(table(f"`lentigo`, {k:g}× elements" + (f" ({failed} too small)" if failed else ""), vals))


def cmd_appearance(args) -> None:
    import colour as cs
    from core.model.presets import load_preset
    from core.validation.experiment import ExperimentConfig, run_experiment
    from core.validation.metrics import VISIBLE_DELTA_E
    epm = 14.0
    print("| preset | centre ΔL* (min … max) | edge ramp 10–90 % (mm, median) | interior L* σ (median) "
          "| shades ≥ 3 (share) | diameter mm (median, max) |\n|---|---|---|---|---|---|")
    for p in args.presets:
        pr = load_preset(p)
        r = run_experiment(31, args.seed, ExperimentConfig(preset=p))
        fields = [les.field for les in r.lesions]
        # one normaliser for all lesions, as the surface pipeline (core/surface/composite.py)
        M_max = max(float(f.max()) for f in fields) if pr.kind == "hyper" else None
        centre, ramp, sig, shades, diam = [], [], [], [], []
        for f, les in zip(fields, r.lesions):
            lab = ap.render_on_skin(f, pr.colour, M_max)
            dE = cs.delta_E(np.broadcast_to(np.asarray(SKIN), lab.shape), lab, method="CIE 2000")
            vis = dE >= VISIBLE_DELTA_E
            if not vis.any():
                continue
            mask = largest_region(vis, at=les.centre)
            dL = lab[..., 0] - SKIN[0]
            centre.append(ap.centre_delta(dL, mask))
            try:
                ramp.append(ap.edge_ramp(dL, mask) / epm)
                sig.append(ap.interior_sigma(lab[..., 0], mask))
                shades.append(ap.shade_count(lab[..., 0], mask))
            except ValueError:
                pass
            diam.append(2 * np.sqrt(mask.sum() / np.pi) / epm)
        print(f"| `{p}` | {min(centre):+.1f} … {max(centre):+.1f} | {np.median(ramp):.2f} | "
              f"{np.median(sig):.2f} | {np.mean(np.asarray(shades) >= 3):.2f} | "
              f"{np.median(diam):.1f}, {max(diam):.1f} |")


def lesion_places(blend: str, windows: list[tuple[int, int, int, int, int, int]],
                  size: tuple[int, int]) -> list[tuple[str, float]]:
    """(body region, median mm per texel) at each lesion's centre texel (row, col of the
    window's last two entries), from the skin mesh of ``blend`` (loaded with bpy; region by
    core.surface.placement.body_region_of_points, texel size by core.surface.texels)."""
    import bpy
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "pigment_addon"))
    from batch import load_package
    pkg = load_package(installed=False)
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(blend))
    obj = next(o for o in bpy.data.objects if o.type == "MESH" and o.name == "Character")
    mesh = pkg.pigment_addon.mesh_io.read_mesh(obj, bpy.context.scene).mesh
    from core.surface.placement import body_region_of_points
    from core.surface.resample import SurfaceGeometry
    from core.surface.texels import MeshArrays
    mesh = MeshArrays(np.asarray(mesh.positions_mm), np.asarray(mesh.triangles),
                      np.asarray(mesh.tri_uvs))
    geo = SurfaceGeometry.build(mesh, size)
    out = []
    for r0, r1, c0, c1, rc, cc in windows:
        s = geo.rasterize(geo.triangles_in_window((r0, r1, c0, c1)), window=(r0, r1, c0, c1))
        if s.rows.size == 0:
            out.append(("?", float("nan")))
            continue
        k = int(np.argmin((s.rows - rc) ** 2 + (s.cols - cc) ** 2))
        out.append((body_region_of_points(mesh, s.points_mm[k])[0], float(np.median(s.mm_per_texel))))
    return out


def cmd_texture(args) -> None:
    import colour as cs
    from scipy import ndimage as ndi
    from core.io import read_exr
    from core.io.images import read_image
    from core.render.colour_models.cielab import rgb_to_lab
    from core.validation.metrics import VISIBLE_DELTA_E
    ex = read_exr(os.path.join(args.out_dir, [f for f in os.listdir(args.out_dir) if f.endswith("_density.exr")][0]))
    col = read_image(os.path.join(args.out_dir, [f for f in os.listdir(args.out_dir) if f.endswith("_color.png")][0])).rgb
    base = read_image(args.base).rgb
    ids = ex["lesion_id"].astype(int)
    objs = ndi.find_objects(ids)
    vals = {k: [] for k in REAL}
    centre, ramp, sig_in, sig_ring, rows = [], [], [], [], []
    per = []        # (id, window + centre, ramp, ratio or nan) per measured lesion
    for i, sl in enumerate(objs, start=1):
        if sl is None:
            continue
        pad = 12
        r0, r1 = max(sl[0].start - pad, 0), min(sl[0].stop + pad, ids.shape[0])
        c0, c1 = max(sl[1].start - pad, 0), min(sl[1].stop + pad, ids.shape[1])
        lab_o = rgb_to_lab(col[r0:r1, c0:c1, :3])
        lab_b = rgb_to_lab(base[r0:r1, c0:c1, :3])
        own = ids[r0:r1, c0:c1] == i
        dE = cs.delta_E(lab_b, lab_o, method="CIE 2000")
        vis = (dE >= VISIBLE_DELTA_E) & ndi.binary_dilation(own, iterations=2)
        if vis.sum() < 9:
            continue
        mask = largest_region(vis)
        dL = (lab_o[..., 0] - lab_b[..., 0]) * ndi.binary_dilation(own, iterations=3)
        try:
            idx = shape_indices(mask)
            for k in REAL:
                vals[k].append(getattr(idx, k))
            ramp.append(ap.edge_ramp(dL, mask))
            cy, cx = (int(v) for v in np.argwhere(mask).mean(axis=0))
            per.append([i, (r0, r1, c0, c1, r0 + cy, c0 + cx), ramp[-1], np.nan])
            sig_in.append(ap.interior_sigma(lab_o[..., 0], mask))
            sig_ring.append(ap.ring_sigma(lab_b[..., 0], mask, valid=ids[r0:r1, c0:c1] == 0))
            per[-1][3] = sig_in[-1] / max(sig_ring[-1], 1e-6)
        except ValueError:
            pass
        centre.append(ap.centre_delta(dL, mask))
        rows.append((i, int(mask.sum()), centre[-1]))
    print(f"{len(rows)} lesions measured of {ids.max()}")
    print(header())
    print(table("add-on texture (visible ΔE00 ≥ 1.5)", vals))
    print(f"centre ΔL*: {min(centre):+.1f} … {max(centre):+.1f} (median {np.median(centre):+.1f})")
    print(f"edge ramp 10–90 %: median {np.median(ramp):.2f} texels "
          f"(× mm per texel: {args.mm_per_texel} → {np.median(ramp) * args.mm_per_texel:.2f} mm)")
    ratio = np.asarray(sig_in) / np.maximum(np.asarray(sig_ring), 1e-6)
    print(f"interior L* σ {np.median(sig_in):.2f} vs skin ring {np.median(sig_ring):.2f}: "
          f"ratio median {np.median(ratio):.2f}, ≥ 2 for {np.mean(ratio >= 2):.0%} of lesions")
    if args.blend:
        places = lesion_places(args.blend, [p[1] for p in per], ids.shape)
        for region in sorted({r for r, _ in places}):
            sel = [(p, mm) for p, (r, mm) in zip(per, places) if r == region]
            mm = np.asarray([p[2] * t for p, t in sel])
            rat = np.asarray([p[3] for p, _ in sel])
            rat = rat[np.isfinite(rat)]
            print(f"{region}: {len(sel)} lesions, mm per texel median "
                  f"{np.median([t for _, t in sel]):.3f}; edge ramp 10–90 % median "
                  f"{np.median(mm):.2f} mm (max {mm.max():.2f}); interior σ ratio median "
                  f"{np.median(rat) if rat.size else float('nan'):.2f}")


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = a.add_subparsers(dest="cmd", required=True)
    for name in ("shapes", "appearance"):
        p = sub.add_parser(name)
        p.add_argument("--presets", nargs="+", default=["lentigo", "validation", "melanoma", "igh"])
        p.add_argument("--seed", type=int, default=0)
    p = sub.add_parser("scales")
    p.add_argument("--seed", type=int, default=0)
    p = sub.add_parser("texture")
    p.add_argument("out_dir")
    p.add_argument("base")
    p.add_argument("--mm-per-texel", type=float, default=0.19,
                   help="texel size for the all-lesion figure (0.19: the face of the sample "
                        "character's 4K texture, measured with --blend)")
    p.add_argument("--blend", default=None,
                   help="the character .blend: body region and texel size of each lesion "
                        "(figures per region; needs bpy)")
    args = a.parse_args()
    {"shapes": cmd_shapes, "scales": cmd_scales, "appearance": cmd_appearance,
     "texture": cmd_texture}[args.cmd](args)


if __name__ == "__main__":
    main()
