"""Benchmark of long and large inputs (not a test): peak memory of decoding, predicting and
baking 4 hours of audio, and of 10 minutes onto a 100k-vertex mesh.

    PYTHONPATH=. /usr/bin/python3 scripts/bench_memory.py [--work DIR] [--cases a,b,...] [--list]

Every case runs in a child process of its own (a Python, or ``blender -b`` for the blender_*
cases); the figure is the child's peak resident memory (its own getrusage ru_maxrss,
Blender itself included). Prints one JSON line per case:

    {"case": ..., "ok": true|false, "message": "<the refusal>", "peak_rss_mib": ..., "seconds": ..., ...}

The inputs are made in --work (default /tmp/gdpnet_bench_memory; nothing in the repository):
WAV files of 4 h - 1 s and 4 h + 1 s (16 kHz mono and 48 kHz stereo, 16-bit) written as a
header and a sparse run of zeros, so they take no disk space; a 10-minute 16 kHz tone; a
model with random weights on a 100,000-vertex template (blender_tests/make_fixtures.py's
random_motion_model, trained one short epoch) and a 100k-vertex mesh of its topology; a
character for retargeting: the demo head subdivided twice (78,589 vertices, no shape keys:
the rig target). --package DIR runs the children with DIR first on PYTHONPATH (another
build of the gdpnet package, e.g. to measure before a change).
"""
import argparse
import json
import os
import struct
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
LIMIT_S = 4 * 3600


# --- inputs ------------------------------------------------------------------------------

def sparse_wav(path, seconds, rate, channels):
    """A 16-bit PCM WAV of ``seconds`` of silence: a header, then a sparse hole."""
    if os.path.exists(path):
        return path
    data = int(seconds * rate) * channels * 2
    head = b"RIFF" + struct.pack("<I", 36 + data) + b"WAVEfmt " + struct.pack(
        "<IHHIIHH", 16, 1, channels, rate, rate * channels * 2, channels * 2, 16) + b"data" + struct.pack("<I", data)
    with open(path, "wb") as f:
        f.write(head)
        f.truncate(len(head) + data)
    return path


def tone_wav(path, seconds, rate=16000):
    if os.path.exists(path):
        return path
    import wave

    t = np.arange(int(seconds * rate)) / rate
    x = 0.3 * (0.5 + 0.5 * np.sin(2 * np.pi * 3.0 * t)) * np.sin(2 * np.pi * 150.0 * t)
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes((x * 32767).astype("<i2").tobytes())
    return path


def audio(work, name):
    """name: 16k_mono_under, 16k_mono_over, 48k_stereo_under, 48k_stereo_over (4 h - 1 s and
    4 h + 1 s of silence), 16k_mono_<S>s (S seconds of silence), 10min (a tone)."""
    if name == "10min":
        return tone_wav(os.path.join(work, "tone_10min.wav"), 600)
    rates = {"16k_mono": (16000, 1), "48k_stereo": (48000, 2)}
    kind, side = name.rsplit("_", 1)
    rate, ch = rates[kind]
    if side.endswith("s") and side[:-1].isdigit():  # e.g. 16k_mono_3600s: that many seconds
        seconds = int(side[:-1])
    else:
        seconds = LIMIT_S - 1 if side == "under" else LIMIT_S + 1
    return sparse_wav(os.path.join(work, f"{name}.wav"), seconds, rate, ch)


