"""The artist's data around a bake: re-bake, Clear, cancel, the operators.

The user's own shape keys (with real data), their action on the shape keys, their action
on the object, their NLA track, their sound strip and the Basis must come out of any
bake, re-bake and Clear exactly as they went in.

    blender -b --factory-startup --python-exit-code 1 -P blender_tests/test_ownership.py -- --fixtures DIR
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402

import harness as h  # noqa: E402

bpy = h.bpy
FX = h.Fixtures(h.parse_args().fixtures)
SMILE_AT = {10: 0.0, 30: 1.0, 60: 0.25}  # the user's keyframes on their "smile" key


BLINK = 0.4  # the user's (unanimated) value of their "blink" key


def _user_scene():
    """A head with Basis + two user keys, a user action on the keys and on the object,
    a user NLA track and (where Blender has audio) a user sound strip. From Blender 4.4
    on, keying the object puts its slot into the Action of the shape keys (one Action,
    two slots); before, each has its own Action."""
    scene = bpy.context.scene
    obj = h.demo_head()
    rng = np.random.default_rng(7)
    obj.shape_key_add(name="Basis", from_mix=False)
    rest = h.key_data(obj.data.shape_keys.key_blocks["Basis"])
    for name in ("smile", "blink"):
        kb = obj.shape_key_add(name=name, from_mix=False)
        kb.data.foreach_set("co", rest + rng.normal(0, 2e-3, rest.shape).astype(np.float32))
        kb.slider_max = 2.0
        kb.value = BLINK if name == "blink" else 0.0  # new keys start at 1.0 in 5.0, 0.0 before
    key = obj.data.shape_keys
    smile = key.key_blocks["smile"]
    for f, v in SMILE_AT.items():
        smile.value = v
        smile.keyframe_insert("value", frame=f)
    key.animation_data.action.name = "user shape keys"
    # a muted user NLA track with its own action on the blink key
    blink_action, slot = h.compat.new_action("user blink", "KEY", key.name)
    fc = h.compat.new_fcurve(h.compat.fcurve_owner(blink_action, slot), 'key_blocks["blink"].value')
    fc.keyframe_points.insert(1, 0.5)
    track = key.animation_data.nla_tracks.new()
    track.name = "user track"
    h.compat.nla_strip(track, "user strip", 1, blink_action, slot)
    track.mute = True
    for f, x in ((1, 0.0), (40, 0.3)):
        obj.location.x = x
        obj.keyframe_insert("location", index=0, frame=f)
    obj.animation_data.action.name = "user object"
    scene.sequence_editor_create()
    if h.compat.has_audio():
        h.compat.strips(scene).new_sound("user music", FX.path("short1.wav"), 1, 1)
    return obj


def _smile(frame):
    key = bpy.data.shape_keys[0]
    return h.compat.assigned_fcurves(key.animation_data)[0].evaluate(frame)


def _check_prediction(obj, rec, style="mean"):
    """Evaluated mesh == prediction (in ``style``, default the mean style, as the bake's)
    + the user's animated smile key + their blink key at its value (their blink track is
    muted), at every frame."""
    key = obj.data.shape_keys
    rest = h.key_data(key.key_blocks["Basis"]).reshape(-1, 3)
    smile = h.key_data(key.key_blocks["smile"]).reshape(-1, 3) - rest
    blink = h.key_data(key.key_blocks["blink"]).reshape(-1, 3) - rest
    ref = h.expected(FX.model, rest, bpy.context.scene.render.fps / bpy.context.scene.render.fps_base,
                     style=style, audio=FX.speech)
    worst = 0.0
    for j in range(0, len(ref), 3):
        f = rec["start_frame"] + j
        want = ref[j] + min(max(_smile(f), 0.0), 2.0) * smile + BLINK * blink
        worst = max(worst, float(np.abs(h.evaluated(obj, f) - want).max()))
    h.check(worst <= h.TOL, f"max error {worst:.3g} m with the user's keys animated")


def _ours():
    """Every name the add-on could have left behind."""
    names = [kb.name for k in bpy.data.shape_keys for kb in k.key_blocks if kb.name.startswith("gdpnet:")]
    names += [a.name for a in bpy.data.actions if a.name.startswith("gdpnet:")]
    names += [t.name for k in bpy.data.shape_keys if k.animation_data for t in k.animation_data.nla_tracks
              if t.name.startswith("gdpnet:")]
    names += [s.name for sc in bpy.data.scenes if sc.sequence_editor
              for s in h.compat.strips_all(sc) if s.name.startswith("gdpnet:")]
    return names


def test_bake_rebake_clear_keep_the_users_data():
    obj = _user_scene()
    before = h.snapshot()
    rec = h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, start_frame=10, style="bob")
    h.assert_same(before, h.snapshot(ignore_prefix="gdpnet:"), "after the bake")
    _check_prediction(obj, rec, style="bob")
    strips = [s for s in h.compat.strips_all(bpy.context.scene) if s.name.startswith("gdpnet:")]
    if h.compat.has_audio():
        music = h.compat.strips_all(bpy.context.scene)["user music"]
        h.check(len(strips) == 1 and strips[0].frame_start == 10 and strips[0].channel != music.channel,
                f"sound strip {[(s.name, s.frame_start, s.channel) for s in strips]}")
    else:  # a Blender without audio: no strip, and the record says why
        h.check(strips == [] and any("without audio" in w for w in rec["warnings"]), f"{rec['warnings']}")
    # re-bake in the other mode at another frame: the first bake is gone entirely
    rec2 = h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, start_frame=20, mode="per-frame")
    h.assert_same(before, h.snapshot(ignore_prefix="gdpnet:"), "after the re-bake")
    keys = [kb.name for kb in obj.data.shape_keys.key_blocks if kb.name.startswith("gdpnet:")]
    h.check(keys == rec2["keys"] and keys[0] == "gdpnet:frame 20", f"keys after the re-bake: {keys[:3]}...")
    strip = ["gdpnet:audio"] if h.compat.has_audio() else []
    h.check(sorted(_ours()) == sorted(keys + ["gdpnet:head", "gdpnet:bake"] + strip),
            f"left-overs: {sorted(set(_ours()) - set(keys))}")
    strips = [s for s in h.compat.strips_all(bpy.context.scene) if s.name.startswith("gdpnet:")]
    h.check([s.frame_start for s in strips] == ([20] if strip else []), "the old sound strip must be replaced")
    _check_prediction(obj, rec2)
    # and back to basis mode: the plain names come back (no ".001")
    rec3 = h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, start_frame=10, style="bob")
    h.check(rec3["keys"][:2] == ["gdpnet:offset", "gdpnet:c00"], f"names {rec3['keys'][:2]}")
    _check_prediction(obj, rec3, style="bob")
    h.check(h.gdpnet_blender.clear(obj) is True, "clear found no bake")
    h.check(_ours() == [], f"left after Clear: {_ours()}")
    h.assert_same(before, h.snapshot(), "after Clear")
    h.check(h.gdpnet_blender.clear(obj) is False, "a second clear finds nothing")


def test_basis_made_by_the_bake_goes_with_clear():
    obj = h.demo_head()
    before = h.snapshot()
    h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, mode="per-frame", add_sound=False)
    h.check(obj.data.shape_keys.reference_key.name == "Basis", "no Basis made")
    rest = h.key_data(obj.data.shape_keys.reference_key).reshape(-1, 3)
    h.check(np.array_equal(rest, h.gdpnet.demo_head()["vertices"]), "the Basis is not the rest shape")
    h.gdpnet_blender.clear(obj)
    h.check(obj.data.shape_keys is None, "the Basis made by the bake is still there")
    h.assert_same(before, h.snapshot(), "after Clear")


def test_cancel_and_failure_leave_the_previous_bake():
    obj = _user_scene()
    h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, start_frame=10)
    before = h.snapshot()
    for mode in ("basis", "per-frame"):
        # cancel at the first poll (before or in the prediction), once keys are written,
        # and at the last poll (all F-curves written)
        for when in ("first", "keys", "last"):
            seen = [0.0]

            def progress(f):
                seen[0] = f

            def cancel():
                f = seen[0]
                return when == "first" or (when == "keys" and 0.8 < f < 1.0) or (when == "last" and f >= 1.0)

            h.raises(h.gdpnet.Cancelled, h.gdpnet_blender.bake, obj, FX.model, audio=FX.speech,
                     start_frame=30, mode=mode, progress=progress, cancel=cancel)
            h.assert_same(before, h.snapshot(), f"after cancelling a {mode} bake at the {when} poll")

    # a failure while writing rolls back as well: when the NLA strip cannot be made (keys,
    # action and track exist by then) and when the sound strip cannot be made (the last step)
    def boom(*a, **k):
        raise RuntimeError("this step fails today")

    points = [(h.compat, "nla_strip")]
    if h.compat.has_audio():
        points.append((h.gdpnet_blender.baking, "_free_channel"))
    for module, name in points:
        original = getattr(module, name)
        setattr(module, name, boom)
        try:
            h.raises(RuntimeError, h.gdpnet_blender.bake, obj, FX.model, audio=FX.speech, start_frame=30,
                     match="fails today")
        finally:
            setattr(module, name, original)
        h.assert_same(before, h.snapshot(), f"after a bake that failed in {name}")


def test_operators_use_the_panel_settings():
    h.gdpnet_blender.register()
    try:
        obj = _user_scene()
        before = h.snapshot()
        s = bpy.context.scene.gdpnet
        s.model_path = FX.model
        h.check([w.name for w in s.style_weights] == ["alice", "bob", "carol"], "style weights not listed")
        s.audio_path = FX.speech
        s.style = "__MIX__"
        s.style_weights["bob"].weight = 0.0
        s.mode, s.start_frame, s.fit_range = "PER_FRAME", 5, False
        h.check(bpy.ops.gdpnet.bake() == {"FINISHED"}, "bake operator")
        rec = h.gdpnet_blender.record(obj)
        h.check(rec["mode"] == "per-frame" and rec["start_frame"] == 5, f"record {rec}")
        h.check(rec["style"] == {"alice": 0.5, "carol": 0.5}, f"style {rec['style']}")
        _check_prediction(obj, rec, style=[0.5, 0.0, 0.5])
        h.check(bpy.ops.gdpnet.clear() == {"FINISHED"}, "clear operator")
        h.assert_same(before, h.snapshot(), "after the operators")
        # with no window, invoking runs execute() (headless scripts may use INVOKE_DEFAULT)
        h.check(bpy.ops.gdpnet.bake("INVOKE_DEFAULT") == {"FINISHED"}, "invoke without a window")
        h.check(h.gdpnet_blender.record(obj)["start_frame"] == 5, "invoked bake")
    finally:
        h.gdpnet_blender.unregister()


def _is_mean(style):
    return sorted(style) == ["alice", "bob", "carol"] and all(abs(w - 1 / 3) < 1e-6 for w in style.values())


def test_default_style_is_the_mean():
    """No style given is the mean style (equal weights over the identities): in the
    scripting call, the panel's Style menu and its Mix weights, and the Bake operator."""
    obj = h.demo_head()
    frames = (1, 10, 30)
    rec = h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, start_frame=1, add_sound=False)
    h.check(_is_mean(rec["style"]), f"style of a bake with no style: {rec['style']}")
    default = [h.evaluated(obj, f) for f in frames]
    ref = h.expected(FX.model, h.gdpnet.demo_head()["vertices"], 24.0, style="mean", audio=FX.speech)
    err, at = h.max_error(obj, ref, 1)
    h.check(err <= h.TOL, f"no style: max error {err:.3g} m at frame {at} against the mean style")
    first = h.expected(FX.model, h.gdpnet.demo_head()["vertices"], 24.0, style=0, audio=FX.speech)
    h.check(np.abs(first - ref).max() > 1e-4, "the first identity and the mean hardly differ: the test would "
                                              "not see the wrong default")
    h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, start_frame=1, add_sound=False, style="mean")
    for f, co in zip(frames, default):
        h.check(np.array_equal(h.evaluated(obj, f), co), f"frame {f}: no style and style='mean' differ")
    h.gdpnet_blender.clear(obj)
    h.gdpnet_blender.register()
    try:
        s = bpy.context.scene.gdpnet
        s.model_path, s.audio_path, s.start_frame, s.add_sound = FX.model, FX.speech, 1, False
        h.check(s.style == "__MEAN__", f"the panel's style starts at {s.style!r}")
        h.check([w.weight for w in s.style_weights] == [1.0, 1.0, 1.0], "the Mix does not start as the mean")
        h.check(bpy.ops.gdpnet.bake() == {"FINISHED"}, "bake operator")
        h.check(_is_mean(h.gdpnet_blender.record(obj)["style"]), "the operator's default style")
        for f, co in zip(frames, default):
            h.check(np.array_equal(h.evaluated(obj, f), co), f"frame {f}: the operator's default differs")
    finally:
        h.gdpnet_blender.unregister()


