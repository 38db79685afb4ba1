"""Benchmark of a long batch bake in one Blender process (not a test): memory and time per clip.

    PYTHONPATH=. blender -b --factory-startup --python-exit-code 1 -P scripts/bench_batch.py -- \\
        [--clips 1000] [--seconds 1.0] [--bad 500] [--folder DIR] [--every 50] [--model M.safetensors]
        [--addon DIR]

Makes ``--clips`` short WAV clips in a folder (``--distinct`` different 16 kHz tone-and-noise
files, hard-linked under the names clip_0000.wav ...; clip number ``--bad`` is replaced by
bytes that are no audio file), then runs the headless batch command's own loop
(gdpnet_blender.headless.run: ``--batch-dir DIR --demo-head --out OUT``, the ready model
unless ``--model`` names one) in this Blender process. After every clip it reads this
process's resident memory (VmRSS of /proc/self/status) and the time. Prints JSON lines:

    {"event": "sample", "clips_done": n, "rss_mib": r, "seconds_per_clip": s,
     "cpu_seconds_per_clip": c}                                                  every --every clips
    {"event": "failed", "clip": name, "message": "..."}                          the refused clip
    {"event": "summary", "clips": N, "written": W, "failed": F, "exit_code": c,
     "rss_first_mib": r1, "rss_after_50_mib": r50, "rss_last_mib": rN, "rss_growth_after_50_mib": ...,
     "rss_peak_mib": ..., "seconds_per_clip_median": ..., "fit_seconds": [a, b], "fit_r2": ...,
     "total_seconds": ..., "datablocks": {...}}

``fit_seconds`` is the least-squares line t(n) = a + b n of the wall time after n clips, and
``fit_cpu_seconds`` the same of this process's CPU time (less sensitive to other work on the
machine): linear time means the residuals stay small (r2 near 1), b matches the median time of
one clip, and the first and last 50 clips take about as long.
``datablocks`` counts Blender's actions, meshes, sounds, shape keys and images at the end:
a batch that leaves nothing behind per clip keeps them constant.
"""
import argparse
import json
import os
import shutil
import sys
import tempfile
import time
import wave

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
# --addon DIR: measure another copy of the add-on (e.g. an older one, for a before/after)
_addon = sys.argv[sys.argv.index("--addon") + 1] if "--addon" in sys.argv else os.path.join(REPO, "addon")
sys.path.insert(0, _addon)
if REPO not in sys.path:
    sys.path.append(REPO)

import bpy  # noqa: E402

from gdpnet_blender import headless  # noqa: E402


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def write_wav(path: str, x: np.ndarray, rate: int = 16000) -> None:
    pcm = (np.clip(x, -1.0, 1.0) * 32767.0).astype("<i2")
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm.tobytes())


def make_clips(folder: str, n: int, seconds: float, distinct: int, bad: int) -> list:
    """n clip names in ``folder`` (``distinct`` different files, hard-linked); clip ``bad``
    holds bytes that no audio reader accepts."""
    rng = np.random.default_rng(0)
    rate = 16000
    t = np.arange(int(seconds * rate)) / rate
    sources = []
    for k in range(distinct):
        f0 = 110.0 + 40.0 * k
        env = 0.5 + 0.5 * np.sin(2 * np.pi * (2.0 + k) * t)  # syllable-like loudness
        x = 0.3 * env * np.sin(2 * np.pi * f0 * t) + 0.02 * rng.normal(size=t.size)
        src = os.path.join(os.path.dirname(folder), f"source{k}.wav")  # outside the batch folder
        write_wav(src, x, rate)
        sources.append(src)
    names = []
    for i in range(n):
        name = f"clip_{i:04d}.wav"
        path = os.path.join(folder, name)
        if i == bad:
            with open(path, "wb") as f:
                f.write(b"this is not a WAV file\n" * 64)
        else:
            os.link(sources[i % distinct], path)
        names.append(name)
    return names


def linear_fit(n: np.ndarray, t: np.ndarray):
    A = np.stack([np.ones_like(n), n], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, t, rcond=None)
    pred = a + b * n
    ss_res = float(((t - pred) ** 2).sum())
    ss_tot = float(((t - t.mean()) ** 2).sum()) or 1.0
    return float(a), float(b), 1.0 - ss_res / ss_tot


def counts() -> dict:
    return {"actions": len(bpy.data.actions), "meshes": len(bpy.data.meshes), "sounds": len(bpy.data.sounds),
            "shape_keys": len(bpy.data.shape_keys), "images": len(bpy.data.images),
            "objects": len(bpy.data.objects), "materials": len(bpy.data.materials)}


