"""One-click benchmark: ``pigment.add_age_spots`` (30 age spots) on the sample character.

``make bench`` runs ``.venv/bin/python benchmarks/bench_addon.py --json out/bench/addon.json``.

Builds the sample character with a 4096² base colour (sample_scenes/build_character.py),
opens it with the bpy module, registers Pigment from this checkout (``load_package`` of
pigment_addon/batch.py, skipping any installed extension) and times one
operator call, everything included (reading the mesh and the 4096² pixels, the UV overlap
check, simulation, colour mapping, padding, writing the PNG and the density EXR, loading
them and wiring the nodes). Prints and writes the split and the peak memory (ru_maxrss).
Figures, not a timed test. Goals (issue 14): first click <= 3 s and second <= 2 s at 4K with
30 spots; 8K with 300 spots (``--big``) <= 20 s; peak RSS <= 2.5 x one float32 RGBA copy of
the texture; a growth bake of 8 stages (``--stages 8``) <= 2 x one click.

``--vary-seed`` gives click k the seed k (other lesions each click, as a user trying seeds;
without it every click repeats seed 0, and the PNG writer finds every band in its memo).
``--stages N`` then times ``pigment.bake_growth`` with N stages against
``pigment.simulate_lesions`` with the same panel settings (count, lentigo, 3-20 mm).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import resource
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _current_rss_mb() -> float:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return float("nan")


class _Timeline:
    """RSS sampled every 5 ms in a thread, and the phases of a click (functions of the add-on
    wrapped while the benchmark runs): where a click's peak memory is."""

    PHASES = (("material_io", "read_pixels"), ("engine", "start"), ("engine.Job", "run"),
              ("pipeline", "write_files"), ("pipeline", "wire_plan"))

    def __init__(self, pkg):
        import threading

        self.samples, self.marks, self._stop = [], [], threading.Event()
        addon = pkg.pigment_addon
        for mod, fn in self.PHASES:
            owner = addon
            for part in mod.split("."):
                owner = getattr(owner, part)
            self._wrap(owner, fn, f"{mod}.{fn}")
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _wrap(self, owner, fn, label):
        orig = getattr(owner, fn)

        def wrapped(*a, **k):
            self.marks.append((time.perf_counter(), "start", label))
            try:
                return orig(*a, **k)
            finally:
                self.marks.append((time.perf_counter(), "end", label))
        setattr(owner, fn, wrapped)

    def _sample(self):
        while not self._stop.is_set():
            self.samples.append((time.perf_counter(), _current_rss_mb()))
            time.sleep(0.005)

    def phases(self, t0: float, t1: float) -> list:
        """[(phase, seconds, RSS at start MB, peak RSS in the phase MB)] of one click."""
        out = []
        starts = {}
        for t, kind, label in self.marks:
            if not t0 <= t <= t1:
                continue
            if kind == "start":
                starts[label] = t
            elif label in starts:
                a = starts.pop(label)
                inside = [m for s, m in self.samples if a <= s <= t] or [float("nan")]
                before = [m for s, m in self.samples if s <= a] or [float("nan")]
                out.append((label, round(t - a, 3), round(before[-1], 1), round(max(inside), 1)))
        return out


def _split(r: dict, total: float, load: float) -> dict:
    """Where one click's time went (seconds)."""
    core_t = r["report"].get("timings", {})
    parts = ("placement", "simulation", "rasterisation", "colour", "padding")
    core_known = sum(core_t.get(k, 0.0) for k in parts)
    return {
        "one_click_s": round(total, 3),
        "load_average_1min": round(load, 2),
        "simulation_s": round(core_t.get("simulation", 0.0), 3),
        "colour_mapping_s": round(core_t.get("colour", 0.0), 3),
        "output_arrays_s": core_t.get("output_arrays", 0.0),
        "image_io_s": round(r["pixels_s"] + r["write_s"] + r["wire_s"] - r.get("restore_s", 0.0), 3),
        "detail_s": {
            "read_mesh": round(r["mesh_s"], 3),
            "read_pixels": round(r["pixels_s"], 3),
            "uv_overlap_check_and_atlas": round(r["atlas_s"], 3),
            "core_total": round(r["simulate_s"], 3),
            "core_placement": round(core_t.get("placement", 0.0), 3),
            "core_simulation": round(core_t.get("simulation", 0.0), 3),
            "core_rasterisation": round(core_t.get("rasterisation", 0.0), 3),
            "core_colour_mapping": round(core_t.get("colour", 0.0), 3),
            "core_padding": round(core_t.get("padding", 0.0), 3),
            "core_setup_and_imports": round(r["simulate_s"] - core_known, 3),
            "write_png_and_exr": round(r["write_s"], 3),
            "restore_previous_run": round(r.get("restore_s", 0.0), 3),
            "load_and_wire": round(r["wire_s"] - r.get("restore_s", 0.0), 3),
        },
    }


def _load_checkout():
    """This checkout registered as the add-on package ``pigment``, by the batch script's loader.

    batch.py is loaded by its path: importing ``pigment_addon`` needs the package loaded first.
    """
    spec = importlib.util.spec_from_file_location(
        "pigment_batch", os.path.join(ROOT, "pigment_addon", "batch.py"))
    batch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(batch)
    return batch.load_package(installed=False)


