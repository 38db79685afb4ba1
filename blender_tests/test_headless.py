"""The headless and batch commands, run as subprocesses (driver: /usr/bin/python3).

    PYTHONPATH=. /usr/bin/python3 blender_tests/test_headless.py --fixtures DIR [--blender blender]
    PYTHONPATH=. /usr/bin/python3 blender_tests/test_headless.py --fixtures DIR --bpy-python VENV/bin/python

The command runs in the Blender program (``blender -b [scene.blend] -P scripts/bake.py -- ...``)
or, with --bpy-python, in a Python with the bpy module (``python scripts/bake.py -- ...``,
the scene to start from given by ``--scene``). Checks exit codes, messages (no tracebacks
for refused inputs), the files written, and that a saved .blend reopened where neither
gdpnet nor the add-on can be imported still animates exactly as predicted.
"""
import argparse
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import traceback

import numpy as np

import gdpnet
from gdpnet import bake as core

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
BAKE = os.path.join(REPO, "scripts", "bake.py")


def run_script(script, args, blend=None, repo_on_path=True, timeout=240):
    """Runs ``script -- args`` in Blender (opening ``blend`` first) or, with --bpy-python,
    in that Python (``blend`` then goes to the script's own option, see the callers)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if repo_on_path:
        env["PYTHONPATH"] = REPO
    if ARGS.bpy_python:
        # no --factory-startup in the module: a user folder of its own keeps it factory-fresh
        env["BLENDER_USER_RESOURCES"] = USER_RESOURCES
        cmd = [ARGS.bpy_python, script, "--", *args]
    else:
        cmd = [ARGS.blender, "-b", "--factory-startup", *([blend] if blend else []), "--python-exit-code", "1",
               "-P", script, "--", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)


def bake_cmd(*args, scene=None, **kw):
    """The headless command; ``scene``: the .blend to start from (Blender: opened on its
    command line, as documented; the bpy module: ``--scene``)."""
    if scene and ARGS.bpy_python:
        return run_script(BAKE, ["--scene", scene, *args], **kw)
    return run_script(BAKE, list(args), blend=scene, **kw)


def check(cond, msg, r=None):
    if not cond:
        tail = f"\n--- stdout\n{r.stdout[-3000:]}\n--- stderr\n{r.stderr[-3000:]}" if r is not None else ""
        raise AssertionError(msg + tail)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    check(head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG")
    return struct.unpack(">II", head[16:24])


def expected(audio, rate, template, style="mean"):
    """The prediction resampled to ``rate``; style "mean" (the command's default): equal weights."""
    model = gdpnet.Model.load(FX("head.safetensors"))
    if isinstance(style, str) and style == "mean":
        style = np.full(len(model.identity_names), 1.0 / len(model.identity_names), np.float32)
    v = model.predict(gdpnet.audio_features(audio, fps=model.fps), template, style=style)
    return core.resample(v, model.fps, rate)


def check_saved(blend, obj, ref, start, tmp):
    exp = os.path.join(tmp, "expected.npy")
    np.save(exp, ref)
    args = ["--object", obj, "--expected", exp, "--start", str(start)]
    if ARGS.bpy_python:
        args = ["--blend", blend] + args
    r = run_script(os.path.join(HERE, "check_saved.py"), args, blend=blend, repo_on_path=False)
    check(r.returncode == 0 and "check_saved:" in r.stdout, f"reopened {blend} does not animate", r)


def what_blender():
    """The version and Alembic support of the Blender that runs the command."""
    with tempfile.TemporaryDirectory(prefix="gdpnet_probe_") as tmp:
        probe = os.path.join(tmp, "probe.py")
        with open(probe, "w") as f:
            f.write("import bpy, json\nprint('PROBE' + json.dumps({'version': bpy.app.version_string, "
                    "'alembic': bool(bpy.app.build_options.alembic)}))\n")
        r = run_script(probe, [], repo_on_path=False)
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("PROBE")), None)
    check(r.returncode == 0 and line is not None, "cannot start Blender", r)
    return json.loads(line[5:])


