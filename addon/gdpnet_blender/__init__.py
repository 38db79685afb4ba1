"""GDPnet lipsync for Blender: bakes speech-driven facial animation as shape keys.

Sidebar panel: View3D > Sidebar > GDPnet. From a script (the same code as the panel's
Bake button and the headless command, see docs/blender.md):

    import gdpnet_blender
    gdpnet_blender.bake(obj, model="model.safetensors", audio="line.wav", mode="basis",
                        style="FaceTalk_170728_03272_TA", start_frame=1)
    gdpnet_blender.clear(obj)

Without ``style`` the bake uses the mean style (equal weights over the model's identities),
as the panel and the headless command do.

The maths (prediction, resampling, the layout of the keys) is gdpnet.bake, which runs
without Blender; this package only writes Blender data.
"""
# Licence: GPL-3.0-or-later (SPDX), as blender_manifest.toml says; the terms are in LICENSE.
# bl_info has no licence key.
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
    _compat = importlib.reload(_compat)  # noqa: F821
    baking = importlib.reload(baking)  # noqa: F821
    ui = importlib.reload(ui)  # noqa: F821
else:
    from . import _compat, _deps, baking, ui

bake = baking.bake
clear = baking.clear
record = baking.record
prepare = baking.prepare
apply = baking.apply



def check(argv=()) -> int:
    """Runs gdpnet's machine check (``python3 -m gdpnet check``) with the gdpnet package this
    add-on uses: CPU, glibc, the native module and what it was built for, the system
    libraries it pulled in, and one run of the core. Prints a report; returns 0 when this
    machine runs GDPnet. Headless::

        blender -b --python-exit-code 1 --python-expr \
            "import sys, gdpnet_blender as g; sys.exit(g.check())"   # legacy add-on (3.x)
        blender -b --python-exit-code 1 --python-expr \
            "import sys, bl_ext.user_default.gdpnet_blender as g; sys.exit(g.check())"  # extension
    """
    import importlib

    _deps.gdpnet()
    return importlib.import_module("gdpnet.check").main(list(argv))


__all__ = ["bake", "clear", "record", "prepare", "apply", "check", "register", "unregister"]


_registered = False


def register():
    global _registered
    ui.register()
    _registered = True
    _unregister_at_exit()


def unregister():
    global _registered
    ui.unregister()
    _registered = False


def _unregister_if_registered():
    if _registered:
        unregister()


def _unregister_at_exit():
    """In a Python that imported the bpy module (PyPI's bpy), operators, panels or dynamic
    enums still registered when the interpreter exits crash bpy 4.2 and hang bpy 4.5 on the
    way out: a pipeline that registers the add-on and ends without unregistering it gets
    it unregistered first (atexit runs it before bpy's own exit). The Blender program
    unregisters add-ons itself."""
    import atexit

    import bpy

    if not bpy.app.binary_path:
        atexit.unregister(_unregister_if_registered)
        atexit.register(_unregister_if_registered)
