"""Retargeting a prediction onto a character's own shape keys (docs/retarget.md).

The network predicts vertices of its own head. A character is any mesh with a mouth; its
animator has shape keys for it (ARKit's 52, a viseme set, their own) or none. Retargeting
goes through a few scale-free mouth measures (lip gap, mouth width, protrusion, jaw drop,
upper-lip raise, lower-lip drop, corner height, corner asymmetry, mouth shift; each divided
by the mouth's rest width; ``gdpnet._native.MEASURE_NAMES``):

1. the character's lips: its mouth's open boundary loop, or a vertex group ``gdpnet_lips``
   painted over both lips (a closed mouth), else the bake is refused;
2. each key's effect on the measures, measured on the character (the key at 1, the others
   at 0): the (M, K) effect matrix; keys that move nothing are refused, keys that move the
   face but not the mouth (a blink) are left out;
3. the same measures per scene frame from the model's prediction on its own head;
4. per frame the key weights, 0 <= w <= 1, of the bounded least-squares fit of the
   measures with a temporal smoothness term (the native solver ``solve_weights``); left and
   right keys of a pair share one weight unless asked otherwise.

The rig target first builds the mouth rig's six channel keys (jaw, round, protrude, spread,
close, tuck) on the character, then drives them the same way. Nothing here needs bpy: the
add-on reads the character from Blender into a ``Character`` and writes the plan's F-curves.

Frames. A character is measured in a head frame: y up, the face towards +z, x to the
character's left (FLAME's frame). ``head_frame`` finds the rotation from the character's
coordinates (Blender's front view: z up, facing -y; or FLAME's) from where its lips are.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from . import _native as nat
from . import bake as B

__all__ = [
    "PRESETS", "TARGETS", "LIPS_GROUP", "RIG_CHANNELS", "RIG_KEY_PREFIX", "Character", "RetargetPlan",
    "normalise_name", "preset_keys", "match_keys", "symmetric_pairs", "head_frame", "find_lips",
    "rig_keys", "model_head", "plan_retarget", "measure_frames", "DEFAULT_MEASURE_WEIGHTS",
]

#: Targets of a bake: the model's own topology (vertices), the character's shape keys, or a
#: mouth rig built on the character.
TARGETS = ("topology", "keys", "rig")

#: The vertex group an artist paints over both lips when the mouth is closed (no open loop).
LIPS_GROUP = "gdpnet_lips"

ARKIT = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight",
    "eyeLookOutRight", "eyeLookUpRight", "eyeSquintRight", "eyeWideRight", "jawForward",
    "jawLeft", "jawRight", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft",
    "mouthRight", "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft",
    "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft",
    "browOuterUpRight", "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft",
    "noseSneerRight", "tongueOut",
)

#: Name presets: the key names a preset drives (matched by normalise_name: case, separators,
#: a "viseme"/"v" prefix and Left/Right versus _L/_R spellings do not matter).
PRESETS = {
    "arkit": ARKIT,
    "visemes": ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "ih", "oh", "ou"),
    "preston-blair": ("AI", "E", "O", "U", "etc", "FV", "L", "MBP", "WQ", "rest"),
}

#: The mouth rig's channels, in the order of gdpnet._native.articulation_track's columns.
RIG_CHANNELS = ("jaw", "round", "protrude", "spread", "close", "tuck")
RIG_KEY_PREFIX = "gdpnet:rig "

#: How much each measure counts in the fit (MEASURE_NAMES order): the lip gap most.
DEFAULT_MEASURE_WEIGHTS = {"lip_gap": 4.0, "mouth_width": 1.5, "protrusion": 1.0, "jaw_drop": 1.0,
                           "upper_lip_raise": 1.0, "lower_lip_drop": 1.0, "corner_height": 0.5,
                           "corner_asymmetry": 1.0, "mouth_shift": 1.0}

#: How much more a frame under the lip seal counts in the fit than the others (times its seal
#: weight, plus 1): the smoothness term would otherwise round a closure of one or two frames.
SEAL_FRAME_WEIGHT = 10.0

#: A key "moves nothing" when no vertex moves more than this share of the mouth width, and
#: "does not move the mouth" when its largest measure is below MOUTH_EPS.
MOVE_EPS = 1e-5
MOUTH_EPS = 2e-3

_SIDE = re.compile(r"^(?P<stem>.*?)(?:[._ -]?(?P<side>left|right|l|r))$", re.IGNORECASE)


def normalise_name(name: str) -> str:
    """A key name reduced for matching: lower case, separators dropped, a viseme prefix
    ("viseme_", "v_", "vis_") dropped, and a side suffix written "left"/"right"
    (``mouthSmile_L``, ``mouthSmile.L`` and ``mouthSmileLeft`` all give ``mouthsmileleft``)."""
    n = name.strip()
    n = re.sub(r"^(viseme|vis|v)[._ -]+", "", n, flags=re.IGNORECASE)
    m = re.match(r"^(?P<stem>.*?[a-z0-9])[._ -](?P<side>L|R|Left|Right)$", n, flags=re.IGNORECASE) or \
        re.match(r"^(?P<stem>.*?[a-z])(?P<side>L|R)$", n)
    if m and len(m.group("stem")) > 1:
        side = m.group("side").lower()
        n = m.group("stem") + ("left" if side in ("l", "left") else "right")
    return re.sub(r"[^a-z0-9]", "", n.lower())


def preset_keys(preset: str) -> tuple:
    """The key names of a preset (ValueError naming the presets for an unknown one)."""
    p = PRESETS.get(preset.strip().lower())
    if p is None:
        raise B.BakeError(f"key preset '{preset}' is not one of {', '.join(PRESETS)}")
    return p


def match_keys(available: Sequence[str], keys) -> tuple[list[str], str]:
    """The character's key names to drive, and how they were chosen.

    keys  None or "auto": the preset that matches most of ``available`` (at least 3 names);
          a preset name; a comma-separated list or a sequence of the character's key names.
    Returns (names in ``available``'s spelling, description). BakeError when nothing matches."""
    avail = [a for a in available if not a.startswith(B.KEY_PREFIX)]
    by_norm = {}
    for a in avail:
        by_norm.setdefault(normalise_name(a), a)
    if keys is None or (isinstance(keys, str) and keys.strip().lower() in ("", "auto")):
        best, hits = None, []
        for name, names in PRESETS.items():
            h = [by_norm[normalise_name(n)] for n in names if normalise_name(n) in by_norm]
            if len(h) > len(hits):
                best, hits = name, h
        if len(hits) < 3:
            raise B.BakeError(
                f"none of the key presets ({', '.join(PRESETS)}) matches the shape keys "
                f"({', '.join(avail[:8]) or 'none'}{'...' if len(avail) > 8 else ''}); give the keys to drive "
                "(--keys NAME,NAME or tick them in the panel) or use the rig target")
        return hits, f"preset {best}"
    if isinstance(keys, str) and keys.strip().lower() in PRESETS:
        want = preset_keys(keys)
        hits = [by_norm[normalise_name(n)] for n in want if normalise_name(n) in by_norm]
        if not hits:
            raise B.BakeError(f"the mesh has none of the keys of preset {keys.strip().lower()} "
                              f"({', '.join(want[:6])}...)")
        return hits, f"preset {keys.strip().lower()}"
    names = [k.strip() for k in keys.split(",")] if isinstance(keys, str) else [str(k) for k in keys]
    names = [k for k in names if k]
    missing = [k for k in names if k not in avail]
    if missing:
        raise B.BakeError(f"the mesh has no shape key {', '.join(repr(k) for k in missing)} "
                          f"(keys: {', '.join(avail[:10])}{'...' if len(avail) > 10 else ''})")
    if not names:
        raise B.BakeError("no shape keys given to drive")
    return list(dict.fromkeys(names)), "chosen keys"


#: Keys whose Left/Right names a direction of one part (ARKit's mouthLeft, jawRight), not a side.
_DIRECTIONS = {p + side for p in ("mouth", "jaw", "head", "tongue", "eye", "lips") for side in ("left", "right")}


def symmetric_pairs(names: Sequence[str]) -> list[tuple[int, ...]]:
    """Groups of indices into ``names`` that share one weight: each left key with its right
    key (by normalise_name), the others alone. In order of first appearance."""
    norm = [normalise_name(n) for n in names]
    groups, used = [], set()
    for i, n in enumerate(norm):
        if i in used:
            continue
        partner = None
        if n in _DIRECTIONS:
            pass  # mouthLeft/mouthRight move the same part opposite ways: not a mirrored pair
        elif n.endswith("left"):
            partner = n[:-4] + "right"
        elif n.endswith("right"):
            partner = n[:-5] + "left"
        j = next((j for j, m in enumerate(norm) if m == partner and j not in used and j != i), None) \
            if partner else None
        groups.append((i, j) if j is not None else (i,))
        used.update(groups[-1])
    return groups


# --- the character ------------------------------------------------------------------------

#: Rotations from a character's coordinates to the head frame (y up, face +z).
FRAMES = {
    "flame": np.eye(3),                                    # y up, face +z
    "blender": np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float),  # z up, face -y
}