def subdivide(v, f):
    """One midpoint subdivision of a triangle mesh: (V + E, 4F)."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    mid = (v[uniq[:, 0]] + v[uniq[:, 1]]) / 2
    m = inv.reshape(3, -1).T + len(v)  # (F, 3): midpoints of edges 01, 12, 20
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    nf = np.concatenate([np.stack([a, m[:, 0], m[:, 2]], 1), np.stack([m[:, 0], b, m[:, 1]], 1),
                         np.stack([m[:, 2], m[:, 1], c], 1), m])
    return np.concatenate([v, mid]).astype(np.float32), nf.astype(np.int32)


def big_model(work):
    """(model path, mesh path) of the 100k-vertex model and its template."""
    import gdpnet

    path, mesh = os.path.join(work, "m100k.safetensors"), os.path.join(work, "t100k.ply")
    if os.path.exists(path) and os.path.exists(mesh):
        return path, mesh
    sys.path.insert(0, os.path.join(REPO, "blender_tests"))
    from make_fixtures import random_motion_model

    rng = np.random.default_rng(0)
    n = 100_000
    template = rng.normal(0, 0.1, (n, 3)).astype(np.float32)
    faces = np.arange(n - n % 3, dtype=np.int32).reshape(-1, 3)
    model = random_motion_model(template, [f"id{i}" for i in range(4)], frames=64, epochs=1)
    model.save(path)
    gdpnet.write_mesh(mesh, template, faces)
    return path, mesh


def character(work):
    import gdpnet

    mesh = os.path.join(work, "head_79k.ply")
    if not os.path.exists(mesh):
        h = gdpnet.demo_head()
        v, f = subdivide(*subdivide(h["vertices"], h["faces"]))
        gdpnet.write_mesh(mesh, v, f)
    return mesh


# --- children ------------------------------------------------------------------------------

def child_python(case, work):
    import gdpnet
    from gdpnet import bake, cli

    kind, _, arg = case.partition(":")
    if kind == "make":  # the inputs of the 100k cases, made apart from the cases measured
        model, mesh = big_model(work)
        return {"model": model, "mesh": mesh, "character": character(work), "audio": audio(work, "10min")}
    if kind == "decode":
        samples, rate = gdpnet._native.decode_audio(audio(work, arg))
        return {"samples": int(samples.shape[0]), "rate": int(rate)}
    if kind == "features":
        w = gdpnet.audio_features(audio(work, arg), fps=60.0)
        return {"windows": list(w.shape), "windows_mib": round(w.nbytes / 2**20, 1)}
    if kind == "plan":  # the bake's plan: read, predict, resample (no Blender), ready model, demo head
        head = gdpnet.demo_head()["vertices"]
        p = bake.plan_bake(None, head, audio=audio(work, arg), scene_fps=24.0, mode="basis")
        return {"scene_frames": p.num_frames, "model_frames": p.model_frames,
                "coefficients_mib": round(p.coefficients.nbytes / 2**20, 1)}
    if kind == "predict":  # the command: predict:<audio>:<fps>[:100k]
        name, fps, *big = arg.split(":")
        out = os.path.join(work, "predict_out.npy")
        if big:
            model, mesh = big_model(work)
        else:
            model = None
            mesh = os.path.join(work, "demo_head.ply")
            h = gdpnet.demo_head()
            gdpnet.write_mesh(mesh, h["vertices"], h["faces"])
        argv = ["predict", "--audio", audio(work, name), "--template", mesh, "--out", out, "--fps", fps]
        if model:
            argv += ["--model", model]
        import contextlib
        import io

        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            rc = cli.main(argv)
        size = os.path.getsize(out) if os.path.exists(out) else 0
        if os.path.exists(out):
            os.unlink(out)
        lines = [ln for ln in err.getvalue().replace("\r", "\n").splitlines() if "error" in ln or "failed" in ln]
        if rc != 0:
            raise ValueError(lines[-1] if lines else f"exit {rc}")
        return {"output_gib": round(size / 2**30, 2)}
    raise SystemExit(f"unknown case {case}")


def child_blender(case, work):
    """blender_bake:<audio>[:100k|:retarget]: the headless command's own run()."""
    sys.path.insert(0, os.path.join(REPO, "addon"))
    from gdpnet_blender import headless

    _, arg = case.split(":", 1)
    name, *what = arg.split(":")
    out = os.path.join(work, "bake_out.blend")
    args = ["--audio", audio(work, name), "--out", out, "--fps", "24", "--quiet"]
    if what and what[0] == "100k":
        model, mesh = big_model(work)
        args += ["--model", model, "--mesh", mesh]
    elif what and what[0] == "retarget":
        args += ["--mesh", character(work), "--retarget", "rig"]
    else:
        args += ["--demo-head"]
    msgs = []
    t0 = time.perf_counter()
    rc = headless.run(headless.build_parser().parse_args(args), msgs.append, msgs.append)
    size = os.path.getsize(out) if os.path.exists(out) else 0
    if os.path.exists(out):
        os.unlink(out)
    return {"exit": rc, "blend_mib": round(size / 2**20, 1), "log": [m[-200:] for m in msgs][-2:],
            "bake_seconds": round(time.perf_counter() - t0, 1)}


def run_child(case, work, package):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(([package] if package else []) + [REPO])
    env.setdefault("OMP_NUM_THREADS", "2")
    # Debian's Blender runs on the system Python: its folder first, as the Blender tests do
    env["PATH"] = os.pathsep.join(["/usr/bin", env.get("PATH", "")])
    me = os.path.abspath(__file__)
    if case.startswith("blender"):
        cmd = ["blender", "-b", "--factory-startup", "--python-exit-code", "1", "-P", me, "--",
               "--child", case, "--work", work]
    else:
        cmd = [sys.executable, me, "--child", case, "--work", work]
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
    out, err = p.communicate()
    seconds = time.perf_counter() - t0
    line = next((ln for ln in reversed(out.splitlines()) if ln.startswith("RESULT ")), None)
    res = json.loads(line[7:]) if line else {"ok": False, "message": (err.strip().splitlines() or ["?"])[-1][-300:]}
    res.update(case=case, seconds=round(seconds, 1))
    return res


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    p = argparse.ArgumentParser(prog="bench_memory.py")
    p.add_argument("--work", default="/tmp/gdpnet_bench_memory")
    p.add_argument("--cases", default="decode:16k_mono_under,decode:16k_mono_over,decode:48k_stereo_under,"
                                      "decode:48k_stereo_over,plan:16k_mono_under,predict:16k_mono_under:60,"
                                      "predict:10min:6:100k,predict:10min:12:100k,blender_bake:10min:100k")
    p.add_argument("--package", help="folder put first on the children's PYTHONPATH")
    p.add_argument("--child", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    os.makedirs(a.work, exist_ok=True)
    if a.child:
        import resource

        t0 = time.perf_counter()
        try:
            res = (child_blender if a.child.startswith("blender") else child_python)(a.child, a.work)
            res = dict(ok=True, **res)
        except ValueError as exc:  # a refusal: FormatError, BakeError
            res = {"ok": False, "message": str(exc)}
        res["child_seconds"] = round(time.perf_counter() - t0, 1)
        res["peak_rss_mib"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
        print("RESULT " + json.dumps(res), flush=True)
        return 0
    cases = [c for c in a.cases.split(",") if c]
    if any("100k" in c or "retarget" in c or "10min" in c for c in cases):
        cases.insert(0, "make")
    for case in cases:
        print(json.dumps(run_child(case, a.work, a.package)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