def _bake(pkg, obj, args) -> dict:
    """A growth bake of ``args.stages`` stages against one still with the same settings."""
    import bpy

    props = bpy.context.scene.pigment
    props.count, props.preset, props.stages = args.count, "lentigo", args.stages
    props.diameter_mm = (3.0, 20.0)
    out = {"stages": args.stages}
    for name, op in (("still_s", bpy.ops.pigment.simulate_lesions),
                     ("bake_s", bpy.ops.pigment.bake_growth)):
        load = os.getloadavg()[0]
        t = time.perf_counter()
        if op() != {'FINISHED'}:
            raise RuntimeError(f"{name}: the operator did not finish")
        out[name] = round(time.perf_counter() - t, 3)
        out[name.replace("_s", "_load_average")] = round(load, 2)
        r = pkg.pigment_addon.pipeline.last_run(obj)
        out[name.replace("_s", "_write_s")] = round(r["write_s"], 3)
        out[name.replace("_s", "_core_s")] = round(r["simulate_s"], 3)
    out["bake_over_still"] = round(out["bake_s"] / out["still_s"], 2)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=os.path.join(ROOT, "out", "bench", "addon.json"))
    ap.add_argument("--texture-size", type=int, default=4096)
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--work", default=os.path.join(ROOT, "out", "bench", "addon"))
    ap.add_argument("--repeat", type=int, default=2,
                    help="clicks; the first includes importing core, later ones replace it")
    ap.add_argument("--colour-model", dest="colour_model", default="preset",
                    help="the panel's colour model the click uses: 'preset' (lentigo: cielab) "
                         "or a name of core.render.colour_models.COLOUR_MODELS ('biophysical' "
                         "also writes the melanin/hemoglobin maps)")
    ap.add_argument("--vary-seed", action="store_true", help="click k uses seed k")
    ap.add_argument("--stages", type=int, default=0,
                    help="also time a growth bake of this many stages against one still")
    ap.add_argument("--big", action="store_true",
                    help="the 8K case of issue 14: --texture-size 8192 --count 300")
    ap.add_argument("--rss-timeline", action="store_true",
                    help="sample RSS every 5 ms and print each click's phases with their peak")
    ap.add_argument("--blend", default=None,
                    help="use this character .blend instead of building one")
    args = ap.parse_args(argv)
    if args.big:
        args.texture_size, args.count = 8192, 300
    os.makedirs(args.work, exist_ok=True)
    blend = os.path.join(args.work, "character.blend")
    t = time.perf_counter()
    if args.blend:
        blend = args.blend
    else:
        subprocess.run([sys.executable, os.path.join(ROOT, "sample_scenes", "build_character.py"),
                        "--out", blend, "--texture-size", str(args.texture_size)], check=True,
                       stdout=subprocess.DEVNULL)
    build_s = time.perf_counter() - t

    import bpy

    bpy.ops.wm.open_mainfile(filepath=blend)
    pkg = _load_checkout()
    simulator = "core (preset lentigo)"
    bpy.context.scene.pigment.colour_model = args.colour_model
    obj = bpy.data.objects["Character"]
    for o in bpy.context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    img = obj.active_material.node_tree.nodes
    rss_before = _current_rss_mb()
    peak_before = _rss_mb()

    timeline = _Timeline(pkg) if args.rss_timeline else None
    clicks = []
    for k in range(max(1, args.repeat)):
        load = os.getloadavg()[0]
        t = time.perf_counter()
        ret = bpy.ops.pigment.add_age_spots(count=args.count, seed=k if args.vary_seed else 0)
        total = time.perf_counter() - t
        if ret != {'FINISHED'}:
            print("add_age_spots did not finish:", ret, file=sys.stderr)
            return 1
        r = pkg.pigment_addon.pipeline.last_run(obj)
        clicks.append(_split(r, total, load))
        if timeline is not None:
            clicks[-1]["rss_phases_mb"] = timeline.phases(t, t + total)
            clicks[-1]["rss_peak_in_click_mb"] = round(max(
                [m for s, m in timeline.samples if t <= s <= t + total] or [float("nan")]), 1)
    peak = _rss_mb()
    bake = _bake(pkg, obj, args) if args.stages else None
    figures = {
        "texture": f"{args.texture_size}x{args.texture_size}",
        "triangles": len(obj.data.loop_triangles),
        "lesions_requested": args.count,
        "lesions": r["lesions"],
        "simulator": simulator,
        "one_click_s": clicks[0]["one_click_s"],
        "best_click_s": min(c["one_click_s"] for c in clicks),
        "clicks": clicks,
        "peak_rss_mb": round(peak, 1),
        "rss_before_click_mb": round(rss_before, 1),
        "peak_rss_before_click_mb": round(peak_before, 1),
        "build_character_s": round(build_s, 2),
        "atlas": r["atlas"],
        "mm_per_texel_median": r["report"].get("mm_per_texel_median"),
        "warnings": r["report"].get("warnings", [])[:5],
        "colour_model": args.colour_model,
        "output_arrays_s": [round(c["output_arrays_s"], 3) for c in clicks],
        "outputs": [r["colour"], r["density"]] + ([r["chromophores"]] if r.get("chromophores") else []),
        "goal_rss_mb": round(2.5 * args.texture_size ** 2 * 16 / 2**20, 1),
        "cpu_count": os.cpu_count(),
    }
    if bake:
        figures["growth_bake"] = bake
    del img
    print(json.dumps(figures, indent=2))
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as f:
        json.dump(figures, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
