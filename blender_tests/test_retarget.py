"""Retargeting onto characters' own shape keys and onto a built mouth rig (docs/retarget.md).

Four characters made in code (gdpnet.characters; none from FLAME data): the demo head with
ARKit-style keys (in Blender's z-up frame), a re-meshed head with viseme keys, a
closed-mouth head with a painted ``gdpnet_lips`` group, a head without keys (the rig
target; ten times the size, z up). Each is baked with the shipped ready model and a
sentence, and checked:

* the evaluated mesh equals the basis plus the weighted keys at every frame (1e-5 m);
* its lip gap follows the model's (correlation >= 0.95 over the sentence);
* the lips close at /m b p/ where the model closes them (gap within 15% of its range above
  its least, and at most 10% of the range wider than the model's) and open at the
  open vowels; left and right stay symmetric;
* baked again with the lip seal (gdpnet.lipseal, from the sentence's phoneme file), the
  lips close at every /m b p/ (within 15% of the range);
* the user's keys, their values and their action are as before after Clear.

    blender -b --factory-startup --python-exit-code 1 -P blender_tests/test_retarget.py -- --fixtures DIR
"""
import os
import sys
import wave

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402

import harness as h  # noqa: E402

bpy = h.bpy
FX = h.Fixtures(h.parse_args().fixtures)
from gdpnet import characters, phonemes, retarget  # noqa: E402
from gdpnet import _native as nat  # noqa: E402
from gdpnet_blender import baking  # noqa: E402

TEXT = "My mother bought a warm pie for the boy, who saw a blue moon."
FPS = 30
BILABIAL = {"m", "b", "p"}
OPEN = {"a", "ɑ", "ɑː", "æ", "aɪ", "aʊ", "ɔ", "ɔː", "ɒ"}


def _ready_model():
    """The shipped ready model (trained on the demo head): the characters are baked with it."""
    return h.gdpnet.ready_model_path()


_SENTENCE = {}


