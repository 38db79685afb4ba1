"""Writing a bake into Blender data (the bpy half; the plan comes from gdpnet.bake).

Every bake, from the panel (both the Bake button's interactive path and its execute
path), the headless command and the scripting call, goes through the same two steps:

1. **prepare**: ``read_inputs`` checks the object and reads what the bake needs from
   Blender (the rest shape, the scene's rate and start frame) on the main thread; its
   ``BakeInputs.plan`` loads the model and the speech input, predicts and lays out the bake
   (gdpnet.bake.plan_bake) without touching Blender data, so it may run in a thread.
   ``prepare`` runs both in a row; ``BackgroundPrediction`` runs the second in a thread.
2. **apply**: writes the plan. The parts every mode shares are here: the ownership record,
   the rollback on failure or cancel, the Action, the NLA track, the sound strip and the
   re-bake swap. The shape keys and their F-curves come from the mode's writer
   (``WRITERS[plan.mode]``, a ``Writer``: ``BasisWriter``, ``PerFrameWriter``), which
   yields them in chunks; progress is reported and cancel polled after each chunk.

What a bake owns, and nothing else is ever changed or removed:

* shape keys named ``gdpnet:...`` that it created, listed in the record;
* one Action (``gdpnet:<object>``, custom property ``gdpnet_owner``) that holds their
  F-curves (from Blender 4.4 on: in the channelbag of its one slot, for the Key; see
  _compat), played by one NLA track ``gdpnet:bake`` on the shape-key datablock. The
  track sits above the user's tracks and the user's active action stays where it is,
  so keys the user makes on their own shape keys go into their own action;
* the sound strip ``gdpnet:audio`` (custom property ``gdpnet_owner``);
* the Basis key, only when the mesh had no shape keys (it is then removed by Clear once
  no other key is left).

The record is a JSON string in the custom property ``gdpnet_bake`` of the mesh's Key
datablock. A re-bake first writes the new bake completely, then removes the previous
one and gives the new data the plain names; a failure or cancellation before that
removes what the new bake had created, so the scene is as before.

The style defaults to the mean style (``MEAN_STYLE``: equal weights over the model's
identities), here, in the panel and in the headless command.
"""
from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass

import bpy
import numpy as np

from . import _compat
from ._deps import core, gdpnet, retargeting

RECORD = "gdpnet_bake"
OWNER = "gdpnet_owner"
TRACK = "gdpnet:bake"
STRIP = "gdpnet:audio"
GROUP = "GDPnet"
LINEAR = 1  # keyframe interpolation enum value of 'LINEAR' (CONSTANT 0, LINEAR 1, BEZIER 2)
CHUNK = 64  # per-frame keys written per batch (progress and cancel between batches)
MEAN_STYLE = "mean"  # gdpnet.bake.MEAN_STYLE: equal weights over the model's identities


def scene_fps(scene) -> float:
    """The scene's frame rate, fps / fps_base (29.97... for 30 / 1.001)."""
    return scene.render.fps / scene.render.fps_base


def check_object(obj):
    """Refuses objects a bake cannot write to (BakeError)."""
    err = core().BakeError
    if obj is None:
        raise err("no object to bake onto: select a mesh")
    if obj.type != "MESH":
        raise err(f"'{obj.name}' is a {obj.type.lower()} object, not a mesh")
    if obj.library is not None or obj.data.library is not None:
        raise err(f"'{obj.name}' is linked from a library; make it local first")
    if obj.mode == "EDIT" or obj.data.is_editmode:
        raise err(f"'{obj.name}' is in Edit Mode; leave Edit Mode before baking")
    key = obj.data.shape_keys
    if key is not None:
        if not key.use_relative:
            raise err(f"'{obj.name}' uses absolute shape keys; the bake needs relative shape keys")
        ad = key.animation_data
        if ad is not None and ad.use_tweak_mode:
            raise err(f"the shape keys of '{obj.name}' are in NLA tweak mode; leave it before baking")


