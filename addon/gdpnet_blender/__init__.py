"""GDPnet lipsync for Blender: bakes speech-driven facial animation as shape keys.

Sidebar panel: View3D > Sidebar > GDPnet. From a script (the same code as the panel's
Bake button and the headless command, see docs/blender.md):

    import gdpnet_blender
    gdpnet_blender.bake(obj, model="model.safetensors", audio="line.wav", mode="basis",
                        style="FaceTalk_170728_03272_TA", start_frame=1)
    gdpnet_blender.clear(obj)

The maths (prediction, resampling, the layout of the keys) is gdpnet.bake, which runs
without Blender; this package only writes Blender data.
"""
bl_info = {
    "name": "GDPnet Lipsync",
    "author": "GDPnet for Blender",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > GDPnet",
    "description": "Speech-driven 3D facial animation baked as shape keys (GDPnet)",
    "category": "Animation",
}

if "baking" in locals():  # F8 / "Reload Scripts": reload the submodules in order
    import importlib

    _deps = importlib.reload(_deps)  # noqa: F821
    baking = importlib.reload(baking)  # noqa: F821
    ui = importlib.reload(ui)  # noqa: F821
else:
    from . import _deps, baking, ui

bake = baking.bake
clear = baking.clear
record = baking.record
prepare = baking.prepare
apply = baking.apply

__all__ = ["bake", "clear", "record", "prepare", "apply", "register", "unregister"]


def register():
    ui.register()


def unregister():
    ui.unregister()
