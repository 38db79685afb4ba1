"""The headless and batch commands, run as Blender subprocesses (driver: /usr/bin/python3).

    PYTHONPATH=. /usr/bin/python3 blender_tests/test_headless.py --fixtures DIR [--blender blender]

Checks exit codes, messages (no tracebacks for refused inputs), the files written, and
that a saved .blend reopened with --factory-startup, where neither gdpnet nor the add-on
can be imported, still animates exactly as predicted.
"""
import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile
import traceback

import numpy as np

import gdpnet
from gdpnet import bake as core

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
BAKE = os.path.join(REPO, "scripts", "bake.py")


def blender(args, env_extra=None, repo_on_path=True, timeout=240):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if repo_on_path:
        env["PYTHONPATH"] = REPO
    env.update(env_extra or {})
    return subprocess.run([ARGS.blender, "-b", "--factory-startup", *args], capture_output=True, text=True,
                          env=env, timeout=timeout)


def bake_cmd(*args, scene=None, **kw):
    pre = [scene] if scene else []
    return blender(pre + ["--python-exit-code", "1", "-P", BAKE, "--", *args], **kw)


def check(cond, msg, r=None):
    if not cond:
        tail = f"\n--- stdout\n{r.stdout[-3000:]}\n--- stderr\n{r.stderr[-3000:]}" if r is not None else ""
        raise AssertionError(msg + tail)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    check(head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG")
    return struct.unpack(">II", head[16:24])


def expected(audio, rate, template, style=None):
    model = gdpnet.Model.load(FX("head.safetensors"))
    v = model.predict(gdpnet.audio_features(audio, fps=model.fps), template, style=style)
    return core.resample(v, model.fps, rate)


def check_saved(blend, obj, ref, start, tmp):
    exp = os.path.join(tmp, "expected.npy")
    np.save(exp, ref)
    r = blender([blend, "--python-exit-code", "1", "-P", os.path.join(HERE, "check_saved.py"), "--",
                 "--object", obj, "--expected", exp, "--start", str(start)], repo_on_path=False)
    check(r.returncode == 0 and "check_saved:" in r.stdout, f"reopened {blend} does not animate", r)


def test_single_clip_with_preview_and_reopen(tmp):
    out, png = os.path.join(tmp, "one.blend"), os.path.join(tmp, "one.png")
    r = bake_cmd("--model", FX("head.safetensors"), "--audio", FX("speech.wav"), "--mesh", FX("head.ply"),
                 "--out", out, "--style", "bob", "--fps", "25", "--start-frame", "12", "--preview", png,
                 "--preview-frames", "4", "--preview-size", "48", "--alembic", os.path.join(tmp, "x.abc"))
    check(r.returncode == 0, "single bake failed", r)
    check(os.path.isfile(out) and f"{out}: " in r.stdout and "from frame 12" in r.stdout, "no .blend / summary", r)
    check(png_size(png) == (96, 96), f"contact sheet of 2 x 2 frames of 48 px: {png_size(png)}")
    check("Alembic skipped" in r.stderr, "no Alembic warning", r)
    head, _ = gdpnet.read_mesh(FX("head.ply"))
    check_saved(out, "head", expected(FX("speech.wav"), 25.0, head, "bob"), 12, tmp)


def test_per_frame_at_ntsc_rate_onto_an_object_of_a_blend(tmp):
    # the .blend of the previous test holds the object "head" with a bake: bake onto it again
    first = os.path.join(tmp, "scene.blend")
    r = bake_cmd("--model", FX("head.safetensors"), "--audio", FX("short1.wav"), "--mesh", FX("head.ply"),
                 "--out", first)
    check(r.returncode == 0, "setup bake failed", r)
    out = os.path.join(tmp, "ntsc.blend")
    r = bake_cmd("--model", FX("head.safetensors"), "--audio", FX("speech.wav"), "--object", "head",
                 "--out", out, "--mode", "per-frame", "--fps", "30000/1001", "--style", "alice=1,carol=1",
                 scene=first)
    check(r.returncode == 0 and "per-frame, 29.97 fps" in r.stdout, "per-frame bake failed", r)
    head, _ = gdpnet.read_mesh(FX("head.ply"))
    check_saved(out, "head", expected(FX("speech.wav"), 30000 / 1001, head, [0.5, 0, 0.5]), 1, tmp)


def test_batch_dir_and_list(tmp):
    clips = os.path.join(tmp, "clips")
    os.makedirs(clips)
    for name in ("short1.wav", "short2.wav", "ds.npy"):
        os.symlink(FX(name), os.path.join(clips, name))
    out = os.path.join(tmp, "batch")
    r = bake_cmd("--model", FX("head.safetensors"), "--batch-dir", clips, "--demo-head", "--out", out,
                 "--preview", os.path.join(tmp, "previews"), "--preview-frames", "1", "--preview-size", "32")
    check(r.returncode == 1, "a batch with a refused clip must exit 1", r)
    check(sorted(os.listdir(out)) == ["short1.blend", "short2.blend"], f"batch outputs {os.listdir(out)}", r)
    check(sorted(os.listdir(os.path.join(tmp, "previews"))) == ["short1.png", "short2.png"], "previews", r)
    check("ds.npy failed: ds.npy holds 'deepspeech' (29 features)" in r.stderr and "1 of 3 clips failed"
          in r.stderr and "Traceback" not in r.stderr, "batch failure message", r)
    lst = os.path.join(tmp, "clips.txt")
    with open(lst, "w") as f:
        f.write(f"# two clips\n{FX('short2.wav')}\nclips/short1.wav\n")
    out2 = os.path.join(tmp, "listed")
    r = bake_cmd("--model", FX("head.safetensors"), "--list", lst, "--demo-head", "--out", out2, "--mode",
                 "per-frame", "--fps", "50", "--no-sound")
    check(r.returncode == 0 and sorted(os.listdir(out2)) == ["short1.blend", "short2.blend"], "list batch", r)
    head = gdpnet.demo_head()["vertices"]
    check_saved(os.path.join(out2, "short1.blend"), "demo_head", expected(FX("short1.wav"), 50.0, head), 1, tmp)


def test_refused_inputs_exit_2_with_the_message(tmp):
    out = os.path.join(tmp, "never.blend")
    base = ["--audio", FX("speech.wav"), "--out", out]
    cases = [
        (["--model", os.path.join(tmp, "no.safetensors"), "--mesh", FX("head.ply")], "no.safetensors does not exist"),
        (["--model", FX("truncated.safetensors"), "--mesh", FX("head.ply")], "truncated.safetensors"),
        (["--model", FX("head.safetensors"), "--mesh", FX("small.ply")],
         "the mesh has 4 vertices but the model expects 4961"),
        (["--model", FX("head.safetensors"), "--object", "Nobody"], "object 'Nobody' does not exist"),
        (["--model", FX("head.safetensors"), "--mesh", FX("head.ply"), "--style", "dave"], "'dave'"),
        (["--model", FX("head.safetensors"), "--mesh", FX("head.ply"), "--fps", "fast"], "frame rate 'fast'"),
    ]
    for extra, message in cases:
        r = bake_cmd(*extra, *base)
        check(r.returncode == 2 and f"gdpnet bake: error: " in r.stderr and message in r.stderr
              and "Traceback" not in r.stderr, f"{extra}: expected exit 2 with {message!r}", r)
    r = bake_cmd("--model", FX("head.safetensors"), "--audio", FX("speech.wav"), "--mesh", FX("head.ply"),
                 "--out", os.path.join(tmp, "not_a_blend.png"))
    check(r.returncode == 2 and "ending in .blend" in r.stderr, "--out must be a .blend", r)
    r = bake_cmd("--model", FX("head.safetensors"), "--mesh", FX("head.ply"), "--out", out)
    check(r.returncode == 2 and "no input" in r.stderr, "no input", r)
    r = bake_cmd("--audio", FX("speech.wav"), "--mesh", FX("head.ply"), "--out", out)
    check(r.returncode == 2 and "--model" in r.stderr, "argparse: --model is required", r)
    check(not os.path.exists(out), "a refused bake wrote its output")


def main():
    tests = [(n, f) for n, f in globals().items() if n.startswith("test_") and callable(f)]
    failed = 0
    for name, fn in tests:
        with tempfile.TemporaryDirectory(prefix="gdpnet_headless_") as tmp:
            try:
                fn(tmp)
                print(f"PASS {name}", flush=True)
            except Exception:  # noqa: BLE001 - report each failure, then fail the run
                failed += 1
                print(f"FAIL {name}\n{traceback.format_exc()}", flush=True)
    print(json.dumps({"tests": len(tests), "failed": failed}))
    return 1 if failed else 0


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("--fixtures", required=True)
    p.add_argument("--blender", default="blender")
    ARGS = p.parse_args()

    def FX(name):
        path = os.path.join(ARGS.fixtures, name)
        if not os.path.exists(path):
            raise FileNotFoundError(f"fixture {path} is missing: run make_fixtures.py")
        return path

    sys.exit(main())
