"""Manifest-driven dataset batch: many seeded variants of a scene on Dask, with exact labels.

::

    python pigment_addon/batch.py --manifest FILE.json --out-dir DIR [--workers N | --scheduler ADDRESS]

The manifest (JSON; paths relative to the manifest's folder)::

    {"scene": "character.blend", "objects": ["Character"], "variants": 8, "seed": 0,
     "presets": ["lentigo"], "count": 30, "density_per_dm2": null, "diameter_mm": [3, 20], "placement": "sun",
     "strength": 1.0, "cameras": [{"name": "Camera_Face", "resolution": 512, "samples": 16}],
     "render_clean": true, "retries": 2}

Variant k uses seed ``seed + k`` and preset ``presets[k % len(presets)]``; each is one task,
run as its own Blender process (``dataset_task.py``: the bpy module of this interpreter, or
``--blender PATH`` for ``blender -b``) on a Dask worker: a ``LocalCluster`` of ``--workers``
processes (default 1), or the cluster at ``--scheduler`` (every worker needs this checkout or
the extension, the scene and the output folder at the same paths: a shared file system).

Writes ``DIR/variants/<k>/`` (see ``dataset_task.py``), ``DIR/clean/`` (the cameras without
lesions, when ``render_clean``), and beside them ``DIR/annotations.json`` (COCO instances of
every texture and render, each annotation carrying its lesion record as ``attributes``) and
``DIR/lesions.json`` (all records). A finished variant (its ``variant.json`` holds the same
task) is skipped, so a run can be resumed; the same manifest gives the same bytes. A failing
task is retried ``retries`` times and, if it still fails, reported while the others finish
(exit code 1).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TASK_SCRIPT = os.path.join(HERE, "dataset_task.py")
_KEYS = {"scene", "objects", "variants", "seed", "presets", "preset", "count", "density_per_dm2",
         "diameter_mm", "placement", "strength", "stages", "cameras", "render_clean", "retries"}


class ManifestError(ValueError):
    """The manifest is wrong; the message names the key and what is allowed."""


def load_manifest(path: str) -> dict:
    """Read and check a manifest; paths become absolute. Raises ManifestError."""
    try:
        with open(path, encoding="utf-8") as f:
            m = json.load(f)
    except FileNotFoundError:
        raise ManifestError(f"manifest {path!r} does not exist") from None
    except json.JSONDecodeError as exc:
        raise ManifestError(f"manifest {path!r} is not valid JSON: {exc}") from None
    if not isinstance(m, dict):
        raise ManifestError(f"manifest {path!r}: expected a JSON object at the top")
    unknown = sorted(set(m) - _KEYS)
    if unknown:
        raise ManifestError(f"manifest {path!r}: unknown key(s) {', '.join(unknown)}; allowed: "
                            f"{', '.join(sorted(_KEYS))}")
    base = os.path.dirname(os.path.abspath(path))
    if "scene" not in m:
        raise ManifestError(f"manifest {path!r}: 'scene' (the .blend to texture) is missing")
    scene = os.path.normpath(os.path.join(base, m["scene"]))
    if not os.path.isfile(scene):
        raise ManifestError(f"manifest {path!r}: scene {scene!r} does not exist")
    presets = m.get("presets", [m.get("preset", "lentigo")])
    if isinstance(presets, str):
        presets = [presets]
    presets = [os.path.normpath(os.path.join(base, p)) if p.lower().endswith(".json") else p
               for p in presets]

    def number(key, default, lo, hi, kind=int):
        v = m.get(key, default)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or kind is int and v != int(v) \
                or not lo <= v <= hi:
            raise ManifestError(f"manifest {path!r}: {key} = {v!r}; allowed {kind.__name__} "
                                f"{lo} to {hi}")
        return kind(v)

    cams = []
    for c in m.get("cameras", []):
        if isinstance(c, str):
            c = {"name": c}
        if not isinstance(c, dict) or "name" not in c:
            raise ManifestError(f"manifest {path!r}: each camera is a name or "
                                '{"name": ..., "resolution": ..., "samples": ...}')
        res, spp = c.get("resolution", 512), c.get("samples", 16)
        if not (isinstance(res, int) and 16 <= res <= 8192 and isinstance(spp, int) and 1 <= spp <= 4096):
            raise ManifestError(f"manifest {path!r}: camera {c['name']!r}: resolution 16–8192 and "
                                f"samples 1–4096 (integers), got {res!r}, {spp!r}")
        cams.append({"name": str(c["name"]), "resolution": res, "samples": spp})
    stages = m.get("stages", 0)
    if stages not in (0, None) and not (isinstance(stages, int) and not isinstance(stages, bool)
                                        and 2 <= stages <= 200):
        raise ManifestError(f"manifest {path!r}: stages = {stages!r}; allowed 0 (one still) or "
                            "an integer 2 to 200 (growth stages)")
    d = m.get("diameter_mm", [3.0, 20.0])
    if not (isinstance(d, list) and len(d) == 2 and all(isinstance(x, (int, float)) for x in d)):
        raise ManifestError(f"manifest {path!r}: diameter_mm = {d!r}; expected [min, max] in mm")
    return {"scene": scene, "objects": list(m.get("objects", [])),
            "variants": number("variants", 1, 1, 100000), "seed": number("seed", 0, 0, 2**31 - 1),
            "presets": presets, "count": number("count", 30, 1, 2000),
            "density_per_dm2": (None if m.get("density_per_dm2") is None else
                                number("density_per_dm2", None, 0.0, 100.0, float)),
            "diameter_mm": [float(d[0]), float(d[1])], "placement": str(m.get("placement", "sun")),
            "strength": number("strength", 1.0, 0.0, 2.0, float), "stages": int(stages or 0),
            "cameras": cams,
            "render_clean": bool(m.get("render_clean", False)),
            "retries": number("retries", 2, 0, 10)}


def plan_tasks(manifest: dict, out_dir: str) -> list[dict]:
    """One task per variant (and one for the clean renders), in a fixed order."""
    tasks = []
    if manifest["render_clean"] and manifest["cameras"]:
        tasks.append({"variant": "clean", "clean": True, "cameras": manifest["cameras"],
                      "objects": manifest["objects"], "preset": manifest["presets"][0],
                      "out_dir": os.path.join(out_dir, "clean")})
    for k in range(manifest["variants"]):
        tasks.append({"variant": f"{k:04d}", "seed": manifest["seed"] + k,
                      "preset": manifest["presets"][k % len(manifest["presets"])],
                      "objects": manifest["objects"], "count": manifest["count"],
                      "density_per_dm2": manifest["density_per_dm2"], "diameter_mm": manifest["diameter_mm"],
                      "placement": manifest["placement"], "strength": manifest["strength"],
                      "cameras": manifest["cameras"],
                      "out_dir": os.path.join(out_dir, "variants", f"{k:04d}")})
        if manifest.get("stages"):        # absent for stills: their task keys stay as they were
            tasks[-1]["stages"] = manifest["stages"]
    for t in tasks:
        t["scene"] = manifest["scene"]
        t["key"] = hashlib.sha256(json.dumps({k: v for k, v in t.items() if k != "out_dir"},
                                             sort_keys=True).encode()).hexdigest()[:16]
    return tasks


def finished(task: dict) -> dict | None:
    """The summary of a finished task with the same key, else None (resume)."""
    p = os.path.join(task["out_dir"], "variant.json")
    try:
        with open(p, encoding="utf-8") as f:
            s = json.load(f)
    except (OSError, json.JSONDecodeError):
        return None
    return s if s.get("task", {}).get("key") == task["key"] else None


def run_task(task: dict, python: str, blender: str | None = None, threads: int = 1,
             timeout: float = 3600.0) -> dict:
    """Run one task as its own Blender process; raises RuntimeError when it fails."""
    os.makedirs(task["out_dir"], exist_ok=True)
    task = dict(task, threads=threads)
    tfile = os.path.join(task["out_dir"], ".task.json")
    with open(tfile, "w", encoding="utf-8") as f:
        json.dump(task, f, indent=1)
    if blender:
        cmd = [blender, "-b", task["scene"], "--python", TASK_SCRIPT, "--python-exit-code", "1",
               "--", tfile]
    else:
        cmd = [python, TASK_SCRIPT, task["scene"], "--", tfile]
    env = dict(os.environ, PIGMENT_THREADS=str(threads))
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-6:]
        raise RuntimeError(f"variant {task['variant']}: exit code {r.returncode}: " + " | ".join(tail))
    s = finished(task)
    if s is None:
        raise RuntimeError(f"variant {task['variant']}: finished without writing variant.json")
    os.remove(tfile)
    return s


def record_uid(variant: str, record: dict) -> str:
    """``variant:texture:lesion_id`` (``texture`` = the mask stem, ``.tile`` for a UDIM tile),
    ``:stage<k>`` added for a growth stage: unique per record of the dataset."""
    uid = f"{variant}:{record.get('texture', record['object'])}:{record['lesion_id']}"
    return uid + (f":stage{record['stage']}" if record.get("stage") else "")


def merge(out_dir: str, summaries: list[dict]) -> tuple[dict, list[dict]]:
    """DIR-wide COCO and records from the variants' summaries (sorted, renumbered)."""
    import importlib

    sys.path.insert(0, os.path.dirname(HERE))   # the driver runs as a script beside core/
    try:
        coco_dataset = importlib.import_module("core.dataset").coco_dataset
    finally:
        sys.path.pop(0)
    images, annotations, records = [], [], []
    for s in sorted(summaries, key=lambda s: str(s["variant"])):
        folder = "clean" if s["variant"] == "clean" else f"variants/{s['variant']}"
        first = len(images)
        for im in s["images"]:
            im = dict(im, id=len(images) + 1, variant=s["variant"])
            for key in ("file_name", "density", "instances"):
                if key in im:
                    im[key] = f"{folder}/{im[key]}"
            if "class_masks" in im:
                im["class_masks"] = {k: f"{folder}/{v}" for k, v in im["class_masks"].items()}
            images.append(im)
        for anns in s["annotations"]:
            for a in anns:
                annotations.append(dict(a, image_id=first + a["image_id"]))
        for r in s["records"]:
            records.append(dict(r, uid=record_uid(s["variant"], r)))
    return coco_dataset(images, annotations), records


