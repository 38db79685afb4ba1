"""Headless GDPnet bake from the repository, in Blender or in a Python with the bpy module:

    blender -b [scene.blend] --python-exit-code 1 -P scripts/bake.py -- \
        --model M.safetensors (--audio A | --features F | --batch-dir DIR | --list FILE) \
        (--mesh head.ply | --object NAME | --demo-head) --out out.blend [options]

    python scripts/bake.py [--] [--scene scene.blend] --model M.safetensors ... --out out.blend

The second form is for a Python where ``import bpy`` works (PyPI's ``bpy``, Blender as a
module, e.g. the environments of scripts/bpy_envs.sh); it has no ``blender FILE`` command
line, so ``--scene`` names the .blend to start from. Uses the add-on in addon/gdpnet_blender
and the gdpnet package of this checkout (or the add-on's vendored copy); the arguments are
gdpnet_blender/headless.py's (``--help``). With the add-on installed from its zip, run its
own copy instead: ``blender -b -P <scripts>/addons/gdpnet_blender/headless.py -- ...``.
"""
import os
import sys

_repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(_repo, "addon"))
sys.path.append(_repo)  # the checkout's gdpnet, unless one is importable already

from gdpnet_blender import headless  # noqa: E402

sys.exit(headless.main())