def head_frame(rest: np.ndarray, lips: Sequence[int], frame: str = "auto") -> tuple[str, np.ndarray]:
    """(name, 3x3 rotation R) with R @ p in the head frame. ``auto`` picks the frame in which
    the lips sit furthest in front of the head's centre."""
    if frame != "auto":
        if frame not in FRAMES:
            raise B.BakeError(f"head frame '{frame}' is not one of auto, {', '.join(FRAMES)}")
        return frame, FRAMES[frame]
    p = np.asarray(rest, np.float64)
    lo, hi = p.min(0), p.max(0)
    centre, extent = (lo + hi) / 2, max(float(np.max(hi - lo)), 1e-12)
    lip = p[np.asarray(lips)].mean(0)
    ahead = {k: float((FRAMES[k] @ (lip - centre))[2] / extent) for k in FRAMES}
    best = max(ahead, key=ahead.get)
    if ahead[best] <= 0.12:  # a face: the lips stand 0.2-0.35 of the size in front of the centre
        raise B.BakeError("the lips are not at the front of the head: turn the character to face -Y "
                          "(Blender's front view, z up) or +Z with y up (FLAME's frame)")
    return best, FRAMES[best]


@dataclass
class Character:
    """A mesh a bake retargets onto, read from Blender (or made by a test), no bpy.

    rest     (N, 3) float32 rest positions (the reference key), object coordinates
    faces    (F, 3) int32 triangles (to find the mouth's loop)
    keys     {name: (N, 3) float32 displacement of the key at 1}, in the mesh's key order
    lips_group  vertex indices of the LIPS_GROUP vertex group (None: no such group)
    """
    name: str
    rest: np.ndarray
    faces: np.ndarray
    keys: dict = field(default_factory=dict)
    lips_group: Optional[np.ndarray] = None
    frame: str = "auto"
    axes: Optional[np.ndarray] = None  # 3x3 object-to-world linear map (None: identity)

    def world(self) -> np.ndarray:
        """The 3x3 map from object coordinates to the coordinates the frame is judged in."""
        return np.eye(3) if self.axes is None else np.asarray(self.axes, np.float64).reshape(3, 3)


