"""The interactive bake's prediction thread, without a window (runs in the bpy module too).

The Bake button's invoke() predicts in baking.BackgroundPrediction and writes the plan
with baking.apply when the thread is done; only the timer, progress bar and Esc key need
a window (test_modal.py). Here the same object is driven directly: a finished prediction
bakes exactly, a cancel stops the prediction itself and writes nothing, an error in the
thread comes back with its message, and a rest shape edited while it ran is refused.

    blender -b --factory-startup --python-exit-code 1 -P blender_tests/test_background.py -- --fixtures DIR
    python blender_tests/test_background.py -- --fixtures DIR      (a Python with bpy)
"""
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402

import harness as h  # noqa: E402

bpy = h.bpy
FX = h.Fixtures(h.parse_args().fixtures)
TMP = tempfile.mkdtemp(prefix="gdpnet_background_")
Job = h.gdpnet_blender.baking.BackgroundPrediction


def _wait(job):
    h.check(job.wait(120), "the prediction thread did not finish")


def test_finished_prediction_bakes_exactly():
    scene = h.empty_scene(30, 1.001)
    obj = h.demo_head()
    before = h.snapshot()
    job = Job(obj, model=FX.model, audio=FX.speech, style="bob", mode="per-frame", start_frame=4)
    h.assert_same(before, h.snapshot(), "while the prediction runs")  # the thread writes nothing
    _wait(job)
    h.check(job.done == job.total > 1 and job.fraction == 1.0, f"progress {job.done}/{job.total}")
    h.check(not job.stopped_by_cancel(), "stopped without a cancel")
    rec = h.gdpnet_blender.apply(obj, job.plan(), scene=scene)
    ref = h.expected(FX.model, h.gdpnet.demo_head()["vertices"], 30 / 1.001, style="bob", audio=FX.speech)
    h.check(rec["frames"] == len(ref) and rec["start_frame"] == 4, f"record {rec['frames']} frames")
    err, at = h.max_error(obj, ref, 4)
    h.check(err <= h.TOL, f"max error {err:.3g} m at frame {at}")


def test_cancel_stops_the_prediction_and_writes_nothing():
    obj = h.demo_head()
    h.gdpnet_blender.bake(obj, FX.model, audio=FX.speech, start_frame=2)  # a bake to keep
    before = h.snapshot()
    long = os.path.join(TMP, "long.npy")  # 200 s of windows: the prediction is still running below
    np.save(long, np.random.default_rng(0).normal(0, 1, (12000, 16, 40)).astype(np.float32))
    job = Job(obj, model=FX.model, features=long)
    job.cancel()
    _wait(job)
    h.check(job.stopped_by_cancel(), "the prediction did not stop on the cancel request")
    h.raises(h.gdpnet.Cancelled, job.plan)
    h.assert_same(before, h.snapshot(), "after a cancelled background prediction")
    # a cancel that comes after the prediction finished still writes nothing
    job = Job(obj, model=FX.model, audio=FX.speech)
    _wait(job)
    job.cancel()
    h.raises(h.gdpnet.Cancelled, job.plan)
    h.assert_same(before, h.snapshot(), "after a cancel once the prediction had finished")


def test_errors_come_back_from_the_thread():
    obj = h.demo_head()
    job = Job(obj, model=FX.model, features=FX.path("ds.npy"))
    _wait(job)
    h.raises(h.core.BakeError, job.plan, match="ds.npy holds 'deepspeech' (29 features)")
    # refused before a thread starts: not a mesh
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    bpy.context.scene.collection.objects.link(cam)
    h.raises(h.core.BakeError, Job, cam, model=FX.model, audio=FX.speech, match="not a mesh")
    # the rest shape changed while the thread ran: apply refuses the stale plan
    job = Job(obj, model=FX.model, audio=FX.speech)
    _wait(job)
    obj.data.vertices[0].co.x += 0.01
    before = h.snapshot()
    h.raises(h.core.BakeError, h.gdpnet_blender.apply, obj, job.plan(), match="rest shape of 'head' changed")
    h.assert_same(before, h.snapshot(), "after refusing a stale plan")


try:
    h.main(globals())
finally:
    shutil.rmtree(TMP, ignore_errors=True)