def test_single_clip_with_preview_and_reopen(tmp):
    out, png = os.path.join(tmp, "one.blend"), os.path.join(tmp, "one.png")
    r = bake_cmd("--model", FX("head.safetensors"), "--audio", FX("speech.wav"), "--mesh", FX("head.ply"),
                 "--out", out, "--style", "bob", "--fps", "25", "--start-frame", "12", "--preview", png,
                 "--preview-frames", "4", "--preview-size", "48", "--alembic", os.path.join(tmp, "x.abc"))
    check(r.returncode == 0, "single bake failed", r)
    check(os.path.isfile(out) and f"{out}: " in r.stdout and "from frame 12" in r.stdout, "no .blend / summary", r)
    check(png_size(png) == (96, 96), f"contact sheet of 2 x 2 frames of 48 px: {png_size(png)}")
    abc = os.path.join(tmp, "x.abc")
    if BUILD["alembic"]:
        with open(abc, "rb") as f:
            check(f.read(5) == b"Ogawa", f"{abc} is not an Alembic (Ogawa) archive", r)
        check("Alembic skipped" not in r.stderr, "Alembic skipped by a Blender that has it", r)
    else:
        check("Alembic skipped" in r.stderr and not os.path.exists(abc), "no Alembic warning", r)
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


def test_a_scene_never_runs_its_own_python(tmp):
    """--scene opens a .blend without running its scripts, even where the preferences allow
    it: the same file, opened as Blender does by default with them allowed, runs its payload."""
    helper = os.path.join(HERE, "untrusted_scene.py")
    scene, marker = os.path.join(tmp, "untrusted.blend"), os.path.join(tmp, "payload_ran")
    r = run_script(helper, ["make", scene, marker])
    check(r.returncode == 0 and os.path.isfile(scene), "could not make the scene", r)
    r = run_script(helper, ["open", scene])
    check(r.returncode == 0 and os.path.isfile(marker), "the payload does not run when scripts are allowed", r)
    os.remove(marker)
    out = os.path.join(tmp, "from_untrusted.blend")
    r = run_script(helper, ["bake", "--scene", scene, "--model", FX("head.safetensors"), "--audio", FX("short1.wav"),
                            "--mesh", FX("head.ply"), "--out", out])
    check(r.returncode == 0 and os.path.isfile(out), "the bake from the scene failed", r)
    check(not os.path.exists(marker), "the scene's Python ran during the bake", r)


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


def _blends_outside(tmp, outs):
    """.blend files under tmp that are not directly in one of the folders ``outs``."""
    found = []
    for root, _, files in os.walk(os.fsencode(tmp)):
        for f in files:
            if f.endswith(b".blend") and os.path.normpath(root) not in {os.fsencode(os.path.normpath(o)) for o in outs}:
                found.append(os.path.join(root, f))
    return found