def rest_shape(obj) -> np.ndarray:
    """(N, 3) float32 rest shape: the reference (Basis) key, or the mesh if it has none."""
    me = obj.data
    co = np.empty(len(me.vertices) * 3, np.float32)
    key = me.shape_keys
    if key is not None and key.reference_key is not None:
        key.reference_key.data.foreach_get("co", co)
    else:
        me.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def record(obj):
    """The record of the bake on ``obj`` (a dict), or None."""
    key = obj.data.shape_keys if obj is not None and obj.type == "MESH" else None
    if key is None or RECORD not in key.keys():
        return None
    try:
        rec = json.loads(key[RECORD])
    except (TypeError, ValueError, RecursionError):  # not ours, or damaged (nested too deep)
        return None
    return rec if isinstance(rec, dict) else None


# --- prepare: check, read, plan ------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class BakeInputs:
    """What a bake read from Blender (main thread) and the inputs it plans from.

    ``plan()`` touches no Blender data: it may run in any thread."""
    object_name: str
    scene_name: str
    template: np.ndarray  # (N, 3) rest shape of the object
    request: dict         # the keywords of gdpnet.bake.plan_bake (or plan_retarget), callbacks aside
    character: object = None  # gdpnet.retarget.Character for a retargeting bake, else None

    def plan(self, progress=None, cancel=None):
        """Loads the model and the speech input, predicts and plans: a gdpnet.bake.BakePlan
        (or a gdpnet.retarget.RetargetPlan onto the character's keys). progress(done, total)
        in predicted model frames; cancel() -> True raises gdpnet.Cancelled; BakeError for
        refused inputs."""
        if self.character is not None:
            return retargeting().plan_retarget(character=self.character, progress=progress,
                                               cancel=cancel, **self.request)
        return core().plan_bake(template=self.template, progress=progress, cancel=cancel,
                                **self.request)


def read_inputs(obj, *, model=None, audio=None, features=None, subject=None, sentence=None,
                style=MEAN_STYLE, mode="basis", start_frame=None, scene=None, threads=0,
                target="auto", keys=None, strength=1.0, smoothing=1.0, symmetric=True,
                model_head=None, seal=None, transcript=None) -> BakeInputs:
    """The first half of prepare, on the main thread: checks the object and the mode, reads
    the rest shape and the scene's rate (and start frame, the default ``start_frame``), and
    for a retargeting bake the character (its faces, shape keys and lips group).
    ``style=None`` is the default, the mean style; ``model=None`` the shipped ready model.
    ``target`` is "topology" (the model's own vertices, ``mode`` basis or per-frame),
    "keys" (drive the mesh's own shape keys: ``keys`` a preset name, a list or "auto"),
    "rig" (build the mouth rig's keys on the mesh and drive them) or "auto" (keys when the
    mesh has shape keys of a preset, ARKit or visemes; else topology when the vertex count
    is the model's; else keys when the mesh has shape keys; else rig).
    ``seal`` (a phoneme or alignment file) or ``transcript`` (the clip's words, aligned with
    pocketsphinx) turn on the lip seal (gdpnet.lipseal): the lips shut over every /m b p/.
    Raises BakeError naming the problem."""
    scene = scene or bpy.context.scene
    check_object(obj)
    if mode not in WRITERS:
        raise core().BakeError(f"bake mode '{mode}' is not one of {', '.join(WRITERS)}")
    target, character = resolve_target(obj, target, model)
    request = dict(model=model, audio=audio, features=features, subject=subject, sentence=sentence,
                   style=MEAN_STYLE if style is None else style, scene_fps=scene_fps(scene),
                   start_frame=scene.frame_start if start_frame is None else start_frame,
                   threads=threads, seal=seal, transcript=transcript)
    if target == "topology":
        request["mode"] = mode
        if request["seal"] is not None or request["transcript"] is not None:
            request["faces"] = triangles(obj.data)  # where the seal finds the mouth
    else:
        character = character or read_character(obj)
        request.update(target=target, keys=keys, strength=strength, smoothing=smoothing,
                       symmetric=symmetric, model_head_mesh=model_head)
    return BakeInputs(object_name=obj.name, scene_name=scene.name, template=rest_shape(obj),
                      request=request, character=character)


TARGETS = ("auto", "topology", "keys", "rig")


def own_keys(obj) -> list:
    """Names of the mesh's own shape keys: not the reference key, not a bake's."""
    key = obj.data.shape_keys
    if key is None:
        return []
    prefix = core().KEY_PREFIX
    return [kb.name for kb in key.key_blocks if kb != key.reference_key and not kb.name.startswith(prefix)]


