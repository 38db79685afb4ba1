"""Exactness of the bake (docs/spec.md §6): at every integer frame the evaluated mesh
equals the native prediction within 1e-5 m, for each scene rate (24, 25, 30000/1001, 30,
50, 60).

    blender -b --factory-startup --python-exit-code 1 -P blender_tests/test_exact.py -- \
        --fixtures DIR --mode basis|per-frame
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402

import harness as h  # noqa: E402

ARGS = h.parse_args([(("--mode",), dict(choices=("basis", "per-frame"), required=True))])
FX = h.Fixtures(ARGS.fixtures)
START = {24: 1, 25: -3, 30: 101, 50: 0, 60: 7}


def _bake_at(fps, base):
    scene = h.empty_scene(fps, base)
    obj = h.demo_head()
    start = START[fps] + (1 if base != 1.0 else 0)
    rec = h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, mode=ARGS.mode, style="carol",
                                start_frame=start, fit_range=True)
    return scene, obj, rec, start


def _check_rate(fps, base):
    scene, obj, rec, start = _bake_at(fps, base)
    rate = fps / base
    head = h.gdpnet.demo_head()["vertices"]
    ref = h.expected(FX.model, head, rate, style="carol", audio=FX.speech)
    h.check(rec["frames"] == len(ref), f"{rec['frames']} frames baked, {len(ref)} expected")
    fitted = (scene.frame_start, scene.frame_end)
    h.check(fitted == (max(start, 0), start + len(ref) - 1), f"frame range {fitted} not fitted")
    h.check((start < 0) == any("frame 0" in w for w in rec["warnings"]), "warning about frame 0")
    err, at = h.max_error(obj, ref, start)
    h.check(err <= h.TOL, f"{fps}/{base} fps: max error {err:.3g} m at frame {at}")
    moved = float(np.abs(ref - head).max())
    h.check(moved > 1e-3, f"the prediction hardly moves ({moved}): the test would not see a wrong bake")
    # The sound strip starts at the bake's start frame (a Blender without audio has none and
    # the record says so).
    strips = [s for s in h.compat.strips_all(scene) if s.name.startswith("gdpnet:")]
    if h.compat.has_audio():
        h.check(len(strips) == 1 and strips[0].frame_start == start and rec["strip"] is not None,
                f"sound strips {[(s.name, s.frame_start) for s in strips]}, start {start}")
    else:
        h.check(strips == [] and rec["strip"] is None and any("without audio" in w for w in rec["warnings"]),
                f"no audio: strips {[s.name for s in strips]}, warnings {rec['warnings']}")
    return obj, rec, start, ref


def _check_layout(obj, rec, start):
    key = obj.data.shape_keys
    ours = [kb for kb in key.key_blocks if kb.name.startswith("gdpnet:")]
    h.check([kb.name for kb in ours] == rec["keys"], "record and keys differ")
    action = h.bpy.data.actions[rec["action"]]
    h.check(key.animation_data.action is None, "the bake must not take the active action slot")
    track = key.animation_data.nla_tracks[rec["track"]]
    h.check(track.strips[0].action == action, "the NLA strip plays another action")
    h.check(h.compat.id_types(action) == ("KEY",), f"the action is for {h.compat.id_types(action)}, not the Key")
    if h.compat.is_layered(action):  # one slot for the Key, and the NLA strip plays through it
        slot = action.slots[0]
        h.check(track.strips[0].action_slot == slot, "the NLA strip plays no slot of the action")
        h.check(len(action.layers) == 1 and len(action.layers[0].strips) == 1, "one layer, one keyframe strip")
    fcurves = h.compat.fcurves(action)
    h.check([fc.data_path for fc in fcurves] == [f'key_blocks["{n}"].value' for n in rec["keys"]],
            "one F-curve per key, in the record's order")
    for fc in fcurves:
        h.check(all(kp.interpolation == "LINEAR" for kp in fc.keyframe_points), f"{fc.data_path}: not linear")
        h.check(fc.group is not None and fc.group.name == "GDPnet", f"{fc.data_path}: not in the GDPnet group")
    if ARGS.mode == "basis":
        model = h.gdpnet.Model.load(FX.model)
        h.check(len(ours) == model.config.num_coeffs + 1, f"{len(ours)} keys for {model.config.num_coeffs} columns")
        for fc in fcurves[1:]:
            co = np.empty(2 * len(fc.keyframe_points), np.float32)
            fc.keyframe_points.foreach_get("co", co)
            h.check(len(co) // 2 == rec["frames"], "one key per frame")
            h.check(np.abs(co[1::2]).max() <= 1.0, "values beyond the [-1, 1] sliders")
        h.check(all((kb.slider_min, kb.slider_max) == (-1.0, 1.0) for kb in ours), "slider range")
    else:
        h.check(len(ours) == rec["frames"], "one key per frame")
        # exactly the frame's own key is at 1, the others at 0
        for j in (0, 1, rec["frames"] // 2, rec["frames"] - 1):
            h.bpy.context.scene.frame_set(start + j)
            on = [kb.name for kb in ours if kb.value != 0.0]
            h.check(on == [ours[j].name] and ours[j].value == 1.0, f"frame {start + j}: keys on {on}")
        h.bpy.context.scene.frame_set(start - 1)
        h.check(all(kb.value == 0.0 for kb in ours), "a key is on before the bake")


def _test(fps, base):
    def test():
        obj, rec, start, ref = _check_rate(fps, base)
        _check_layout(obj, rec, start)
        if fps == 24:  # between frames the mesh is the linear blend of the two frames
            mid = h.evaluated(obj, start + 3, subframe=0.25)
            want = 0.75 * ref[3] + 0.25 * ref[4]
            h.check(np.abs(mid - want).max() <= h.TOL, "half-frame blend")
    test.__name__ = f"test_rate_{fps}_{base:g}"
    return test


for _fps, _base in h.RATES:
    globals()[f"test_rate_{_fps}_{str(_base).replace('.', '_')}"] = _test(_fps, _base)

h.main(globals())
