"""Shared pieces of the Blender tests (imported inside Blender, or in a Python with bpy).

Each test script runs either in Blender,
``blender -b --factory-startup --python-exit-code 1 -P script -- --fixtures DIR [...]``,
or in a Python where ``import bpy`` works (PyPI's bpy, scripts/bpy_envs.sh),
``python script [--] --fixtures DIR [...]`` (see CMakeLists.txt); DIR is written by
make_fixtures.py. ``main`` runs the script's ``test_*`` functions, each on a fresh empty
scene, prints one line per test and exits 1 if any failed. Version differences of the
Blender API go through the add-on's own helpers (gdpnet_blender._compat, ``compat`` here).
"""
import argparse
import json
import os
import sys
import traceback

import bpy
import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if os.path.join(REPO, "addon") not in sys.path:
    sys.path.insert(0, os.path.join(REPO, "addon"))

import gdpnet  # noqa: E402  (PYTHONPATH=<repo>, set by CTest)
import gdpnet_blender  # noqa: E402
from mesh_eval import evaluated  # noqa: E402,F401  (the tests call h.evaluated)
from gdpnet import bake as core  # noqa: E402
from gdpnet_blender import _compat as compat  # noqa: E402

TOL = 1e-5  # metres: docs/spec.md §6, every integer frame
RATES = [(24, 1.0), (25, 1.0), (30, 1.001), (30, 1.0), (50, 1.0), (60, 1.0)]


def script_args():
    """The script's arguments: after ``--`` (Blender: required; a plain Python: optional)."""
    if "--" in sys.argv:
        return sys.argv[sys.argv.index("--") + 1:]
    return [] if bpy.app.binary_path else sys.argv[1:]


def describe():
    """Which Blender runs the tests: 'Blender 4.5.1 (bpy module)' or '... (program)'."""
    return f"Blender {bpy.app.version_string} ({'program' if bpy.app.binary_path else 'bpy module'})"


def parse_args(extra=None):
    argv = script_args()
    p = argparse.ArgumentParser()
    p.add_argument("--fixtures", required=True)
    for args, kw in (extra or []):
        p.add_argument(*args, **kw)
    return p.parse_args(argv)


class Fixtures:
    def __init__(self, folder):
        self.dir = folder
        self.model = self.path("head.safetensors")
        self.speech = self.path("speech.wav")

    def path(self, name):
        p = os.path.join(self.dir, name)
        if not os.path.exists(p):
            raise FileNotFoundError(f"fixture {p} is missing: run make_fixtures.py")
        return p


def empty_scene(fps=24, fps_base=1.0):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, fps_base
    return scene


def mesh_object(name, verts, faces, scene=None):
    scene = scene or bpy.context.scene
    me = bpy.data.meshes.new(name)
    me.from_pydata(np.asarray(verts).tolist(), [], np.asarray(faces).tolist())
    me.update()
    obj = bpy.data.objects.new(name, me)
    scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    return obj


def demo_head(name="head"):
    head = gdpnet.demo_head()
    return mesh_object(name, head["vertices"], head["faces"])


def mean_style(model):
    """(S,) equal weights over the model's identities: the mean style, the bake's default."""
    return np.full(len(model.identity_names), 1.0 / len(model.identity_names), np.float32)


def expected(model_path, template, rate, style="mean", audio=None, features=None):
    """The native prediction (gdpnet.Model.predict at the model's frames), linearly
    interpolated to the scene frames j / rate: (J, N, 3) float64. ``style`` as
    Model.predict takes it, or "mean" (the default): equal weights."""
    model = gdpnet.Model.load(model_path)
    if isinstance(style, str) and style == "mean":
        style = mean_style(model)
    feats = gdpnet.audio_features(audio, fps=model.fps) if audio else np.load(features)
    v = model.predict(feats, template, style=style).astype(np.float64)
    n = core.scene_frame_count(len(v), model.fps, rate)
    t = np.arange(n) / rate * model.fps  # in model frames
    lo = np.minimum(np.floor(t).astype(int), len(v) - 1)
    hi = np.minimum(lo + 1, len(v) - 1)
    w = np.clip(t - lo, 0, 1)[:, None, None]
    return v[lo] + w * (v[hi] - v[lo])


def max_error(obj, ref, start):
    """Largest |evaluated - ref| over every baked frame, and the frame where it is."""
    errs = [float(np.abs(evaluated(obj, start + j) - ref[j]).max()) for j in range(len(ref))]
    j = int(np.argmax(errs))
    return errs[j], start + j


def key_data(kb):
    co = np.empty(len(kb.data) * 3, np.float32)
    kb.data.foreach_get("co", co)
    return co