def to_head(ch: "Character", lips) -> np.ndarray:
    """The 3x3 map M from ``ch``'s object coordinates to the head frame (p_head = M p)."""
    world = ch.world()
    _, rot = head_frame(np.asarray(ch.rest, np.float64) @ world.T, lips, ch.frame)
    return rot @ world


def find_lips(ch: Character) -> tuple[np.ndarray, str]:
    """(lip vertex indices, "loop" or "group"): the mouth's open boundary loop, else the
    LIPS_GROUP vertex group. BakeError with what to do when neither is there."""
    loop_error = ""
    world = np.asarray(ch.rest, np.float64) @ ch.world().T
    for frame in (["flame", "blender"] if ch.frame == "auto" else [ch.frame]):
        rot = FRAMES.get(frame, np.eye(3))
        try:
            v = (world @ rot.T).astype(np.float32)
            return np.asarray(nat.find_mouth_loop(v, np.asarray(ch.faces, np.int32)), np.int32), "loop"
        except ValueError as exc:
            loop_error = str(exc)
    if ch.lips_group is not None:
        g = np.unique(np.asarray(ch.lips_group, np.int64))
        if len(g) < 6:
            raise B.BakeError(f"'{ch.name}': the vertex group '{LIPS_GROUP}' has {len(g)} vertices; paint "
                              "it over both lips (at least 6 vertices)")
        if g.min() < 0 or g.max() >= len(ch.rest):
            raise B.BakeError(f"'{ch.name}': the vertex group '{LIPS_GROUP}' names vertices out of range")
        return g.astype(np.int32), "group"
    raise B.BakeError(
        f"'{ch.name}': no mouth found ({loop_error or 'no open mouth loop'}); the mouth must be an open "
        f"hole between the lips, or paint a vertex group named '{LIPS_GROUP}' over both lips")


