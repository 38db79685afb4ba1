"""Benchmark of the Blender bake (not a test): speed and peak memory.

    PYTHONPATH=. blender -b --factory-startup -P blender_tests/bench_bake.py -- [--json] [--repeats 5]
    PYTHONPATH=. <python with bpy> blender_tests/bench_bake.py [--json] [--repeats 5]

Cases (scene at 60 fps, the model's rate, so scene frames = predicted frames):
  per-frame mode, 600 frames; basis mode, 600 frames; basis mode, 36,000 frames (10 min).
Each case runs in its own Blender child process (``bpy.app.binary_path``, or the same
Python where bpy is a module), which bakes ``--repeats`` times onto a fresh FLAME-sized
head (5023 vertices; a re-bake replaces the previous one) and reports the median time of the whole call gdpnet_blender.bake (prediction
included) and of its writing part alone, plus the child's peak resident memory (VmHWM,
Blender itself included; a bare Blender's is reported as "blender_idle_peak").
The model has random weights (speed does not depend on them); the input is random native
feature windows, so no sound strip is made.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(REPO, "addon"))
CASES = {"per_frame_600": ("per-frame", 600), "basis_600": ("basis", 600), "basis_36000": ("basis", 36000)}
TARGETS = {"per_frame_600": 1.5, "basis_600": 0.3, "basis_36000": 10.0}


def peak_mib():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def make_inputs(folder):
    import gdpnet
    from make_fixtures import random_motion_model

    flame = os.path.join(REPO, "..", "shared", "data", "flame", "FLAME_sample.ply")
    if os.path.isfile(flame):
        template, _ = gdpnet.read_mesh(flame)  # FLAME's 5023 vertices
    else:
        template = np.random.default_rng(0).normal(0, 0.1, (5023, 3)).astype(np.float32)
    model = random_motion_model(template, [f"id{i}" for i in range(8)], epochs=1)
    model.save(os.path.join(folder, "model.safetensors"))
    np.save(os.path.join(folder, "template.npy"), template)
    rng = np.random.default_rng(1)
    np.save(os.path.join(folder, "f36000.npy"), rng.normal(0, 1, (36000, 16, 40)).astype(np.float32))
    np.save(os.path.join(folder, "f600.npy"), rng.normal(0, 1, (600, 16, 40)).astype(np.float32))


def child(case, folder, repeats):
    import gdpnet_blender

    mode, frames = CASES[case]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 60, 1.0
    template = np.load(os.path.join(folder, "template.npy"))
    me = bpy.data.meshes.new("head")
    me.vertices.add(len(template))
    me.vertices.foreach_set("co", template.reshape(-1))
    obj = bpy.data.objects.new("head", me)
    scene.collection.objects.link(obj)
    feats = os.path.join(folder, f"f{frames}.npy")
    model = os.path.join(folder, "model.safetensors")
    total, write = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan = gdpnet_blender.prepare(obj, model=model, features=feats, mode=mode, start_frame=1, scene=scene)
        t1 = time.perf_counter()
        gdpnet_blender.apply(obj, plan, scene=scene, add_sound=False)
        t2 = time.perf_counter()
        total.append(t2 - t0)
        write.append(t2 - t1)
        assert plan.num_frames == frames
    return {"case": case, "total_s": statistics.median(total), "write_s": statistics.median(write),
            "peak_mib": peak_mib(), "repeats": repeats}


def main():
    if "--" in sys.argv:
        argv = sys.argv[sys.argv.index("--") + 1:]
    else:
        argv = [] if bpy.app.binary_path else sys.argv[1:]
    p = argparse.ArgumentParser(prog="bench_bake.py")
    p.add_argument("--json", action="store_true", help="JSON lines")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--child", choices=sorted(CASES) + ["idle"], help=argparse.SUPPRESS)
    p.add_argument("--dir", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        out = {"case": "idle", "peak_mib": peak_mib()} if a.child == "idle" else child(a.child, a.dir, a.repeats)
        print("BENCH " + json.dumps(out), flush=True)
        return 0
    sys.path.insert(0, HERE)
    rows = []
    with tempfile.TemporaryDirectory(prefix="gdpnet_bench_") as folder:
        make_inputs(folder)
        for case in ["idle"] + list(CASES):
            reps = 3 if case == "basis_36000" else a.repeats
            if bpy.app.binary_path:  # the Blender program
                cmd = [bpy.app.binary_path, "-b", "--factory-startup", "--python-exit-code", "1", "-P"]
            else:  # a Python with the bpy module
                cmd = [sys.executable]
            r = subprocess.run(cmd + [os.path.abspath(__file__), "--", "--child", case, "--dir", folder,
                                      "--repeats", str(reps)], capture_output=True, text=True, env=os.environ)
            line = next((ln for ln in r.stdout.splitlines() if ln.startswith("BENCH ")), None)
            if r.returncode != 0 or line is None:
                print(f"bench_bake: {case} failed\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}", file=sys.stderr)
                return 1
            res = json.loads(line[6:])
            if case == "idle":
                rows.append({"name": "blender_idle_peak", "value": round(res["peak_mib"], 1), "unit": "MiB"})
                continue
            rows += [
                {"name": f"bake_{case}", "value": round(res["total_s"], 3), "unit": "s",
                 "target": TARGETS[case], "repeats": res["repeats"], "vertices": 5023},
                {"name": f"bake_{case}_write", "value": round(res["write_s"], 3), "unit": "s"},
                {"name": f"bake_{case}_peak", "value": round(res["peak_mib"], 1), "unit": "MiB"},
            ]
    for row in rows:
        if a.json:
            print(json.dumps(row))
        else:
            target = f"  (target <= {row['target']} s)" if "target" in row else ""
            print(f"{row['name']:28s} {row['value']:>9} {row['unit']}{target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
