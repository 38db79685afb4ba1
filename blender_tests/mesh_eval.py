"""The evaluated mesh of an animated object, for the Blender tests.

Uses bpy and NumPy only, so the scripts that run where gdpnet and the add-on must not be
importable (check_saved.py, zip_check.py, the installed-extension check) share it with
harness.py.
"""
import bpy
import numpy as np


def evaluated(obj, frame, subframe=0.0):
    """(N, 3) float32 vertices of the evaluated mesh at a frame (plus subframe)."""
    scene = bpy.context.scene
    scene.frame_set(int(frame), subframe=subframe)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


def deviation(obj, ref, start, rest=None):
    """Over the frames start + j, j < len(ref): (largest |evaluated - ref[j]|, largest
    |evaluated - rest|); the second is 0.0 without ``rest``."""
    worst, moved = 0.0, 0.0
    for j in range(len(ref)):
        co = evaluated(obj, start + j)
        worst = max(worst, float(np.abs(co - ref[j]).max()))
        if rest is not None:
            moved = max(moved, float(np.abs(co - rest).max()))
    return worst, moved