def resolve_target(obj, target, model):
    """(target, character): the bake target for "auto" (see read_inputs), or a named one
    checked; the character when choosing it read one (else None)."""
    if target not in TARGETS:
        raise core().BakeError(f"bake target '{target}' is not one of {', '.join(TARGETS)}")
    if target != "auto":
        return target, None
    m = core().load_model(model)
    n = len(obj.data.vertices)
    if n == m.num_vertices:
        try:  # the model's topology, unless the mesh has keys of a preset (ARKit, visemes)
            retargeting().match_keys(own_keys(obj), None)
            return "keys", None
        except ValueError:
            return "topology", None
    character = read_character(obj)
    try:
        retargeting().find_lips(character)
    except ValueError as exc:
        raise core().BakeError(
            f"the mesh has {n} vertices but the model expects {m.num_vertices} (its topology), and it "
            f"cannot be retargeted: {exc}") from None
    return ("keys" if own_keys(obj) else "rig"), character


def _key_co(kb, n):
    co = np.empty(n * 3, np.float32)
    kb.data.foreach_get("co", co)
    return co.reshape(-1, 3)


def _group_weights(obj, name, n):
    """(n,) weights of vertex group ``name`` (0 where a vertex is not in it), or None."""
    vg = obj.vertex_groups.get(name) if name else None
    if vg is None:
        return None
    w = np.zeros(n, np.float32)
    gi = vg.index
    for v in obj.data.vertices:
        for g in v.groups:
            if g.group == gi:
                w[v.index] = g.weight
    return w


def triangles(me) -> np.ndarray:
    """(T, 3) int32 vertex indices of a mesh's loop triangles."""
    me.calc_loop_triangles()
    tris = np.empty(len(me.loop_triangles) * 3, np.int32)
    me.loop_triangles.foreach_get("vertices", tris)
    return tris.reshape(-1, 3)


def read_character(obj):
    """A gdpnet.retarget.Character of ``obj``: rest shape, triangles, the effect of each of
    its own unmuted shape keys at 1 (relative to its relative key, times its vertex group),
    the vertices of the ``gdpnet_lips`` group and the object's world orientation."""
    R = retargeting()
    me = obj.data
    n = len(me.vertices)
    tris = triangles(me)
    keys = {}
    key = me.shape_keys
    if key is not None:
        for name in own_keys(obj):
            kb = key.key_blocks[name]
            if kb.mute:
                continue
            d = _key_co(kb, n) - _key_co(kb.relative_key, n)
            w = _group_weights(obj, kb.vertex_group, n)
            keys[name] = d * w[:, None] if w is not None else d
    lips = _group_weights(obj, R.LIPS_GROUP, n)
    return R.Character(name=obj.name, rest=rest_shape(obj), faces=tris, keys=keys,
                       lips_group=None if lips is None else np.flatnonzero(lips > 0).astype(np.int32),
                       axes=np.array(obj.matrix_world, np.float64)[:3, :3])


def prepare(obj, *, progress=None, cancel=None, **request):
    """Checks, reads and predicts (nothing is written): returns a gdpnet.bake.BakePlan for
    ``apply``. The keywords are read_inputs' (model=, audio= or features=, subject=,
    sentence=, style=, mode=, start_frame=, scene=, threads=); progress(done, total) and
    cancel() as in BakeInputs.plan."""
    return read_inputs(obj, **request).plan(progress, cancel)


