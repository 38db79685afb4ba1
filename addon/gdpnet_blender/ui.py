"""The add-on's thin bpy layer: settings, the Bake and Clear operators, the sidebar panel."""
from __future__ import annotations

import os

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from . import baking
from ._deps import core, gdpnet, retargeting

MIX = "__MIX__"
NONE = "__NONE__"
MEAN = "__MEAN__"
# Item numbers of the Style menu: identity i is i and Mix is the number of identities (what
# a saved .blend holds for them); Mean, the default, and the no-model item have their own.
MEAN_NUMBER = 1 << 16

# --- model information for the panel (cached by path, size and mtime) --------------------

_info_cache = {}
_enum_items = []  # Blender needs the strings of dynamic enum items kept alive


def _abspath(path):
    return os.path.normpath(bpy.path.abspath(path)) if path else ""


def _model_path(path):
    """The model file the panel uses: the chosen one, or the shipped ready model ('' when
    it is missing)."""
    if path:
        return _abspath(path)
    try:
        return gdpnet().ready_model_path()
    except (ImportError, ValueError, OSError):
        return ""


def model_info(path):
    """{'names', 'vertices', 'fps', 'feature_type'} of a model file (empty: the ready model),
    or {'error': message}."""
    ready = not path
    path = _model_path(path)
    if not path:
        return {"error": "choose a model file (the ready model is not built)" if ready else "choose a model file"}
    try:
        st = os.stat(path)
        stamp = (st.st_size, st.st_mtime_ns)
    except OSError:
        return {"error": f"model file {path} does not exist"}
    hit = _info_cache.get(path)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    try:
        m = core().load_model(path)
        info = {"names": list(m.identity_names), "vertices": m.num_vertices, "fps": m.fps,
                "feature_type": m.feature_type, "coeffs": m.config.num_coeffs, "ready": ready}
    except (ImportError, ValueError) as exc:  # BakeError is a ValueError
        info = {"error": str(exc)}
    _info_cache[path] = (stamp, info)
    return info


def _style_items(self, context):
    names = model_info(self.model_path).get("names", [])
    if names:
        items = [(MEAN, "Mean", "equal weights over the model's speaking styles (the default)", "",
                  MEAN_NUMBER)]
        items += [(n, n, f"speaking style of {n}", "", i) for i, n in enumerate(names)]
        items.append((MIX, "Mix", "a weighted mix of the model's speaking styles", "", len(names)))
    else:
        items = [(NONE, "(no model)", "load a model file to choose a style", "", MEAN_NUMBER)]
    _enum_items[:] = items
    return _enum_items


def _model_changed(self, context):
    names = model_info(self.model_path).get("names", [])
    old = {w.name: w.weight for w in self.style_weights}
    self.style_weights.clear()
    for n in names:
        w = self.style_weights.add()
        w.name = n
        w.weight = old.get(n, 0.0 if old else 1.0)  # a new model's mix starts as the mean


def _mode_id(mode):
    """The Mode menu's identifier of a bake mode: "per-frame" -> "PER_FRAME"."""
    return mode.upper().replace("-", "_")


# The Mode menu: one item per writer of baking.WRITERS, in its order (Basis keys first).
MODE_ITEMS = [(_mode_id(m), w.label, w.description) for m, w in baking.WRITERS.items()]
MODES = {_mode_id(m): m for m in baking.WRITERS}


TARGET_ITEMS = (
    ("AUTO", "Auto", "the model's topology when the vertex count matches, else the mesh's own shape keys, "
                     "else a mouth rig built on the mesh"),
    ("TOPOLOGY", "Model Topology", "the mesh has the model's topology: bake its vertices"),
    ("KEYS", "Own Shape Keys", "drive the mesh's own shape keys (ARKit, visemes, ...)"),
    ("RIG", "Build Mouth Rig", "build the mouth rig's six keys (jaw, round, protrude, spread, close, tuck) "
                               "on the mesh and drive them"))
PRESET_ITEMS = (
    ("AUTO", "Auto", "the preset whose names the mesh's keys match"),
    ("ARKIT", "ARKit", "ARKit's 52 blendshape names (jawOpen, mouthClose, mouthFunnel, ...)"),
    ("VISEMES", "Visemes", "the 15 common visemes: sil PP FF TH DD kk CH SS nn RR aa E ih oh ou"),
    ("PRESTON_BLAIR", "Preston Blair", "AI E O U etc FV L MBP WQ rest"),
    ("TICKED", "Ticked Keys", "the keys ticked in the list below"))


