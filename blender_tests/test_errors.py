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
        ("missing timing file", head, dict(audio=FX.speech, seal=os.path.join(TMP, "gone.phonemes.json")),
         "lip seal: phoneme timing file"),
        ("not a timing file", head, dict(audio=FX.speech, seal=FX.path("head.ply")), "head.ply"),
        ("empty transcript", head, dict(audio=FX.speech, transcript="  "), "lip seal: the transcript is empty"),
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
            s.seal = "FILE" if "seal" in kw else "TRANSCRIPT" if "transcript" in kw else "OFF"
            s.seal_path, s.transcript = kw.get("seal", ""), kw.get("transcript", "")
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


def test_the_panel_bakes_with_the_lip_seal():
    """Lip Seal > Timing File: the bake adds the key gdpnet:seal and records the seal; an
    empty timing path is refused by name; Clear removes the seal key with the rest."""
    import json

    h.gdpnet_blender.register()
    try:
        head, _ = _scene()
        timing = os.path.join(TMP, "speech.phonemes.json")
        with open(timing, "w") as f:
            json.dump({"text": "", "seconds": 1.0, "phonemes": [
                {"phoneme": "a", "start": 0.1, "stressed": False}, {"phoneme": "m", "start": 0.3, "stressed": False},
                {"phoneme": "a", "start": 0.4, "stressed": False}, {"phoneme": "p", "start": 0.6, "stressed": False},
                {"phoneme": "a", "start": 0.65, "stressed": False}]}, f)
        bpy.context.view_layer.objects.active = head
        s = bpy.context.scene.gdpnet
        s.model_path, s.source, s.audio_path, s.seal, s.seal_path = FX.model, "AUDIO", FX.speech, "FILE", ""
        h.raises(RuntimeError, bpy.ops.gdpnet.bake, match="no phoneme timing file given")
        s.seal_path = timing
        bpy.ops.gdpnet.bake()
        rec = h.gdpnet_blender.record(head)
        h.check(rec["lip_seal"]["bilabials"] == 2 and rec["lip_seal"]["source"] == "phonemes speech.phonemes.json",
                f"the record's lip seal {rec.get('lip_seal')}")
        h.check("gdpnet:seal" in head.data.shape_keys.key_blocks, "no gdpnet:seal key")
        bpy.ops.gdpnet.clear()
        key = head.data.shape_keys  # None: the bake made the Basis too, and Clear removed it
        h.check(key is None or not any(k.name.startswith("gdpnet:") for k in key.key_blocks),
                "Clear left a bake key")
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