def _client(workers: int, scheduler: str | None):
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=40)
    return Client(cluster), cluster


def run_manifest(manifest_path: str, out_dir: str, workers: int = 1, scheduler: str | None = None,
                 blender: str | None = None, echo=print) -> int:
    """Run every unfinished task of the manifest; returns the number of failed tasks."""
    import cloudpickle
    from distributed import as_completed

    manifest = load_manifest(manifest_path)
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    tasks = plan_tasks(manifest, out_dir)
    done = {t["variant"]: s for t in tasks if (s := finished(t)) is not None}
    todo = [t for t in tasks if t["variant"] not in done]
    echo(f"pigment dataset: {len(tasks)} tasks, {len(done)} already finished, {len(todo)} to run "
         f"on {scheduler or f'{workers} local worker(s)'}")
    failed = []
    if todo:
        cloudpickle.register_pickle_by_value(sys.modules[__name__])
        client, cluster = _client(workers, scheduler)
        try:
            n = len(client.scheduler_info()["workers"]) or 1
            threads = max(1, (os.cpu_count() or 1) // n)
            futures = {client.submit(run_task, t, sys.executable, blender, threads,
                                     key=f"pigment-{t['variant']}-{t['key']}",
                                     retries=manifest["retries"], pure=False): t for t in todo}
            t0, count = time.perf_counter(), 0
            for fut in as_completed(futures):
                t = futures[fut]
                count += 1
                try:
                    s = fut.result()
                except Exception as exc:      # noqa: BLE001  (report it and let the others finish)
                    failed.append(t["variant"])
                    echo(f"[{count}/{len(todo)}] variant {t['variant']}: FAILED after "
                         f"{manifest['retries'] + 1} tries: {exc}")
                    continue
                done[t["variant"]] = s
                echo(f"[{count}/{len(todo)}] variant {t['variant']}: {s.get('lesions', 0)} lesions, "
                     f"{len(s['images'])} images, {s['seconds']:.1f} s "
                     f"({time.perf_counter() - t0:.1f} s elapsed)")
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    coco, records = merge(out_dir, list(done.values()))
    for name, data in (("annotations.json", coco), ("lesions.json", records)):
        tmp = os.path.join(out_dir, name + ".tmp")
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1, sort_keys=True)
        os.replace(tmp, os.path.join(out_dir, name))
    echo(f"pigment dataset: wrote {os.path.join(out_dir, 'annotations.json')} "
         f"({len(coco['images'])} images, {len(coco['annotations'])} annotations) and "
         f"lesions.json ({len(records)} lesions)" + (f"; failed: {', '.join(failed)}" if failed else ""))
    return len(failed)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="pigment batch --manifest",
                                 description="Run a dataset manifest on Dask (docs/dataset.md).")
    ap.add_argument("--manifest", required=True, help="manifest JSON")
    ap.add_argument("--out-dir", required=True, help="dataset folder (created)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    g.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    ap.add_argument("--blender", default=None, help="run tasks with this Blender binary (-b)")
    args = ap.parse_args(argv)
    if not 1 <= args.workers <= 64:
        print(f"pigment dataset: error: --workers {args.workers}: allowed 1 to 64", file=sys.stderr)
        return 1
    try:
        failed = run_manifest(args.manifest, args.out_dir, args.workers, args.scheduler, args.blender)
    except ManifestError as exc:
        print(f"pigment dataset: error: {exc}", file=sys.stderr)
        return 1
    return 1 if failed else 0