class GDPNET_PG_key_tick(bpy.types.PropertyGroup):
    name: StringProperty(name="Key")
    use: BoolProperty(name="Use", default=True, description="drive this shape key")


class GDPNET_PG_style_weight(bpy.types.PropertyGroup):
    name: StringProperty(name="Identity")
    weight: FloatProperty(name="Weight", min=0.0, soft_max=1.0, default=0.0)


class GDPNET_PG_settings(bpy.types.PropertyGroup):
    model_path: StringProperty(name="Model", subtype="FILE_PATH", update=_model_changed,
                               description="GDPnet model file (.safetensors)")
    source: EnumProperty(name="Input", items=(
        ("AUDIO", "Audio", "an audio file (WAV, FLAC, OGG); native features are computed from it"),
        ("FEATURES", "Features", "a feature file: .npy windows or VOCA's DeepSpeech .pkl")),
        default="AUDIO")
    audio_path: StringProperty(name="Audio", subtype="FILE_PATH", description="WAV, FLAC or OGG file")
    features_path: StringProperty(name="Features", subtype="FILE_PATH",
                                  description=".npy windows (F, 16, D) or processed_audio_deepspeech.pkl")
    subject: StringProperty(name="Subject", description="subject in a .pkl file (empty: the only one)")
    sentence: StringProperty(name="Sentence", description="sentence in a .pkl file (empty: the only one)")
    style: EnumProperty(name="Style", items=_style_items, default=MEAN_NUMBER,
                        description="speaking style: Mean (equal weights), one of the model's identities "
                                    "or a Mix (default: mean)")
    style_weights: CollectionProperty(type=GDPNET_PG_style_weight)
    target: EnumProperty(name="Target", items=TARGET_ITEMS, default="AUTO",
                         description="what the bake drives (docs/retarget.md)")
    mode: EnumProperty(name="Mode", items=MODE_ITEMS, default=_mode_id("basis"))
    key_preset: EnumProperty(name="Keys", items=PRESET_ITEMS, default="AUTO",
                             description="which of the mesh's shape keys the bake drives")
    key_ticks: CollectionProperty(type=GDPNET_PG_key_tick)
    strength: FloatProperty(name="Strength", default=1.0, min=0.0, max=3.0,
                            description="scale of the mouth motion (1: as predicted)")
    smoothing: FloatProperty(name="Smoothing", default=1.0, min=0.0, max=10.0,
                             description="temporal smoothing of the key weights, relative to the default")
    symmetric: BoolProperty(name="Symmetric", default=True,
                            description="left and right keys of a pair (_L/_R, Left/Right) share one weight")
    seal: EnumProperty(name="Lip Seal", default="OFF", items=(
        ("OFF", "Off", "the lips as the model predicts them"),
        ("FILE", "Timing File", "shut the lips over every /m b p/ of a phoneme or alignment file"),
        ("TRANSCRIPT", "Transcript", "shut the lips over every /m b p/ of the clip's words, aligned to "
                                     "the audio with pocketsphinx (needs pocketsphinx in Blender's Python)")),
        description="close the lips at the clip's bilabials, where their timing is known")
    seal_path: StringProperty(name="Timing", subtype="FILE_PATH",
                              description="phoneme file (gdpnet speak --phonemes) or alignment file "
                                          "(gdpnet align-real) of the clip")
    transcript: StringProperty(name="Words", description="the clip's words, as spoken")
    start_frame: IntProperty(name="Start Frame", default=1, description="frame where the audio starts")
    add_sound: BoolProperty(name="Add Sound Strip", default=True,
                            description="place the audio in the sequencer at the start frame")
    fit_range: BoolProperty(name="Fit Frame Range", default=True,
                            description="set the scene's frame range to the baked frames")