def main() -> int:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="bench_batch.py")
    p.add_argument("--clips", type=int, default=1000)
    p.add_argument("--seconds", type=float, default=1.0, help="length of each clip")
    p.add_argument("--distinct", type=int, default=5, help="different audio files among the clips")
    p.add_argument("--bad", type=int, default=None, help="index of the corrupt clip (default: the middle)")
    p.add_argument("--every", type=int, default=50, help="print a sample every this many clips")
    p.add_argument("--model", help="model file (default: the ready model)")
    p.add_argument("--folder", help="work folder (default: a temporary one, removed at the end)")
    p.add_argument("--keep", action="store_true", help="keep the work folder")
    p.add_argument("--extra", default="", help="more headless arguments, e.g. '--no-sound'")
    p.add_argument("--addon", help="folder holding the gdpnet_blender package to measure (default: addon/)")
    a = p.parse_args(argv)
    bad = a.clips // 2 if a.bad is None else a.bad
    folder = a.folder or tempfile.mkdtemp(prefix="gdpnet_bench_batch_")
    clips, out = os.path.join(folder, "clips"), os.path.join(folder, "out")
    shutil.rmtree(clips, ignore_errors=True)
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(clips)
    names = make_clips(clips, a.clips, a.seconds, a.distinct, bad)
    args = ["--batch-dir", clips, "--demo-head", "--out", out, "--quiet"] + a.extra.split()
    if a.model:
        args += ["--model", a.model]
    parsed = headless.build_parser().parse_args(args)

    samples = []  # (clips done, seconds since the start, RSS MiB, seconds of the clip, CPU seconds of the clip)
    failures = []
    t0 = time.perf_counter()
    state = {"done": 0, "last": t0, "cpu": time.process_time()}

    def record():
        state["done"] += 1
        now, cpu = time.perf_counter(), time.process_time()
        samples.append((state["done"], now - t0, rss_mib(), now - state["last"], cpu - state["cpu"]))
        state["last"], state["cpu"] = now, cpu
        if state["done"] % a.every == 0 or state["done"] == 1:
            n, _, r, _, _ = samples[-1]
            recent = samples[-a.every:]
            print(json.dumps({"event": "sample", "clips_done": n, "rss_mib": round(r, 1),
                              "seconds_per_clip": round(float(np.median([x[3] for x in recent])), 4),
                              "cpu_seconds_per_clip": round(float(np.median([x[4] for x in recent])), 4)}),
                  flush=True)

    def log(msg):
        record()

    def warn(msg):
        if " failed: " in msg:
            clip, _, why = msg.partition(" failed: ")
            failures.append({"clip": clip, "message": why})
            print(json.dumps({"event": "failed", "clip": clip, "message": why}), flush=True)
            record()

    rc = headless.run(parsed, log, warn)
    total = time.perf_counter() - t0
    n = np.array([s[0] for s in samples], np.float64)
    t = np.array([s[1] for s in samples], np.float64)
    r = np.array([s[2] for s in samples], np.float64)
    per = np.array([s[3] for s in samples], np.float64)
    cpu = np.array([s[4] for s in samples], np.float64)
    c_fit = linear_fit(n, np.cumsum(cpu))
    a_fit, b_fit, r2 = linear_fit(n, t)
    i50 = min(49, len(r) - 1)
    written = len([f for f in os.listdir(out) if f.endswith(".blend")]) if os.path.isdir(out) else 0
    print(json.dumps({
        "event": "summary", "blender": bpy.app.version_string, "clips": a.clips, "clip_seconds": a.seconds,
        "written": written, "failed": len(failures), "exit_code": rc,
        "bad_clip": names[bad] if 0 <= bad < len(names) else None,
        "bad_message": failures[0]["message"] if failures else None,
        "rss_first_mib": round(float(r[0]), 1), "rss_after_50_mib": round(float(r[i50]), 1),
        "rss_last_mib": round(float(r[-1]), 1), "rss_peak_mib": round(float(r.max()), 1),
        "rss_growth_after_50_mib": round(float(r[-1] - r[i50]), 1),
        "rss_max_growth_after_50_mib": round(float(r[i50:].max() - r[i50]), 1),
        "seconds_per_clip_median": round(float(np.median(per)), 4),
        "seconds_per_clip_first50": round(float(np.median(per[:50])), 4),
        "seconds_per_clip_last50": round(float(np.median(per[-50:])), 4),
        "fit_seconds": [round(a_fit, 3), round(b_fit, 5)], "fit_r2": round(r2, 6),
        "cpu_seconds_per_clip_first50": round(float(np.median(cpu[:50])), 4),
        "cpu_seconds_per_clip_last50": round(float(np.median(cpu[-50:])), 4),
        "fit_cpu_seconds": [round(c_fit[0], 3), round(c_fit[1], 5)], "fit_cpu_r2": round(c_fit[2], 6),
        "total_seconds": round(total, 1), "datablocks": counts()}), flush=True)
    if not a.folder and not a.keep:
        shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