def test_batch_of_twenty_with_a_bad_clip_and_untrusted_names(tmp):
    # 20 clips with a damaged one in the middle, plus file names with a newline, a byte
    # that is not UTF-8 and 240 characters: the damaged and the non-UTF-8 one fail alone,
    # each with its message; every other clip is written, with a safe name, into --out only
    clips = os.path.join(tmp, "clips")
    os.makedirs(clips)
    for i in range(20):
        path = os.path.join(clips, f"clip_{i:02d}.wav")
        if i == 10:
            with open(path, "wb") as f:
                f.write(b"RIFF\x10\x00\x00\x00WAVEjunk" + b"\x00" * 64)
        else:
            os.symlink(FX("short1.wav" if i % 2 else "short2.wav"), path)
    os.symlink(FX("short1.wav"), os.path.join(clips, "new\nline.wav"))
    os.symlink(FX("short2.wav"), os.path.join(clips, "x" * 240 + ".wav"))
    os.symlink(FX("short1.wav"), os.path.join(os.fsencode(clips), b"caf\xe9.wav"))
    out = os.path.join(tmp, "out")
    r = bake_cmd("--model", FX("head.safetensors"), "--batch-dir", clips, "--demo-head", "--out", out, timeout=300)
    check(r.returncode == 1, "a batch with failed clips must exit 1", r)
    check("clip_10.wav failed: " in r.stderr and "clip_10.wav: " in r.stderr, "the damaged clip's message", r)
    check("caf\\xe9.wav failed: audio file 'caf\\xe9.wav': the file name is not valid UTF-8" in r.stderr,
          "the non-UTF-8 name's message", r)
    check("2 of 23 clips failed" in r.stderr and "Traceback" not in r.stderr, "batch summary", r)
    written = sorted(os.listdir(out))
    want = sorted([f"clip_{i:02d}.blend" for i in range(20) if i != 10] + ["new_line.blend"])
    check(len(written) == 21 and all(w.endswith(".blend") for w in written), f"outputs {written}", r)
    check(set(want) <= set(written), f"outputs {written} miss some of {want}", r)
    long = [w for w in written if w.startswith("x" * 100)]
    check(len(long) == 1 and len(long[0].encode()) <= 255 and "~" in long[0], f"long name {long}", r)
    # one clip of the batch reopened: it animates as predicted
    check_saved(os.path.join(out, "clip_11.blend"), "demo_head",
                expected(FX("short1.wav"), 24.0, gdpnet.demo_head()["vertices"]), 1, tmp)

    # a --list with paths that leave its folder, absolute paths, colliding names, a NUL
    # byte and a non-UTF-8 name: outputs only in --out, the last two refused alone
    lists = os.path.join(tmp, "lists")
    os.makedirs(os.path.join(lists, "sub"))
    os.symlink(FX("short2.wav"), os.path.join(lists, "sub", "short1.wav"))
    with open(os.path.join(lists, "clips.txt"), "wb") as f:
        f.write(b"../clips/clip_00.wav\n" + os.fsencode(FX("short1.wav")) + b"\nsub/short1.wav\n"
                b"../clips/../clips/clip_01.wav\r\n" + b"bad\x00name.wav\n../clips/caf\xe9.wav\n")
    out2 = os.path.join(tmp, "listed")
    r = bake_cmd("--model", FX("head.safetensors"), "--list", os.path.join(lists, "clips.txt"), "--demo-head",
                 "--out", out2, "--no-sound")
    check(r.returncode == 1 and "2 of 6 clips failed" in r.stderr and "Traceback" not in r.stderr, "list batch", r)
    check("the path holds a NUL byte" in r.stderr and "bad\\x00name.wav" in r.stderr, "NUL message", r)
    check(sorted(os.listdir(out2)) == ["clip_00.blend", "clip_01.blend", "short1.blend", "short1_wav.blend"],
          f"list outputs {sorted(os.listdir(out2))}", r)
    check(not _blends_outside(tmp, [out, out2]), f"written outside --out: {_blends_outside(tmp, [out, out2])}", r)


PIPELINE = """\
import sys
sys.path.insert(0, {addon!r})
import bpy
import gdpnet_blender

args = sys.argv[sys.argv.index("--") + 1:]
model, audio, out = args
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.context.scene.render.fps = 30
gdpnet = gdpnet_blender._deps.gdpnet()
head = gdpnet.demo_head()
me = bpy.data.meshes.new("face")
me.from_pydata(head["vertices"].tolist(), [], head["faces"].tolist())
obj = bpy.data.objects.new("face", me)
bpy.context.scene.collection.objects.link(obj)
gdpnet_blender.register()  # left registered on purpose: the process must still exit cleanly
rec = gdpnet_blender.bake(obj, model=model, audio=audio, style="carol", start_frame=5, mode="per-frame")
bpy.ops.wm.save_as_mainfile(filepath=out)
print("PIPELINE", rec["frames"], rec["start_frame"])
"""


def test_scripting_api_in_a_pipeline_script(tmp):
    # the scripting call as a pipeline makes it: a script of its own (in the bpy module: a
    # plain Python process), the add-on registered and never unregistered
    script, out = os.path.join(tmp, "pipeline.py"), os.path.join(tmp, "pipeline.blend")
    with open(script, "w") as f:
        f.write(PIPELINE.format(addon=os.path.join(REPO, "addon")))
    r = run_script(script, [FX("head.safetensors"), FX("speech.wav"), out], timeout=120)
    ref = expected(FX("speech.wav"), 30.0, gdpnet.demo_head()["vertices"], "carol")
    check(r.returncode == 0 and f"PIPELINE {len(ref)} 5" in r.stdout, "the pipeline script failed", r)
    check_saved(out, "face", ref, 5, tmp)