def bake_options(settings) -> dict:
    """The keyword arguments of baking.bake for the panel's settings."""
    if settings.style == MIX:
        style = {w.name: w.weight for w in settings.style_weights} or baking.MEAN_STYLE
    elif settings.style in (MEAN, NONE):
        style = baking.MEAN_STYLE
    else:
        style = settings.style
    audio = features = None
    if settings.source == "AUDIO":
        audio = _abspath(settings.audio_path)
    else:
        features = _abspath(settings.features_path)
    if settings.key_preset == "TICKED":
        keys = [t.name for t in settings.key_ticks if t.use]
    else:
        keys = settings.key_preset.lower().replace("_", "-")
    return dict(model=_abspath(settings.model_path) or None, audio=audio, features=features,
                subject=settings.subject or None, sentence=settings.sentence or None, style=style,
                mode=MODES[settings.mode], target=settings.target.lower(), keys=keys,
                strength=settings.strength, smoothing=settings.smoothing, symmetric=settings.symmetric,
                start_frame=settings.start_frame,
                seal=_abspath(settings.seal_path) if settings.seal == "FILE" else None,
                transcript=settings.transcript if settings.seal == "TRANSCRIPT" else None)


def _report_record(op, rec):
    for w in rec.get("warnings", []):
        op.report({"WARNING"}, w)
    op.report({"INFO"}, f"GDPnet: baked {rec['frames']} frames ({rec['mode']}) from frame "
                        f"{rec['start_frame']}")