class BackgroundPrediction:
    """``prepare`` with its prediction in a background thread (the interactive Bake: the
    native core releases the GIL, so Blender stays responsive). ``read_inputs`` runs here,
    on the main thread, and refuses a wrong object at once; the thread runs
    ``BakeInputs.plan`` and touches no Blender data. Poll ``finished`` / ``fraction``,
    ``cancel()`` to stop, then take ``plan()`` and write it with ``apply`` on the main
    thread. The keywords are read_inputs'."""

    def __init__(self, obj, **request):
        inputs = read_inputs(obj, **request)
        self.object_name, self.scene_name = inputs.object_name, inputs.scene_name
        self.done, self.total, self.cancelled = 0, 1, False
        self._result = None

        def work():
            try:
                self._result = ("ok", inputs.plan(self._progress, lambda: self.cancelled))
            except BaseException as exc:  # handed to the main thread by plan()
                self._result = ("error", exc)

        self._thread = threading.Thread(target=work, name="gdpnet prediction", daemon=True)
        self._thread.start()

    def _progress(self, done, total):
        self.done, self.total = done, total

    @property
    def finished(self) -> bool:
        return not self._thread.is_alive()

    @property
    def fraction(self) -> float:
        return self.done / max(self.total, 1)

    def cancel(self):
        """Asks the prediction to stop; plan() then raises gdpnet.Cancelled, even if the
        prediction had already finished (nothing is to be written after a cancel)."""
        self.cancelled = True

    def wait(self, timeout=None) -> bool:
        self._thread.join(timeout)
        return self.finished

    def stopped_by_cancel(self) -> bool:
        """True when the prediction itself stopped on the cancel request."""
        return self.finished and self._result is not None and self._result[0] == "error" \
            and isinstance(self._result[1], gdpnet().Cancelled)

    def plan(self):
        """The BakePlan; raises what the prediction raised, or gdpnet.Cancelled."""
        if not self.finished:
            raise RuntimeError("the prediction is still running")
        if self.cancelled:
            raise gdpnet().Cancelled("bake cancelled")
        kind, value = self._result
        if kind == "error":
            raise value
        return value


# --- the writers: one per bake mode --------------------------------------------------------

class Writer:
    """The mode-specific half of apply: which shape keys a bake mode makes and the F-curve
    that drives each (the modes are described in gdpnet.bake's module docstring).

    A writer touches no Blender data. apply() creates the keys and F-curves from what
    ``keys()`` and ``fcurves()`` yield, one chunk (a list) at a time, and after each chunk
    reports progress (2 * num_keys() steps in all) and polls cancel. ``mode`` is the mode's
    name (one of gdpnet.bake.MODES, the key in WRITERS); ``label`` and ``description`` are
    its entry in the panel's Mode menu.
    """
    mode = label = description = ""

    def __init__(self, plan):
        self.plan = plan
        self.prefix = core().KEY_PREFIX

    def num_keys(self) -> int:
        """How many shape keys the bake makes."""
        raise NotImplementedError

    def keys(self):
        """Yields chunks of (name, (N, 3) float32 positions): the shape keys, in order."""
        raise NotImplementedError

    def fcurves(self):
        """Yields chunks of keyframes, interleaved (frame, value) float32 pairs as in
        keyframe_points' 'co': one F-curve per shape key, in the order of keys(), then one
        per key of driven()."""
        raise NotImplementedError

    def driven(self) -> list:
        """Names of existing shape keys (the user's) the bake drives without owning them."""
        return []


class BasisWriter(Writer):
    """An offset key (template + bias) at 1 over the whole bake, and one key per basis
    column k (template + basis[:, k] * s_k) whose F-curve holds c_jk / s_k at every frame
    (keys c00, c01, ..., then "seal" when the lip seal is on)."""
    mode = "basis"
    label = "Basis keys"
    description = ("one shape key per basis column plus an offset key, driven by F-curves: "
                   "compact and exact")

    def num_keys(self):
        return self.plan.basis.shape[1] + 1

    def keys(self):
        p = self.plan
        yield [(f"{self.prefix}offset", p.offset_key())] + \
            [(f"{self.prefix}{name}", co) for name, co in zip(p.column_names(), p.column_keys())]

    def fcurves(self):
        p = self.plan
        frames, values = p.frames(), p.key_values()
        keyframe_co = core().keyframe_co
        yield [keyframe_co(np.array([frames[0], frames[-1]]), np.ones(2))] + \
            [keyframe_co(frames, values[:, k]) for k in range(values.shape[1])]