def sentence():
    """(wav path, phonemes [(ipa, start_s)], duration) of TEXT, spoken once per run."""
    if not _SENTENCE:
        utt = nat.synthesize(TEXT)
        x = np.clip(np.asarray(utt["samples"], np.float64), -1, 1)
        path = os.path.join(FX.dir, "retarget_sentence.wav")
        with wave.open(path, "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(int(utt["sample_rate"]))
            w.writeframes(np.round(x * 32767).astype("<i2").tobytes())
        _SENTENCE.update(path=path, phonemes=[(p[0], float(p[1])) for p in utt["phonemes"]],
                         seconds=len(x) / utt["sample_rate"])
    return _SENTENCE


def frames_of(kinds, start_frame=1):
    """Scene frames in the middle of each phoneme of ``kinds`` as the corpus the model
    learned from animates it: the articulation leads the sound by 50 ms, but the lips are
    shut while a bilabial's closure sounds (the holds of gdpnet.phonemes.candidates)."""
    s = sentence()
    ph = s["phonemes"]
    if kinds is BILABIAL:
        return [start_frame + c["k"] for c in phonemes.candidates(ph, FPS, ("bilabial",), s["seconds"])]
    out = []
    for i, (ipa, t0) in enumerate(ph):
        t1 = ph[i + 1][1] if i + 1 < len(ph) else s["seconds"]
        seg = ipa.strip("ˈˌː")
        if seg in kinds or ipa in kinds:
            out.append(start_frame + int(round(((t0 + t1) / 2 - 0.05) * FPS)))
    return out


def make_character(ch):
    """A mesh object with Basis + the character's keys (and lips group): the user's data."""
    obj = h.mesh_object(ch["name"], ch["vertices"], ch["faces"])
    if ch["keys"]:
        obj.shape_key_add(name="Basis", from_mix=False)
        for name, co in ch["keys"].items():
            kb = obj.shape_key_add(name=name, from_mix=False)
            kb.data.foreach_set("co", np.asarray(co, np.float32).reshape(-1))
            kb.value = 0.0
    if ch["lips_group"] is not None:
        vg = obj.vertex_groups.new(name=retarget.LIPS_GROUP)
        vg.add([int(i) for i in ch["lips_group"]], 1.0, "REPLACE")
    return obj


def user_animation(obj):
    """The user's own animation: a value on one key and an action keying another key
    that the bake does not drive (the first non-mouth key), when there are keys."""
    key = obj.data.shape_keys
    if key is None:
        return None
    names = [kb.name for kb in key.key_blocks][1:]
    other = next((n for n in names if "eye" in n.lower() or "blink" in n.lower()), None)
    if other is not None:
        kb = key.key_blocks[other]
        for f, v in ((1, 0.0), (20, 1.0), (40, 0.0)):
            kb.value = v
            kb.keyframe_insert("value", frame=f)
        key.animation_data.action.name = "user blink"
    first = key.key_blocks[names[0]]
    first.value = 0.25  # a static value the bake must give back
    return other


def weights_at(obj, rec, frame):
    """{key: value} of the driven (or created) keys at a frame, as Blender evaluates them."""
    bpy.context.scene.frame_set(frame)
    key = obj.data.shape_keys
    return {n: key.key_blocks[n].value for n in (rec["driven"] or rec["keys"])}


def phoneme_file():
    """TEXT's phoneme timing as the lip seal reads it (a file of gdpnet.phonemes.write_phonemes)."""
    s = sentence()
    path = os.path.join(os.path.dirname(s["path"]), "sentence.phonemes.json")
    if not os.path.isfile(path):
        phonemes.write_phonemes(path, {"text": TEXT, "seconds": s["seconds"],
                                       "phonemes": [(p, t, False) for p, t in s["phonemes"]]})
    return path


def check_character(ch, expect_target, target="auto", seal=False):
    """Bakes ``ch`` and checks it (the module docstring); ``seal``: with the lip seal from the
    sentence's phoneme timing, where every bilabial must close (within 15% of the range)."""
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    obj = make_character(ch)
    other = user_animation(obj)
    before = h.snapshot()
    s = sentence()
    plan = baking.prepare(obj, model=_ready_model(), audio=s["path"], scene=scene, start_frame=1, target=target,
                          seal=phoneme_file() if seal else None)
    name = ch["name"] + (" (lip seal)" if seal else "")
    if seal:
        got = plan.bake.seal or {}
        h.check(got.get("bilabials") == len(frames_of(BILABIAL)), f"{name}: the seal's record {got}")
    h.check(plan.mode == "retarget" and plan.target == expect_target,
            f"{name}: target {getattr(plan, 'target', plan.mode)}, expected {expect_target}")
    rec = baking.apply(obj, plan, scene=scene)
    key = obj.data.shape_keys
    basis = h.key_data(key.reference_key).reshape(-1, 3).astype(np.float64)
    driven = rec["driven"] or rec["keys"]
    deltas = {n: h.key_data(key.key_blocks[n]).reshape(-1, 3) - basis for n in driven}
    static = [(kb, h.key_data(kb).reshape(-1, 3) - basis)
              for kb in key.key_blocks if kb != key.reference_key and kb.name not in driven]

    to_head, rest_h, lips = _head_map(obj)
    lm = nat.mouth_landmarks(rest_h, lips)
    gaps, worst, asym = [], 0.0, []
    for j in range(plan.num_frames):
        f = plan.start_frame + j
        w = weights_at(obj, rec, f)
        ev = h.evaluated(obj, f).astype(np.float64)
        want = basis + sum(w[n] * deltas[n] for n in driven)
        for kb, d in static:  # the user's other keys at their evaluated values
            want = want + kb.value * d
        worst = max(worst, float(np.abs(ev - want).max()))
        m = nat.measure_displacements(lm, np.ascontiguousarray(((ev - basis) @ to_head.T)[None], np.float32))[0]
        gaps.append(m[0])
        asym.append(m[nat.MEASURE_NAMES.index("corner_asymmetry")])
    h.check(worst <= h.TOL, f"{name}: evaluated mesh differs from basis + weighted keys by {worst:.2e} m")
    gaps = np.asarray(gaps)
    model_gap = plan.targets[:, 0]
    r = float(np.corrcoef(gaps, model_gap)[0, 1])
    h.check(r >= 0.95, f"{name}: lip-gap correlation with the model {r:.3f} < 0.95")
    lo, span = gaps.min(), np.ptp(gaps)
    mlo, mspan = model_gap.min(), np.ptp(model_gap)
    # Each closure at the model's most closed frame within one frame of the closure's middle
    # (the solve's smoothness term spreads a release over neighbouring frames: on a frame in
    # the middle of one the character may trail the model by a few per cent of the range).
    closures = [min(range(max(1, f - 1), min(len(model_gap), f + 1) + 1), key=lambda k: model_gap[k - 1])
                for f in frames_of(BILABIAL)]
    bil = [(gaps[f - 1] - lo) / span for f in closures]
    mbil = [(model_gap[f - 1] - mlo) / mspan for f in closures]
    opn = [(gaps[f - 1] - lo) / span for f in frames_of(OPEN)]
    print(f"{name}: {len(plan.keys)} keys, lip-gap r {r:.3f}; the character's gap at the {len(bil)} "
          f"bilabials {min(bil):.0%}-{max(bil):.0%} of its range (the model's {min(mbil):.0%}-{max(mbil):.0%}, "
          f"{sum(b <= 0.15 for b in bil)} within 15%), at the {len(opn)} open vowels {min(opn):.0%}-{max(opn):.0%}")
    for f in closures:
        rel, mrel = (gaps[f - 1] - lo) / span, (model_gap[f - 1] - mlo) / mspan
        # the closures the model makes survive: the character's gap there, in its range, is
        # within 15% of the range where the model's is, and no wider than the model's + 10%
        # (the smoothness term rounds a closure of one or two frames by a few per cent); with
        # the seal every bilabial is within 15% (a character's own keys may not shut as
        # tightly as the model's head: the closed head's stop at 2-10%)
        h.check(rel <= 0.15 or (mrel > 0.15 and not seal),
                f"{name}: the model closes at the bilabial frame {f} ({mrel:.0%} of its range) but the "
                f"character opens to {rel:.0%}" if mrel <= 0.15 else
                f"{name}: the lip seal leaves the bilabial frame {f} open ({rel:.0%} of the range)")
        h.check(rel <= mrel + 0.10 or (seal and rel <= 0.15),
                f"{name}: at the bilabial frame {f} the character's gap is {rel:.0%} of its range, the "
                f"model's {mrel:.0%}")
    opens = frames_of(OPEN)
    h.check(opens and np.mean([(gaps[f - 1] - lo) / span for f in opens]) >= 0.4,
            f"{name}: the open vowels do not open the mouth")
    h.check(float(np.abs(asym).max()) <= 0.05 * span + 1e-6,
            f"{name}: left and right differ (corner asymmetry {np.abs(asym).max():.4f})")
    for a, b in [g for g in retarget.symmetric_pairs(plan.keys) if len(g) == 2]:
        h.check(np.array_equal(plan.weights[:, a], plan.weights[:, b]),
                f"{name}: {plan.keys[a]} and {plan.keys[b]} have different weights")
    if other is not None:
        h.check(other not in driven, f"{name}: the bake drives the user's animated key {other}")
    baking.clear(obj, scene)
    h.assert_same(before, h.snapshot(), f"{name}: the user's data after Clear")
    return r


def _head_map(obj):
    """(3x3 map into the head frame, rest in the head frame, lips) of the object, as the
    plan measured it."""
    ch = baking.read_character(obj)
    lips, _ = retarget.find_lips(ch)
    m = retarget.to_head(ch, lips)
    rest_h = (np.asarray(ch.rest, np.float64) @ m.T).astype(np.float32)
    return m, rest_h, [int(i) for i in lips]


def test_arkit_head_keys():
    check_character(characters.to_blender(characters.arkit_head()), "keys")
    check_character(characters.to_blender(characters.arkit_head()), "keys", seal=True)


def test_remeshed_viseme_head():
    check_character(characters.viseme_head(), "keys")
    check_character(characters.viseme_head(), "keys", seal=True)


def test_closed_mouth_with_lips_group():
    check_character(characters.closed_head(), "keys")
    check_character(characters.closed_head(), "keys", seal=True)


def test_head_without_keys_gets_a_rig():
    check_character(characters.to_blender(characters.plain_head()), "rig", target="rig")
    check_character(characters.to_blender(characters.plain_head()), "rig", target="rig", seal=True)


def test_refusals():
    scene = bpy.context.scene
    s = sentence()
    model = _ready_model()
    # a closed mouth without the lips group
    ch = characters.closed_head()
    obj = make_character(dict(ch, lips_group=None))
    h.raises(ValueError, baking.prepare, obj, model=model, audio=s["path"], target="keys",
             match=retarget.LIPS_GROUP)
    # keys that move nothing
    ch = characters.arkit_head()
    obj = make_character(dict(ch, name="still", keys={"jawOpen": ch["keys"]["jawOpen"],
                                                      "mouthClose": ch["vertices"].copy()}))
    h.raises(ValueError, baking.prepare, obj, model=model, audio=s["path"], target="keys",
             keys="jawOpen,mouthClose", match="move")
    # a non-mesh
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    h.raises(ValueError, baking.prepare, cam, model=model, audio=s["path"], target="keys", match="not a mesh")
    # Edit Mode
    obj = make_character(characters.arkit_head())
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        h.raises(ValueError, baking.prepare, obj, model=model, audio=s["path"], target="keys", match="Edit Mode")
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    # no mouth at all: a flat sheet
    sheet = h.mesh_object("sheet", [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]])
    h.raises(ValueError, baking.prepare, sheet, model=model, audio=s["path"], target="rig", match="no mouth")


if __name__ == "__main__":
    h.main(globals())