def _landmarks(rest_h: np.ndarray, lips, name: str):
    try:
        return nat.mouth_landmarks(np.ascontiguousarray(rest_h, np.float32), [int(i) for i in lips])
    except ValueError as exc:
        raise B.BakeError(f"'{name}': {exc}") from exc


def measure_frames(landmarks, rest_h: np.ndarray, vertices_h: np.ndarray) -> np.ndarray:
    """(F, M) measures of vertices (F, N, 3) in the head frame, relative to ``rest_h``."""
    d = np.ascontiguousarray(np.asarray(vertices_h, np.float32) - rest_h[None], np.float32)
    return np.asarray(nat.measure_displacements(landmarks, d), np.float32)


def rig_keys(ch: Character, lips=None) -> dict:
    """The mouth rig's channel keys for ``ch``: {"gdpnet:rig jaw": (N, 3) displacement, ...}
    in the character's coordinates. The rig is built at FLAME's scale (a 48 mm mouth) and
    scaled back, so it fits a character of any size."""
    lips = find_lips(ch)[0] if lips is None else lips
    rot = to_head(ch, lips)
    v = np.asarray(ch.rest, np.float64) @ rot.T
    x = v[np.asarray(lips), 0]
    width = float(x.max() - x.min())
    if not width > 0:
        raise B.BakeError(f"'{ch.name}': the lips have no width")
    s = 0.048 / width
    vs = np.ascontiguousarray(v * s, np.float32)
    try:
        rig = nat.MouthRig(vs, [int(i) for i in lips])
    except ValueError as exc:
        raise B.BakeError(f"'{ch.name}': cannot build a mouth rig: {exc}") from exc
    moved = rig.animate(np.eye(len(RIG_CHANNELS), dtype=np.float32), len(vs)) - vs[None]
    out = {}
    for c, d in zip(RIG_CHANNELS, moved):
        out[f"{RIG_KEY_PREFIX}{c}"] = ((d.astype(np.float64) / s) @ np.linalg.inv(rot).T).astype(np.float32)
    return out


# --- the model's side ---------------------------------------------------------------------

def model_head(model, head=None) -> tuple[np.ndarray, np.ndarray]:
    """(rest (N, 3), lips) of the model's own head: ``head`` (an (N, 3) array, or a mesh
    file with the model's topology) or, for a model of the demo head's vertex count, the
    demo head. BakeError otherwise."""
    if head is None:
        demo = nat.demo_head()
        if len(demo["vertices"]) != model.num_vertices:
            raise B.BakeError(f"retargeting needs the model's own head: the model has {model.num_vertices} "
                              f"vertices, not the demo head's {len(demo['vertices'])}; give its template "
                              "mesh (--model-head FILE, e.g. FLAME_sample.ply for a FLAME model)")
        return np.asarray(demo["vertices"], np.float32), np.asarray(demo["mouth_loop"], np.int32)
    if isinstance(head, (str, os.PathLike)):
        try:
            v, f = nat.read_mesh(os.fspath(head))
        except (ValueError, OSError) as exc:
            raise B.BakeError(f"model head {head}: {exc}") from exc
    else:
        v, f = np.asarray(head, np.float32), None
    v = B.check_template(model, v)
    if f is None:
        raise B.BakeError("the model's head needs faces to find its mouth: give a mesh file")
    try:
        loop = nat.find_mouth_loop(v, f)
    except ValueError as exc:
        raise B.BakeError(f"the model's head: {exc}") from exc
    return v, np.asarray(loop, np.int32)