class PerFrameWriter(Writer):
    """One key per scene frame holding that frame's vertices, keyed to 1 on its frame and
    0 on the frames either side; CHUNK keys at a time."""
    mode = "per-frame"
    label = "Per-frame keys"
    description = "one shape key per frame, each at 1 on its own frame"

    def num_keys(self):
        return self.plan.num_frames

    def _chunks(self):
        n = self.plan.num_frames
        return ((j0, min(j0 + CHUNK, n)) for j0 in range(0, n, CHUNK))

    def keys(self):
        frames = self.plan.frames()
        for j0, j1 in self._chunks():
            block = self.plan.frame_vertices(j0, j1)
            yield [(f"{self.prefix}frame {int(frames[j])}", co) for j, co in enumerate(block, j0)]

    def fcurves(self):
        frames = self.plan.frames()
        for j0, j1 in self._chunks():
            co = np.zeros((j1 - j0, 3, 2), np.float32)
            co[:, :, 0] = frames[j0:j1, None] + np.array((-1.0, 0.0, 1.0))
            co[:, :, 1] = (0.0, 1.0, 0.0)
            yield list(co.reshape(j1 - j0, 6))


class RetargetWriter(Writer):
    """A retargeting bake (gdpnet.retarget.RetargetPlan): the keys the plan creates (the
    mouth rig's channel keys for the rig target, none for the keys target) and one F-curve
    per driven key, the character's own keys included, holding its weight at every frame."""
    mode = "retarget"
    label = "Retarget"
    description = "weights of the character's own shape keys (or of a mouth rig built on it)"

    def num_keys(self):
        return len(self.plan.keys)

    def keys(self):
        p = self.plan
        yield [(name, (p.template + d).astype(np.float32)) for name, d in p.create.items()]

    def driven(self):
        """The existing keys the bake drives (F-curves after those of the created keys)."""
        return [k for k in self.plan.keys if k not in self.plan.create]

    def _order(self):
        return list(self.plan.create) + self.driven()

    def fcurves(self):
        p = self.plan
        frames = p.frames()
        col = {k: i for i, k in enumerate(p.keys)}
        keyframe_co = core().keyframe_co
        yield [keyframe_co(frames, p.weights[:, col[k]]) for k in self._order()]


#: The bake modes of the topology target, by name: a new mode is one Writer subclass and its
#: entry here (and its name in gdpnet.bake.MODES, which plan_bake checks). The panel's Mode
#: menu lists them. Retargeting bakes (plan.mode "retarget") use RetargetWriter.
WRITERS = {w.mode: w for w in (BasisWriter, PerFrameWriter)}


def writer_for(plan) -> Writer:
    """The writer of ``plan``'s mode (BakeError for a mode with none)."""
    if plan.mode == RetargetWriter.mode:
        return RetargetWriter(plan)
    cls = WRITERS.get(plan.mode)
    if cls is None:
        raise core().BakeError(f"bake mode '{plan.mode}' is not one of {', '.join(WRITERS)}")
    return cls(plan)


# --- apply: the parts every mode shares ----------------------------------------------------

def _path(name: str) -> str:
    return f'key_blocks["{bpy.utils.escape_identifier(name)}"].value'