class _Layout:
    """Stands in for bpy.types.UILayout: records what the panel draws and checks that every
    property it shows exists."""

    def __init__(self, log):
        self.log = log

    def prop(self, data, name, **kw):
        h.check(hasattr(data, name), f"the panel draws a missing property '{name}'")
        self.log.append(("prop", name, kw.get("text")))

    def label(self, text="", **kw):
        self.log.append(("label", text))

    def operator(self, idname, **kw):
        h.check(hasattr(bpy.ops.gdpnet, idname.split(".")[1]), f"no operator {idname}")
        self.log.append(("operator", idname))

    def row(self, **kw):
        return self

    column = box = row


def test_panel_draws_each_state():
    h.gdpnet_blender.register()
    try:
        panel = h.gdpnet_blender.ui.GDPNET_PT_panel
        obj = h.demo_head()
        s = bpy.context.scene.gdpnet

        def draw():
            log = []
            panel.draw(type("P", (), {"layout": _Layout(log)})(), bpy.context)
            return log

        log = draw()  # no model chosen: the shipped ready model
        h.check(("label", "Ready model (trained on the demo head)") in log, f"no ready-model line: {log}")
        h.check(any(e[0] == "prop" and e[1] == "target" for e in log), f"no Target menu: {log}")
        s.model_path = os.path.join(FX.dir, "no such model.safetensors")
        h.check(any(e[0] == "label" and "does not exist" in e[1] for e in draw()), "no hint for a missing model")
        s.model_path = FX.model
        s.style = "__MIX__"
        log = draw()
        h.check(("label", "4961 vertices, 60 fps, gdpnet-logmel40-v1") in log, f"model line: {log}")
        h.check([e for e in log if e[0] == "prop" and e[2] in ("alice", "bob", "carol")], "mix weights")
        h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, start_frame=3)
        h.check(any(e[0] == "label" and e[1].startswith("Baked: 45 frames") for e in draw()), "bake line")
        s.model_path = FX.path("corrupt.safetensors")
        h.check(any(e[0] == "label" and "header is not valid JSON" in e[1] for e in draw()), "model error")
    finally:
        h.gdpnet_blender.unregister()


h.main(globals())
