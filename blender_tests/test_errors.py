"""Refused inputs: each is refused with its message, through the scripting call and the
Bake operator, before anything changes (a previous bake stays as it was).

    blender -b --factory-startup --python-exit-code 1 -P blender_tests/test_errors.py -- --fixtures DIR
"""
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness as h  # noqa: E402

bpy = h.bpy
FX = h.Fixtures(h.parse_args().fixtures)
TMP = tempfile.mkdtemp(prefix="gdpnet_errors_")
with open(os.path.join(TMP, "noise.wav"), "wb") as _f:
    _f.write(b"RIFF\x10\x00\x00\x00WAVEjunkjunkjunk")


def _cases():
    """(name, object to bake onto, bake keywords, expected message part)."""
    head = bpy.data.objects["head"]
    small = bpy.data.objects["small"]
    missing = os.path.join(TMP, "missing.safetensors")
    return [
        ("wrong topology", small, dict(audio=FX.speech), "the mesh has 4 vertices but the model expects 4961"),
        ("missing model", head, dict(model=missing, audio=FX.speech), f"model file {missing} does not exist"),
        ("missing audio", head, dict(audio=os.path.join(TMP, "gone.wav")), "gone.wav does not exist"),
        ("missing features", head, dict(features=os.path.join(TMP, "gone.npy")), "gone.npy does not exist"),
        ("truncated model", head, dict(model=FX.path("truncated.safetensors"), audio=FX.speech),
         "truncated.safetensors"),
        ("corrupt model", head, dict(model=FX.path("corrupt.safetensors"), audio=FX.speech),
         "header is not valid JSON"),
        ("wrong feature type", head, dict(features=FX.path("ds.npy")),
         "ds.npy holds 'deepspeech' (29 features) but the model expects 'gdpnet-logmel40-v1' (40 features)"),
        ("not audio", head, dict(audio=os.path.join(TMP, "noise.wav")), "noise.wav"),
        ("unknown style", head, dict(audio=FX.speech, style="dave"), "'dave'"),
        ("unknown mode", head, dict(audio=FX.speech, mode="sideways"),
         "bake mode 'sideways' is not one of basis, per-frame"),
        ("not a mesh", bpy.data.objects["camera"], dict(audio=FX.speech), "not a mesh"),
    ]


def _scene():
    head = h.demo_head()
    small = h.mesh_object("small", *h.gdpnet.read_mesh(FX.path("small.ply")))
    small.shape_key_add(name="Basis")
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    bpy.context.scene.collection.objects.link(cam)
    # a previous bake that a refused re-bake must leave alone
    h.gdpnet_blender.bake(head, FX.model, audio=FX.speech, start_frame=4, style="alice")
    return head, small


def test_scripting_call_refuses_with_messages():
    _scene()
    before = h.snapshot()
    for name, obj, kw, message in _cases():
        kw = dict(kw)
        model = kw.pop("model", FX.model)
        h.raises(h.core.BakeError, h.gdpnet_blender.bake, obj, model, match=message, **kw)
        h.assert_same(before, h.snapshot(), f"after the refused '{name}'")


def test_operator_refuses_with_messages():
    h.gdpnet_blender.register()
    try:
        head, _ = _scene()
        before = h.snapshot()
        s = bpy.context.scene.gdpnet
        for name, obj, kw, message in _cases():
            if obj.type != "MESH":
                continue  # the operator's poll() already refuses it
            bpy.context.view_layer.objects.active = obj
            s.model_path = kw.get("model", FX.model)
            s.source = "FEATURES" if "features" in kw else "AUDIO"
            s.audio_path, s.features_path = kw.get("audio", ""), kw.get("features", "")
            if "style" in kw or "mode" in kw:
                continue  # the panel offers only the model's styles and the known modes
            # an operator that reports an error raises RuntimeError when called from Python
            h.raises(RuntimeError, bpy.ops.gdpnet.bake, match=message)
            h.assert_same(before, h.snapshot(), f"after the refused '{name}' (operator)")
        # edit mode is refused too
        bpy.context.view_layer.objects.active = head
        head.select_set(True)
        bpy.ops.object.mode_set(mode="EDIT")
        h.raises(h.core.BakeError, h.gdpnet_blender.bake, head, FX.model, audio=FX.speech, match="Edit Mode")
        bpy.ops.object.mode_set(mode="OBJECT")
        h.assert_same(before, h.snapshot(), "after the refused bake in Edit Mode")
    finally:
        h.gdpnet_blender.unregister()


def test_a_damaged_bake_record_reads_as_none():
    """A record that is not a JSON object, or JSON nested past Python's recursion limit (a
    hostile .blend), reads as no record instead of raising."""
    head, _ = _scene()
    key = head.data.shape_keys
    from gdpnet_blender import baking
    for text in ("[" * 100000 + "]" * 100000, "[1, 2]", "{not json", "7"):
        key[baking.RECORD] = text
        h.check(h.gdpnet_blender.record(head) is None, f"the record {text[:12]!r}... did not read as None")


try:
    h.main(globals())
finally:
    shutil.rmtree(TMP, ignore_errors=True)
