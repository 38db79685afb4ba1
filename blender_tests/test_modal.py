"""The interactive bake in a real window (needs a display: CTest runs it under xvfb-run).

    xvfb-run -a blender --factory-startup --enable-event-simulate --python-exit-code 1 -P blender_tests/test_modal.py -- --fixtures DIR

Invokes the Bake operator from a 3D viewport ('INVOKE_DEFAULT': prediction in a thread,
progress, Esc), once to the end (then one undo step must restore the scene) and once
cancelled with an Esc event; quits with exit status 1 on any failure.
"""
import os
import shutil
import sys
import tempfile
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bpy  # noqa: E402
import numpy as np  # noqa: E402

import harness as h  # noqa: E402

FX = h.Fixtures(h.parse_args().fixtures)
TMP = tempfile.mkdtemp(prefix="gdpnet_modal_")
state = {"step": 0, "failed": None, "waited": 0}


def view3d():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                region = next(r for r in area.regions if r.type == "WINDOW")
                return dict(window=window, area=area, region=region, screen=window.screen)
    raise AssertionError("no 3D viewport")


def finish(failure=None):
    if failure:
        print(f"FAIL test_modal\n{failure}", flush=True)
    else:
        print("PASS test_modal", flush=True)
    shutil.rmtree(TMP, ignore_errors=True)
    os._exit(1 if failure else 0)  # Blender with a window has no clean exit code otherwise


def setup():
    h.gdpnet_blender.register()
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    obj = h.demo_head()
    obj.select_set(True)
    s = bpy.context.scene.gdpnet
    s.model_path, s.audio_path, s.style, s.start_frame = FX.model, FX.speech, "bob", 2
    s.mode = "PER_FRAME"
    return obj


def tick():
    try:
        ctx = view3d()
        obj = bpy.data.objects.get("head")
        if state["step"] == 0:
            setup()
            ctx["area"].spaces[0].show_region_ui = True
            with bpy.context.temp_override(**ctx):
                bpy.ops.ed.undo_push(message="before the bake")
            state["before_bake"] = h.snapshot()
            with bpy.context.temp_override(**ctx):
                r = bpy.ops.gdpnet.bake("INVOKE_DEFAULT")
            h.check(r == {"RUNNING_MODAL"}, f"invoke returned {r}")
            state["step"] = 1
        elif state["step"] == 1:  # wait for the modal bake to write the keys
            rec = h.gdpnet_blender.record(obj)
            if rec is None:
                state["waited"] += 1
                h.check(state["waited"] < 300, "the modal bake did not finish")
                return 0.1
            ref = h.expected(FX.model, h.gdpnet.demo_head()["vertices"], 24.0, style="bob", audio=FX.speech)
            err, at = h.max_error(obj, ref, 2)
            h.check(err <= h.TOL, f"modal bake: max error {err} at frame {at}")
            # one bake = one undo step: a single undo restores the scene before it
            with bpy.context.temp_override(**ctx):
                bpy.ops.ed.undo()
            h.assert_same(state["before_bake"], h.snapshot(), "after undoing the bake")
            obj = bpy.data.objects["head"]
            h.check(h.gdpnet_blender.record(obj) is None, "the undone bake left its record")
            # ten minutes of input, so that the prediction is still running when Esc comes
            long = os.path.join(TMP, "long.npy")
            np.save(long, np.random.default_rng(0).normal(0, 1, (36000, 16, 40)).astype(np.float32))
            s = bpy.context.scene.gdpnet
            s.source, s.features_path, s.mode = "FEATURES", long, "BASIS"
            state["before"] = h.snapshot()
            with bpy.context.temp_override(**ctx):
                r = bpy.ops.gdpnet.bake("INVOKE_DEFAULT")
            h.check(r == {"RUNNING_MODAL"}, f"second invoke returned {r}")
            # Esc: the operator's modal() sets the cancel flag the prediction polls
            ctx["window"].event_simulate(type="ESC", value="PRESS")
            state["step"], state["waited"] = 2, 0
        elif state["step"] == 2:
            state["waited"] += 1
            if state["waited"] < 30:
                return 0.1
            h.assert_same(state["before"], h.snapshot(), "after an Esc-cancelled bake")
            h.check(h.gdpnet_blender.record(obj) is None, "the cancelled bake left a record")
            finish()
        return 0.1
    except Exception:  # noqa: BLE001
        finish(traceback.format_exc())


bpy.app.timers.register(tick, first_interval=1.0)