def model_measures(bake_plan: "B.BakePlan", head_lips) -> np.ndarray:
    """(J, M) measures of the model's prediction per scene frame. The measures are linear in
    the vertices, so they come from the bias and the basis columns: m_j = m(bias) + m(basis) c_j."""
    rest = bake_plan.template
    lm = _landmarks(rest, head_lips, "the model's head")
    n = bake_plan.num_vertices
    fields = np.concatenate([bake_plan.bias.reshape(1, n, 3),
                             bake_plan.basis.T.reshape(-1, n, 3)]).astype(np.float32)
    m = np.asarray(nat.measure_displacements(lm, np.ascontiguousarray(fields)), np.float64)
    return (m[0][None] + bake_plan.coefficients.astype(np.float64) @ m[1:]).astype(np.float32)


# --- the plan -----------------------------------------------------------------------------

@dataclass
class RetargetPlan:
    """What a retargeting bake writes: the weights of shape keys per scene frame.

    weights   (J, K) float32 in [0, 1], column k drives ``keys[k]``
    create    {name: (N, 3) displacement} keys the bake adds first (the rig target), else {}
    """
    target: str
    start_frame: int
    scene_fps: float
    keys: list
    weights: np.ndarray
    template: np.ndarray
    create: dict
    lips_source: str
    chosen: str
    ignored: list
    effects: np.ndarray      # (M, K) measures of each key at 1
    targets: np.ndarray      # (J, M) the model's measures (times the strength)
    fit: np.ndarray          # (J, M) the character's measures from the weights
    solve: dict
    bake: "B.BakePlan"
    strength: float = 1.0
    smoothing: float = 1.0
    symmetric: bool = True
    mode: str = "retarget"

    @property
    def num_frames(self) -> int:
        return int(self.weights.shape[0])

    @property
    def end_frame(self) -> int:
        return self.start_frame + self.num_frames - 1

    @property
    def duration_s(self) -> float:
        return self.bake.duration_s

    @property
    def audio(self):
        return self.bake.audio

    def frames(self) -> np.ndarray:
        return self.start_frame + np.arange(self.num_frames, dtype=np.float64)

    def summary(self) -> dict:
        s = self.bake.summary()
        s.update(mode=self.mode, target=self.target, driven=list(self.keys), lips=self.lips_source,
                 key_choice=self.chosen, ignored=list(self.ignored), strength=self.strength,
                 smoothing=self.smoothing, symmetric=self.symmetric,
                 solve={k: v for k, v in self.solve.items() if k != "weights"})
        return s


def _key_effects(ch: Character, names, deltas, lm, rot, width) -> tuple[np.ndarray, list, list, list]:
    """(M, K) effects of the keys ``names``; the names kept and those left out (moving the
    face but not the mouth). BakeError for a key that moves nothing at all."""
    cols, kept, ignored, still = [], [], [], []
    for name in names:
        d = np.asarray(deltas[name], np.float64)
        if d.shape != ch.rest.shape:
            raise B.BakeError(f"'{ch.name}': shape key '{name}' has {len(d)} vertices, the mesh {len(ch.rest)}")
        if not np.isfinite(d).all():
            raise B.BakeError(f"'{ch.name}': shape key '{name}' has non-finite positions")
        if np.abs(d @ rot.T).max(initial=0.0) <= MOVE_EPS * width:
            still.append(name)
            continue
        m = np.asarray(nat.measure_displacements(lm, np.ascontiguousarray((d @ rot.T)[None], np.float32)))[0]
        if np.abs(m).max() < MOUTH_EPS:
            ignored.append(name)
            continue
        cols.append(m)
        kept.append(name)
    return (np.stack(cols, 1) if cols else np.zeros((len(nat.MEASURE_NAMES), 0))), kept, ignored + still, still