def test_bake_saved_by_an_older_blender_plays_and_rebakes(tmp):
    # a .blend baked by the older Blender (--from-blender, e.g. 3.4 with its flat Actions)
    # opened by this one (4.4+: converted to a layered Action): it plays, and a re-bake
    # replaces the old bake entirely
    old, new = os.path.join(tmp, "old.blend"), os.path.join(tmp, "new.blend")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = REPO
    r = subprocess.run([ARGS.from_blender, "-b", "--factory-startup", "--python-exit-code", "1", "-P", BAKE, "--",
                        "--model", FX("head.safetensors"), "--audio", FX("short1.wav"), "--mesh", FX("head.ply"),
                        "--out", old, "--mode", "per-frame", "--fps", "25", "--start-frame", "3"],
                       capture_output=True, text=True, env=env, timeout=240)
    check(r.returncode == 0, f"the bake in {ARGS.from_blender} failed", r)
    head, _ = gdpnet.read_mesh(FX("head.ply"))
    check_saved(old, "head", expected(FX("short1.wav"), 25.0, head), 3, tmp)
    r = bake_cmd("--model", FX("head.safetensors"), "--audio", FX("speech.wav"), "--object", "head", "--out", new,
                 "--style", "carol", scene=old)
    # the scene's start, fitted to the first bake, is where the re-bake starts by default
    check(r.returncode == 0 and "(basis, 25 fps) from frame 3" in r.stdout, "re-bake of the older file failed", r)
    check_saved(new, "head", expected(FX("speech.wav"), 25.0, head, "carol"), 3, tmp)


def _spoken(folder, name, text):
    """espeak-ng's rendering of ``text``: (NAME.wav, NAME.phonemes.json) in ``folder``."""
    import wave

    from gdpnet import phonemes

    utt = gdpnet.synthesize(text)
    wav = os.path.join(folder, name + ".wav")
    with wave.open(wav, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(utt["sample_rate"]))
        w.writeframes(np.round(np.clip(np.asarray(utt["samples"]), -1, 1) * 32767).astype("<i2").tobytes())
    timing = os.path.join(folder, name + ".phonemes.json")
    phonemes.write_phonemes(timing, utt, text=text)
    return wav, timing