def _fcurve(owner, name, co):
    fc = _compat.new_fcurve(owner, _path(name), index=0, group=GROUP)
    points = fc.keyframe_points
    points.add(len(co) // 2)
    points.foreach_set("co", co)
    points.foreach_set("interpolation", np.full(len(co) // 2, LINEAR, np.int32))
    fc.update()
    return fc


def _add_key(obj, basis, name, co, undo):
    """A new shape key relative to ``basis`` holding ``co``, at value 0 with sliders
    [-1, 1]; returns the name Blender gave it (``name``, or ``name.001`` while the previous
    bake still has it)."""
    kb = obj.shape_key_add(name=name, from_mix=False)
    undo.keys.append(kb.name)
    kb.relative_key = basis
    kb.data.foreach_set("co", co.reshape(-1))
    kb.slider_min, kb.slider_max = -1.0, 1.0
    kb.value = 0.0
    return kb.name


def _free_channel(scene, start, length, ignore):
    strips = _compat.strips(scene)
    used = {}
    for s in (strips or []):
        if s.name not in ignore:
            used.setdefault(s.channel, []).append((s.frame_final_start, s.frame_final_end))
    for ch in range(1, 129):
        if all(e <= start or b >= start + length for b, e in used.get(ch, [])):
            return ch
    return 1


class _Undo:
    """What one bake attempt created, to remove it again if the attempt fails."""

    def __init__(self, obj, scene):
        self.obj, self.scene = obj, scene
        self.keys, self.action, self.track, self.strip, self.basis = [], None, None, None, False
        self.sequence_editor = False

    def rollback(self):
        key = self.obj.data.shape_keys
        if self.strip is not None:
            strips = _compat.strips(self.scene)
            s = strips.get(self.strip) if strips is not None else None
            if s is not None:
                strips.remove(s)
        if self.sequence_editor and self.scene.sequence_editor is not None:
            self.scene.sequence_editor_clear()
        if key is not None and key.animation_data is not None and self.track is not None:
            key.animation_data.nla_tracks.remove(self.track)  # NLA track names need not be unique
        if self.action is not None:
            a = bpy.data.actions.get(self.action)
            if a is not None:
                bpy.data.actions.remove(a)
        if key is not None:
            for name in self.keys:
                kb = key.key_blocks.get(name)
                if kb is not None:
                    self.obj.shape_key_remove(kb)
        if self.basis:
            key = self.obj.data.shape_keys
            if key is not None and len(key.key_blocks) <= 1:
                self.obj.shape_key_clear()


def _remove(obj, rec, keep_record=False):
    """Removes what the record ``rec`` names and what the bake still owns; returns the
    record's scene strip channel (or None)."""
    key = obj.data.shape_keys
    if key is None or rec is None:
        return None
    channel = None
    strip = rec.get("strip")
    if strip:
        sc = bpy.data.scenes.get(strip.get("scene", ""))
        strips = _compat.strips(sc) if sc is not None else None
        s = strips.get(strip.get("name", "")) if strips is not None else None
        if s is not None and s.get(OWNER) is not None:
            channel = s.channel
            strips.remove(s)
    a = bpy.data.actions.get(rec.get("action", ""))
    if a is not None and a.get(OWNER) is None:
        a = None  # not ours (renamed or replaced by the user)
    ad = key.animation_data
    if ad is not None and a is not None:
        # the track that plays our action (NLA track names need not be unique)
        for t in list(ad.nla_tracks):
            if t.name.startswith(core().KEY_PREFIX) and any(st.action == a for st in t.strips):
                ad.nla_tracks.remove(t)
    if a is not None:
        bpy.data.actions.remove(a)
    prefix = core().KEY_PREFIX
    for name in rec.get("keys", []):
        kb = key.key_blocks.get(name)
        if kb is not None and name.startswith(prefix) and kb != key.reference_key:
            obj.shape_key_remove(kb)
    for name, value in (rec.get("values") or {}).items():  # the user's keys: values as before
        kb = key.key_blocks.get(name)
        if kb is not None:
            kb.value = value
    if not keep_record and RECORD in key.keys():
        del key[RECORD]
        ad = key.animation_data
        if rec.get("animation_data_created") and ad is not None and ad.action is None and not ad.nla_tracks:
            key.animation_data_clear()  # the bake made it and nothing else uses it
    return channel


def _sound_strip(scene, plan, old, undo, owner, pack_audio, warnings):
    """The sound strip of the bake's audio at its start frame, on a free channel; None
    (and a warning) where there is no audio or this Blender cannot load sounds."""
    if not plan.audio:
        warnings.append("no sound strip: the input was a feature file, not audio")
        return None
    if not _compat.has_audio():
        warnings.append("no sound strip: this Blender was built without audio support (Audaspace)")
        return None
    if scene.sequence_editor is None:
        scene.sequence_editor_create()
        undo.sequence_editor = True
    length = int(math.ceil(plan.duration_s * scene_fps(scene)))
    ignore = {old["strip"]["name"]} if old and old.get("strip") else set()
    free = _free_channel(scene, plan.start_frame, length, ignore)
    sound = _compat.strips(scene).new_sound(STRIP, plan.audio, free, plan.start_frame)
    undo.strip = sound.name
    sound[OWNER] = owner
    if pack_audio:
        sound.sound.pack()
    return sound


def _overridden(key, ours, driven):
    """Warnings for driven keys that the user's active action animates: the active action
    plays above the bake's NLA track, so it decides those keys' values."""
    ad = key.animation_data
    act = ad.action if ad is not None else None
    if act is None or act == ours or not driven:
        return []
    paths = {fc.data_path for fc in _compat.assigned_fcurves(ad)}
    hit = [k for k in driven if _path(k) in paths]
    if not hit:
        return []
    return [f"the active action '{act.name}' animates {', '.join(hit)}: it plays above the bake's "
            f"NLA track, so those keys follow it, not the bake"]


def apply(obj, plan, *, scene=None, add_sound=True, fit_range=False, pack_audio=False,
          progress=None, cancel=None) -> dict:
    """Writes ``plan`` onto ``obj``, replacing its previous bake; returns the new record.

    The shape keys and their F-curves come from the writer of the plan's mode (WRITERS);
    the Basis (when the mesh has none), the Action, the NLA track, the sound strip, the
    record and the swap with the previous bake are done here for every mode.
    progress(done, total) reports written keys and F-curves, after each chunk of the
    writer; cancel() -> True stops with gdpnet.Cancelled and leaves the scene as it was.
    """
    g = gdpnet()
    scene = scene or bpy.context.scene
    check_object(obj)
    rest = rest_shape(obj)
    if rest.shape != plan.template.shape or not np.array_equal(rest, plan.template):
        raise core().BakeError(f"the rest shape of '{obj.name}' changed since the bake was planned")
    writer = writer_for(plan)
    warnings = []
    prefix = core().KEY_PREFIX
    old = record(obj)
    undo = _Undo(obj, scene)
    total, done = 2 * writer.num_keys(), 0

    def step(n):
        nonlocal done
        done += n
        if progress is not None:
            progress(done, total)
        if cancel is not None and cancel():
            raise g.Cancelled("bake cancelled")

    try:
        if obj.data.shape_keys is None or obj.data.shape_keys.reference_key is None:
            obj.shape_key_add(name="Basis", from_mix=False)
            undo.basis = True
        key = obj.data.shape_keys
        made = []  # (wanted name, name Blender gave), in key order
        for chunk in writer.keys():
            made += [(name, _add_key(obj, key.reference_key, name, co, undo)) for name, co in chunk]
            step(len(chunk))
        driven = writer.driven()
        missing = [k for k in driven if key.key_blocks.get(k) is None]
        if missing:
            raise core().BakeError(f"'{obj.name}' has no shape key {', '.join(missing)} any more")
        # the user's values of the keys the bake drives, restored by Clear (a re-bake keeps
        # the values from before the first bake)
        before = dict((old or {}).get("values") or {})
        values = {k: before.get(k, float(key.key_blocks[k].value)) for k in driven}

        # on layered Actions (4.4+) through a slot for the Key datablock
        action, slot = _compat.new_action(f"{prefix}{obj.name}", "KEY", key.name)
        undo.action = action.name
        action[OWNER] = obj.name
        curves = _compat.fcurve_owner(action, slot)
        written = 0
        curve_keys = [given for _, given in made] + driven
        for chunk in writer.fcurves():
            for co in chunk:
                _fcurve(curves, curve_keys[written], co)
                written += 1
            step(len(chunk))
        if written != len(curve_keys):
            raise RuntimeError(f"{type(writer).__name__} wrote {written} F-curves for {len(curve_keys)} shape keys")

        ad_created = key.animation_data is None
        ad = key.animation_data or key.animation_data_create()
        track = ad.nla_tracks.new()
        track.name = TRACK
        undo.track = track
        strip = _compat.nla_strip(track, TRACK, round(action.frame_range[0]), action, slot)
        strip.extrapolation = "HOLD"
        strip.blend_type = "REPLACE"

        sound = _sound_strip(scene, plan, old, undo, obj.name, pack_audio, warnings) if add_sound else None
    except BaseException:
        undo.rollback()
        raise

    # Commit: the previous bake goes, the new data takes the plain names.
    channel = _remove(obj, old, keep_record=True)
    final = []
    for name, given in made:
        kb = key.key_blocks[given]
        if given != name and key.key_blocks.get(name) is None:
            kb.name = name  # Blender renames the F-curve paths with it
        final.append(kb.name)
    for fc, name in zip(curves.fcurves, final):
        if fc.data_path != _path(name):
            fc.data_path = _path(name)
    for name, value in values.items():  # the previous bake's removal restored them: keep theirs
        key.key_blocks[name].value = value
    action.name = f"{prefix}{obj.name}"
    track.name = TRACK
    strip.name = TRACK
    if sound is not None:
        sound.name = STRIP
        if channel is not None and channel != sound.channel:
            sound.channel = channel
    if fit_range:
        if plan.start_frame < 0:
            warnings.append(f"the scene's range starts at frame 0: Blender has no scene frame "
                            f"{plan.start_frame}, where the bake starts")
        scene.frame_start = max(plan.start_frame, 0)
        scene.frame_end = max(plan.end_frame, 0)
    for w in _overridden(key, action, driven):
        warnings.append(w)
    rec = dict(plan.summary(), object=obj.name, keys=final, driven=driven, values=values,
               action=action.name, track=track.name,
               strip={"scene": scene.name, "name": sound.name} if sound is not None else None,
               basis_created=bool(undo.basis or (old or {}).get("basis_created")),
               animation_data_created=bool(ad_created or (old or {}).get("animation_data_created")),
               warnings=warnings)
    key[RECORD] = json.dumps(rec)
    obj.data.update()
    return rec


def bake(obj, model=None, *, scene=None, add_sound=True, fit_range=False, pack_audio=False,
         progress=None, cancel=None, **request) -> dict:
    """Bakes the animation predicted for ``audio`` (or ``features``) onto the mesh object
    ``obj``: prepare, then apply; one call does what the panel's Bake button does. Returns
    the bake's record.

    model        path of a model file (or a loaded gdpnet.Model); None: the shipped ready model
    target       "auto" (default), "topology", "keys" or "rig" (see read_inputs)
    keys         for the keys target: "auto", a preset (arkit, visemes, preston-blair) or key
                 names (a list or "name,name"); strength (0..3), smoothing (0..10) and
                 symmetric (left/right keys share a weight) shape the fit (docs/retarget.md)
    audio        WAV/FLAC/OGG file (native-feature models); or features: .npy windows or
                 VOCA's DeepSpeech .pkl (subject/sentence choose a clip in a .pkl)
    style        identity name or index, "mean" (equal weights; the default),
                 "name=w, name=w", {name: weight} or S weights
    mode         a key of WRITERS: "basis" (K column keys + offset key, F-curves) or
                 "per-frame" (default: basis)
    start_frame  scene frame of the audio's start (default: the scene's start frame)
    threads      prediction threads (0: all cores)
    seal         the clip's phoneme timing (a phoneme file of 'gdpnet speak --phonemes' or an
                 alignment file of 'gdpnet align-real'), or transcript: its words, aligned with
                 pocketsphinx: the lip seal shuts the lips over every /m b p/ (gdpnet.lipseal)
    add_sound    place the audio as sound strip "gdpnet:audio" at start_frame
    fit_range    set the scene's frame range to the bake
    pack_audio   pack the audio into the .blend
    progress     progress(fraction 0..1); cancel() -> True cancels (gdpnet.Cancelled)

    Raises gdpnet.bake.BakeError (a ValueError) with a message for refused inputs; on any
    error the scene is left as it was.
    """
    scene = scene or bpy.context.scene

    def predict_progress(done, total):
        if progress is not None:
            progress(0.8 * done / max(total, 1))

    def write_progress(done, total):
        if progress is not None:
            progress(0.8 + 0.2 * done / max(total, 1))

    plan = prepare(obj, model=model, scene=scene, progress=predict_progress, cancel=cancel, **request)
    return apply(obj, plan, scene=scene, add_sound=add_sound, fit_range=fit_range,
                 pack_audio=pack_audio, progress=write_progress, cancel=cancel)


def clear(obj, scene=None) -> bool:
    """Removes the bake from ``obj`` (keys, action, NLA track, sound strip; the Basis if
    the bake created it and no other key is left). Returns False if there was none."""
    check_object(obj)
    rec = record(obj)
    if rec is None:
        return False
    _remove(obj, rec)
    key = obj.data.shape_keys
    if rec.get("basis_created") and key is not None and len(key.key_blocks) <= 1:
        obj.shape_key_clear()
    obj.data.update()
    return True
