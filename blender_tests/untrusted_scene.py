"""Helper of test_headless.py: a .blend that runs Python when it is opened with scripts
allowed (a text block registered as a module writes a marker file), and the two ways of
opening it.

    ... -P untrusted_scene.py -- make SCENE MARKER    write the .blend
    ... -P untrusted_scene.py -- open SCENE           open it as Blender does by default, with
                                                      Auto Run Python Scripts allowed
    ... -P untrusted_scene.py -- bake ARGS...         the headless bake (scripts/bake.py ARGS),
                                                      with Auto Run Python Scripts allowed
"""
import os
import runpy
import sys

import bpy

args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
mode, rest = args[0], args[1:]
if mode == "make":
    scene, marker = rest
    bpy.ops.wm.read_factory_settings(use_empty=True)
    text = bpy.data.texts.new("payload.py")
    text.write(f"open({marker!r}, 'w').write('ran')\n")
    text.use_module = True  # "Register": run whenever the file is loaded with scripts allowed
    bpy.ops.wm.save_as_mainfile(filepath=scene)
else:
    # the user preference a render farm may have set
    bpy.context.preferences.filepaths.use_scripts_auto_execute = True
    if mode == "open":
        bpy.ops.wm.open_mainfile(filepath=rest[0], load_ui=False)
    else:
        here = os.path.dirname(os.path.abspath(__file__))
        sys.argv = [sys.argv[0], "--", *rest]
        runpy.run_path(os.path.join(os.path.dirname(here), "scripts", "bake.py"), run_name="__main__")