def test_lip_seal_from_a_timing_file_and_beside_each_clip(tmp):
    """--seal FILE: the saved .blend animates exactly as the sealed plan (its seal key
    included); --seal auto in a batch: each clip's <name>.phonemes.json, a clip without one
    baked unsealed with a warning; seal options that cannot apply are refused."""
    wav, timing = _spoken(tmp, "bob", "Bob may buy a warm loaf of bread.")
    out = os.path.join(tmp, "sealed.blend")
    from gdpnet import lipseal

    n = len(lipseal.read_timing(timing).holds)
    r = bake_cmd("--demo-head", "--audio", wav, "--seal", timing, "--fps", "30", "--out", out)
    check(n >= 5 and r.returncode == 0 and f"lip seal over {n} bilabials" in r.stdout, "a sealed bake", r)
    head = gdpnet.demo_head()["vertices"]
    plan = core.plan_bake(None, head, audio=wav, scene_fps=30.0, seal=timing)
    plain = core.plan_bake(None, head, audio=wav, scene_fps=30.0)
    check(not np.allclose(plan.frame_vertices(), plain.frame_vertices()), "the seal changes nothing")
    check_saved(out, "demo_head", plan.frame_vertices(), 1, tmp)
    clips = os.path.join(tmp, "clips")
    os.makedirs(clips)
    _spoken(clips, "a", "Mum bought a map.")
    os.symlink(FX("short1.wav"), os.path.join(clips, "b.wav"))
    batch = os.path.join(tmp, "batch")
    r = bake_cmd("--demo-head", "--batch-dir", clips, "--seal", "auto", "--out", batch, "--no-sound")
    check(r.returncode == 0 and sorted(os.listdir(batch)) == ["a.blend", "b.blend"], "a sealed batch", r)
    check("lip seal over" in r.stdout and "b.wav: no <name>.phonemes.json or <name>.alignment.json beside it; "
          "baked without the lip seal" in r.stderr, "--seal auto's sidecars and warning", r)
    never = os.path.join(tmp, "never.blend")
    for extra, message in ((["--audio", wav, "--seal", os.path.join(tmp, "none.json"), "--out", never],
                            "lip seal: phoneme timing file"),
                           (["--audio", wav, "--seal", timing, "--transcript", "bob", "--out", never], "not both"),
                           (["--audio", wav, FX("short1.wav"), "--seal", timing, "--out", batch],
                            "in a batch use --seal auto"),
                           (["--audio", wav, "--seal", FX("head.ply"), "--out", never], "head.ply"),
                           (["--audio", wav, "--transcript", "Bob may buy a warm loaf of bread.", "--out", never],
                            "lip seal: aligning the transcript needs PyPI's pocketsphinx")):
        r = bake_cmd("--demo-head", *extra)
        check(r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr,
              f"{extra}: expected exit 2 with {message!r}", r)
    check(not os.path.exists(never), "a refused bake wrote its output")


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
    for scene, message in ((os.path.join(tmp, "gone.blend"), "gone.blend does not exist"),
                           (FX("head.ply"), "head.ply cannot be opened as a .blend file")):
        r = bake_cmd("--scene", scene, *base[:2], "--model", FX("head.safetensors"), "--mesh", FX("head.ply"),
                     "--out", out)
        check(r.returncode == 2 and f"gdpnet bake: error: --scene {scene}" in r.stderr and message in r.stderr
              and "Traceback" not in r.stderr, f"--scene {scene}: expected exit 2 with {message!r}", r)
    ready_out = os.path.join(tmp, "ready.blend")
    r = bake_cmd("--audio", FX("speech.wav"), "--mesh", FX("head.ply"), "--out", ready_out)
    check(r.returncode == 0 and os.path.isfile(ready_out), "without --model the ready model bakes", r)
    check(not os.path.exists(out), "a refused bake wrote its output")


def main():
    tests = [(n, f) for n, f in globals().items() if n.startswith("test_") and callable(f)
             and (not ARGS.only or ARGS.only in n)]
    if not ARGS.from_blender:
        print("SKIP test_bake_saved_by_an_older_blender_plays_and_rebakes (no --from-blender)")
        tests = [(n, f) for n, f in tests if n != "test_bake_saved_by_an_older_blender_plays_and_rebakes"]
    failed = 0
    for name, fn in tests:
        with tempfile.TemporaryDirectory(prefix="gdpnet_headless_") as tmp:
            t0 = time.perf_counter()
            try:
                fn(tmp)
                print(f"PASS {name} ({time.perf_counter() - t0:.1f} s)", flush=True)
            except Exception:  # noqa: BLE001 - report each failure, then fail the run
                failed += 1
                print(f"FAIL {name}\n{traceback.format_exc()}", flush=True)
    print(json.dumps({"tests": len(tests), "failed": failed}))
    return 1 if failed else 0


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("--fixtures", required=True)
    p.add_argument("--blender", default="blender", help="the Blender program to run the command in")
    p.add_argument("--bpy-python", help="run the command in this Python (with the bpy module) instead")
    p.add_argument("--from-blender", metavar="BLENDER",
                   help="an older Blender program: reopen and re-bake a .blend it baked")
    p.add_argument("--only", metavar="TEXT", help="run only the tests whose name holds TEXT")
    ARGS = p.parse_args()
    USER_RESOURCES = tempfile.mkdtemp(prefix="gdpnet_bpy_user_")

    def FX(name):
        path = os.path.join(ARGS.fixtures, name)
        if not os.path.exists(path):
            raise FileNotFoundError(f"fixture {path} is missing: run make_fixtures.py")
        return path

    try:
        BUILD = what_blender()
        print(f"test_headless: Blender {BUILD['version']} ({'bpy module' if ARGS.bpy_python else 'program'}), "
              f"Alembic {'yes' if BUILD['alembic'] else 'no'}", flush=True)
        rc = main()
    finally:
        shutil.rmtree(USER_RESOURCES, ignore_errors=True)
    sys.exit(rc)