class GDPNET_OT_bake(bpy.types.Operator):
    """Bake the lipsync predicted for the audio onto the active mesh as shape keys"""
    bl_idname = "gdpnet.bake"
    bl_label = "Bake Lipsync"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "MESH" and context.mode == "OBJECT"

    def _options(self, context):
        s = context.scene.gdpnet
        opts = bake_options(s)
        return opts, dict(add_sound=s.add_sound, fit_range=s.fit_range)

    def execute(self, context):
        """Runs the whole bake at once, baking.bake: prepare, then apply (headless too);
        progress on the window manager."""
        try:
            g = gdpnet()
        except ImportError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        opts, write = self._options(context)
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        try:
            rec = baking.bake(context.active_object, scene=context.scene, **opts, **write,
                              progress=lambda f: wm.progress_update(int(f * 1000)))
        except g.Cancelled:
            self.report({"WARNING"}, "GDPnet: bake cancelled")
            return {"CANCELLED"}
        except ValueError as exc:  # BakeError, FormatError: the message is for the user
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        _report_record(self, rec)
        return {"FINISHED"}

    # Interactive: the same prepare with its prediction in a thread
    # (baking.BackgroundPrediction), Esc cancels; the plan is written with baking.apply on
    # the main thread when the prediction is done.
    def invoke(self, context, event):
        if context.window is None:
            return self.execute(context)
        opts, self._write = self._options(context)
        try:
            self._g = gdpnet()
            self._job = baking.BackgroundPrediction(context.active_object, scene=context.scene, **opts)
        except (ImportError, ValueError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 1000)
        wm.modal_handler_add(self)
        context.workspace.status_text_set("GDPnet: predicting... (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC":
            job.cancel()  # polled by the prediction; honoured below if it has finished
        if not (job.finished and (event.type == "TIMER" or job.cancelled)):
            if event.type == "TIMER":
                context.window_manager.progress_update(int(800 * job.fraction))
            return {"RUNNING_MODAL"}
        self._finish(context)
        try:
            plan = job.plan()  # Esc before anything was written: nothing is written
        except self._g.Cancelled:
            self.report({"WARNING"}, "GDPnet: bake cancelled")
            return {"CANCELLED"}
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        except Exception as exc:  # noqa: BLE001 - reported to the user, not raised into Blender
            self.report({"ERROR"}, f"GDPnet: {type(exc).__name__}: {exc}")
            return {"CANCELLED"}
        obj = bpy.data.objects.get(job.object_name)
        scene = bpy.data.scenes.get(job.scene_name)
        try:
            if obj is None or scene is None:
                raise core().BakeError("the object or scene was removed during the bake")
            rec = baking.apply(obj, plan, scene=scene, **self._write)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        _report_record(self, rec)
        return {"FINISHED"}


class GDPNET_OT_list_keys(bpy.types.Operator):
    """List the active mesh's own shape keys to tick the ones the bake drives"""
    bl_idname = "gdpnet.list_keys"
    bl_label = "List Shape Keys"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "MESH"

    def execute(self, context):
        s = context.scene.gdpnet
        names = baking.own_keys(context.active_object)
        try:
            chosen = set(retargeting().match_keys(names, None)[0])
        except (ImportError, ValueError):
            chosen = set(names)
        old = {t.name: t.use for t in s.key_ticks}
        s.key_ticks.clear()
        for n in names:
            t = s.key_ticks.add()
            t.name = n
            t.use = old.get(n, n in chosen)
        s.key_preset = "TICKED"
        return {"FINISHED"}


class GDPNET_OT_clear(bpy.types.Operator):
    """Remove the GDPnet bake (its shape keys, action and sound strip) from the active mesh"""
    bl_idname = "gdpnet.clear"
    bl_label = "Clear Bake"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return baking.record(context.active_object) is not None and context.mode == "OBJECT"

    def execute(self, context):
        try:
            baking.clear(context.active_object, context.scene)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


class GDPNET_PT_panel(bpy.types.Panel):
    bl_label = "GDPnet Lipsync"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "GDPnet"

    def draw(self, context):
        layout = self.layout
        s = context.scene.gdpnet
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            layout.label(text="Select a mesh", icon="INFO")
        else:
            layout.label(text=f"{obj.name}: {len(obj.data.vertices)} vertices", icon="MESH_DATA")
        layout.prop(s, "model_path")
        info = model_info(s.model_path)
        if "error" in info:
            layout.label(text=info["error"], icon="ERROR")
        else:
            box = layout.box()
            if info.get("ready"):
                box.label(text="Ready model (trained on the demo head)", icon="CHECKMARK")
            box.label(text=f"{info['vertices']} vertices, {info['fps']:g} fps, {info['feature_type']}")
            if obj is not None and obj.type == "MESH" and len(obj.data.vertices) != info["vertices"] \
                    and s.target == "TOPOLOGY":
                box.label(text="the mesh's vertex count does not match: choose another target", icon="ERROR")
        layout.prop(s, "source", expand=True)
        if s.source == "AUDIO":
            layout.prop(s, "audio_path")
        else:
            layout.prop(s, "features_path")
            if s.features_path.lower().endswith(".pkl"):
                row = layout.row(align=True)
                row.prop(s, "subject")
                row.prop(s, "sentence")
        layout.prop(s, "style")
        if s.style == MIX:
            col = layout.column(align=True)
            for w in s.style_weights:
                col.prop(w, "weight", text=w.name, slider=True)
        layout.prop(s, "target")
        if s.target in ("TOPOLOGY", "AUTO"):
            layout.prop(s, "mode")
        if s.target in ("KEYS", "AUTO"):
            row = layout.row(align=True)
            row.prop(s, "key_preset")
            row.operator(GDPNET_OT_list_keys.bl_idname, text="", icon="FILE_REFRESH")
            if s.key_preset == "TICKED":
                col = layout.column(align=True)
                for t in s.key_ticks:
                    col.prop(t, "use", text=t.name)
        if s.target != "TOPOLOGY":
            col = layout.column(align=True)
            col.prop(s, "strength", slider=True)
            col.prop(s, "smoothing")
            col.prop(s, "symmetric")
        layout.prop(s, "seal")
        if s.seal == "FILE":
            layout.prop(s, "seal_path")
        elif s.seal == "TRANSCRIPT":
            layout.prop(s, "transcript")
        layout.prop(s, "start_frame")
        row = layout.row()
        row.prop(s, "add_sound")
        row.prop(s, "fit_range")
        row = layout.row(align=True)
        row.scale_y = 1.4
        row.operator(GDPNET_OT_bake.bl_idname, icon="SHAPEKEY_DATA")
        row.operator(GDPNET_OT_clear.bl_idname, icon="X")
        rec = baking.record(obj) if obj is not None else None
        if rec is not None:
            layout.label(text=f"Baked: {rec['frames']} frames ({rec['mode']}) from {rec['start_frame']}",
                         icon="CHECKMARK")


classes = (GDPNET_PG_key_tick, GDPNET_PG_style_weight, GDPNET_PG_settings, GDPNET_OT_bake,
           GDPNET_OT_list_keys, GDPNET_OT_clear, GDPNET_PT_panel)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.gdpnet = PointerProperty(type=GDPNET_PG_settings)


def unregister():
    del bpy.types.Scene.gdpnet
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