def plan_retarget(model, character: Character, *, target: str = "keys", keys=None, audio=None,
                  features=None, subject=None, sentence=None, style=None, scene_fps: float = 24.0,
                  start_frame: int = 1, strength: float = 1.0, smoothing: float = 1.0,
                  symmetric: bool = True, model_head_mesh=None, threads: int = 0, seal=None,
                  transcript: Optional[str] = None, progress: Optional[Callable[[int, int], None]] = None,
                  cancel: Optional[Callable[[], bool]] = None) -> RetargetPlan:
    """Predicts on the model's head and fits the character's keys: a RetargetPlan.

    target     "keys" (the character's own keys, chosen by ``keys``: see match_keys) or
               "rig" (the mouth rig's six channel keys, built on the character)
    strength   scales the model's measures (1: as predicted), 0 .. 3
    smoothing  weight of the temporal smoothness term, relative to the default (0: none), 0 .. 10
    symmetric  left and right keys of a pair share one weight
    seal, transcript  the lip seal's phoneme timing or the clip's words (plan_bake), applied
               to the prediction on the model's head before the fit
    Raises BakeError for refused inputs (no mouth, no keys, keys that move nothing, ...)."""
    if target not in ("keys", "rig"):
        raise B.BakeError(f"retarget target '{target}' is not keys or rig (topology bakes go through plan_bake)")
    for what, value, lo, hi in (("strength", strength, 0.0, 3.0), ("smoothing", smoothing, 0.0, 10.0)):
        if not (isinstance(value, (int, float)) and np.isfinite(value) and lo <= value <= hi):
            raise B.BakeError(f"{what} {value!r} must be a number in {lo:g} .. {hi:g}")
    rest = np.asarray(character.rest, np.float32)
    if rest.ndim != 2 or rest.shape[1] != 3 or len(rest) == 0:
        raise B.BakeError(f"'{character.name}': the mesh has no vertices")
    if not np.isfinite(rest).all():
        raise B.BakeError(f"'{character.name}': the mesh has non-finite vertex positions")
    lips, source = find_lips(character)
    rot = to_head(character, lips)
    rest_h = (rest.astype(np.float64) @ rot.T).astype(np.float32)
    lm = _landmarks(rest_h, lips, character.name)
    width = float(lm.width)

    if target == "rig":
        create = rig_keys(character, lips)
        deltas, names, chosen = create, list(create), "mouth rig"
    else:
        create = {}
        names, chosen = match_keys(list(character.keys), keys)
        deltas = character.keys
    effects, kept, ignored, still = _key_effects(character, names, deltas, lm, rot, width)
    explicit = chosen == "chosen keys"
    if still and (explicit or not kept):
        raise B.BakeError(f"'{character.name}': shape key{'s' if len(still) > 1 else ''} "
                          f"{', '.join(repr(s) for s in still)} move{'' if len(still) > 1 else 's'} nothing "
                          "(equal to the rest shape); sculpt them or leave them out")
    if not kept:
        raise B.BakeError(f"'{character.name}': none of the keys ({', '.join(names[:8])}) moves the mouth")

    if not isinstance(model, B.Model):
        model = B.load_model(model)
    head, head_lips = model_head(model, model_head_mesh)
    bp = B.plan_bake(model, head, audio=audio, features=features, subject=subject, sentence=sentence,
                     style=style, scene_fps=scene_fps, start_frame=start_frame, mode="basis",
                     threads=threads, progress=progress, cancel=cancel, seal=seal, transcript=transcript,
                     mouth_loop=head_lips)
    targets = model_measures(bp, head_lips) * np.float32(strength)

    groups = symmetric_pairs(kept) if symmetric else [(i,) for i in range(len(kept))]
    tied = np.stack([effects[:, list(g)].sum(1) for g in groups], 1)
    omega = [DEFAULT_MEASURE_WEIGHTS.get(n, 1.0) for n in nat.MEASURE_NAMES]
    rho = None if bp.seal_weights is None else 1.0 + (SEAL_FRAME_WEIGHT - 1.0) * bp.seal_weights
    result = nat.solve_weights(tied.astype(np.float64), np.ascontiguousarray(targets, np.float32),
                               smoothness=0.05 * smoothing * (scene_fps / 24.0) ** 2,
                               ridge=1e-4, measure_weights=omega, cancel=cancel, frame_weights=rho)
    w_tied = np.asarray(result["weights"], np.float32)
    weights = np.zeros((len(w_tied), len(kept)), np.float32)
    for gi, g in enumerate(groups):
        for k in g:
            weights[:, k] = w_tied[:, gi]
    fit = (weights.astype(np.float64) @ effects.T).astype(np.float32)
    return RetargetPlan(
        target=target, start_frame=bp.start_frame, scene_fps=bp.scene_fps, keys=kept, weights=weights,
        template=rest, create={k: v for k, v in create.items()}, lips_source=source, chosen=chosen,
        ignored=ignored, effects=effects.astype(np.float32), targets=targets, fit=fit,
        solve={k: result[k] for k in ("sweeps", "objective", "converged")}, bake=bp,
        strength=float(strength), smoothing=float(smoothing), symmetric=bool(symmetric))