def _fcurves(action):
    out = []
    for fc in compat.fcurves(action):
        co = np.empty(len(fc.keyframe_points) * 2, np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out.append((fc.data_path, fc.array_index, co.tobytes()))
    return out


def _slot(user):
    """The identifier of the action slot an AnimData or NLA strip uses (None: no slots)."""
    slot = getattr(user, "action_slot", None)
    return slot.identifier if slot is not None else None


def snapshot(ignore_prefix=None, frame=1):
    """Everything a bake may touch, in comparable form, at ``frame`` (animated values).
    ``ignore_prefix`` leaves out what carries that name prefix (to compare the user's data
    around a bake)."""
    bpy.context.scene.frame_set(frame)
    def keep(name):
        return ignore_prefix is None or not name.startswith(ignore_prefix)

    s = {"actions": {}, "objects": {}, "strips": [], "scenes": {}}
    for a in bpy.data.actions:
        if keep(a.name):
            s["actions"][a.name] = (compat.id_types(a), _fcurves(a), a.users)
    for o in bpy.data.objects:
        d = {"action": o.animation_data.action.name if o.animation_data and o.animation_data.action else None}
        if o.animation_data is not None and hasattr(o.animation_data, "action_slot"):
            slot = o.animation_data.action_slot
            d["slot"] = slot.identifier if slot is not None else None
        if o.type == "MESH":
            co = np.empty(len(o.data.vertices) * 3, np.float32)
            o.data.vertices.foreach_get("co", co)
            d["mesh"] = co.tobytes()
            key = o.data.shape_keys
            if key is not None:
                d["keys"] = [(kb.name, key_data(kb).tobytes(), kb.value, kb.slider_min, kb.slider_max,
                              kb.relative_key.name, kb.mute, kb.vertex_group)
                             for kb in key.key_blocks if keep(kb.name)]
                d["reference"] = key.reference_key.name
                ad = key.animation_data
                if ad is not None:
                    d["key_action"] = ad.action.name if ad.action else None
                    d["key_slot"] = _slot(ad)
                    d["key_tracks"] = [(t.name, t.mute, [(st.name, st.action.name if st.action else None,
                                                          _slot(st), st.frame_start, st.frame_end)
                                                         for st in t.strips])
                                       for t in ad.nla_tracks if keep(t.name)]
            else:
                d["keys"] = None
        s["objects"][o.name] = d
    for sc in bpy.data.scenes:
        s["scenes"][sc.name] = (sc.frame_start, sc.frame_end, sc.render.fps, sc.render.fps_base)
        se = sc.sequence_editor
        if se is not None:
            s["strips"] += [(sc.name, st.name, st.channel, st.frame_start, getattr(st, "sound", None)
                             and st.sound.filepath) for st in compat.strips_all(sc) if keep(st.name)]
    return s


def _diff(a, b, where):
    if type(a) is not type(b):
        return where
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                return f"{where}[{k!r}] (only {'before' if k in a else 'after'})"
            d = _diff(a[k], b[k], f"{where}[{k!r}]")
            if d:
                return d
        return None
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return f"{where} (length {len(a)} -> {len(b)})"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _diff(x, y, f"{where}[{i}]")
            if d:
                return d
        return None
    return None if a == b else where


def assert_same(a, b, what):
    """Raises naming the first place where two snapshots differ."""
    d = _diff(a, b, "scene")
    if d:
        raise AssertionError(f"{what}: {d} changed")


def raises(exc_type, fn, *args, match=None, **kw):
    """Calls fn and returns the exception it must raise (of exc_type, message containing match)."""
    try:
        fn(*args, **kw)
    except exc_type as exc:
        if match is not None and match not in str(exc):
            raise AssertionError(f"message {str(exc)!r} does not contain {match!r}") from exc
        return exc
    raise AssertionError(f"{getattr(fn, '__name__', fn)} did not raise {exc_type.__name__}")


def check(cond, msg):
    if not cond:
        raise AssertionError(msg)


def main(namespace):
    tests = [(n, f) for n, f in namespace.items() if n.startswith("test_") and callable(f)]
    failed = 0
    for name, fn in tests:
        empty_scene()
        try:
            fn()
            print(f"PASS {name}", flush=True)
        except Exception:  # noqa: BLE001 - report every failing test, then fail the run
            failed += 1
            print(f"FAIL {name}\n{traceback.format_exc()}", flush=True)
    print(json.dumps({"tests": len(tests), "failed": failed, "blender": describe()}))
    sys.exit(1 if failed or not tests else 0)
