"""Finding the gdpnet package (C++ core + Python) from inside Blender.

The zip built by scripts/build_addon.sh vendors gdpnet, native module included, in
``gdpnet_blender/vendor/gdpnet``; that folder is put at the front of ``sys.path`` and the
package is imported under its own name ``gdpnet`` (its imports are all relative, and one
process must load the native module once only: pybind11 refuses a second copy of the
same types). Without a vendored copy (running from the repository), an importable
``gdpnet`` is used (``PYTHONPATH=<repo>``). If some gdpnet is already imported, that one
is used.
"""
import os
import sys

VENDOR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "vendor")


def gdpnet():
    """The gdpnet package; ImportError with a hint when there is none."""
    if "gdpnet" not in sys.modules and os.path.isdir(os.path.join(VENDOR, "gdpnet")) \
            and VENDOR not in sys.path:
        sys.path.insert(0, VENDOR)
    try:
        import gdpnet as g
        import gdpnet.bake  # noqa: F401
    except ImportError as exc:
        raise ImportError(
            f"GDPnet: the gdpnet package cannot be imported ({exc}). Install the add-on from the zip "
            f"that scripts/build_addon.sh builds (it carries the native module), or run Blender with "
            f"PYTHONPATH set to the repository.") from exc
    return g


def core():
    """gdpnet.bake, the bpy-free half of the bake."""
    return gdpnet().bake


def retargeting():
    """gdpnet.retarget, the bpy-free half of a bake onto a character's own keys."""
    import importlib

    return importlib.import_module(gdpnet().__name__ + ".retarget")
