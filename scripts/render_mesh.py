"""Render a triangle mesh (PLY) to a PNG with Blender, for docs and visual checks.

Run with Blender (3.4 or later), not with python3:

    blender -b --factory-startup --python-exit-code 1 -P scripts/render_mesh.py -- \
        --mesh head.ply --out docs/images/demo_head.png [--size 512] [--engine workbench]

The mesh is read with plain Python (ascii and binary PLY, vertex x/y/z and face
lists), so the result does not depend on which PLY importer a Blender version has.
It is taken to follow FLAME's conventions (metres, y up, face towards +z) and is
turned to Blender's z-up frame, smooth-shaded, framed by a camera in a three-quarter
view from the front and lit by a key and a fill light. Workbench (default, about a
second) or Cycles on the CPU (denoising off: Debian's Blender has no
OpenImageDenoise). Exits non-zero with a message on any error. Camera, lights and render
settings come from addon/gdpnet_blender/preview.py (shared with the add-on's previews).
"""

import argparse
import os
import struct
import sys


def fail(msg):
    print(f"render_mesh.py: error: {msg}", file=sys.stderr)
    sys.exit(1)


PLY_TYPES = {
    "char": "b", "int8": "b", "uchar": "B", "uint8": "B",
    "short": "h", "int16": "h", "ushort": "H", "uint16": "H",
    "int": "i", "int32": "i", "uint": "I", "uint32": "I",
    "float": "f", "float32": "f", "double": "d", "float64": "d",
}


def read_ply(path):
    """Returns (vertices [(x, y, z)], faces [(i, j, k, ...)])."""
    try:
        data = open(path, "rb").read()
    except OSError as e:
        fail(f"cannot read {path}: {e}")
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        fail(f"{path}: not a PLY file")
    nl = data.index(b"\n", end) + 1
    header = data[:nl].decode("ascii", "replace").splitlines()
    fmt = None
    elements = []  # [name, count, [(name, type) or (name, ("list", ctype, itype))]]
    for line in header[1:]:
        t = line.split()
        if not t or t[0] in ("comment", "obj_info", "end_header"):
            continue
        if t[0] == "format":
            fmt = t[1]
        elif t[0] == "element":
            elements.append([t[1], int(t[2]), []])
        elif t[0] == "property":
            if not elements:
                fail(f"{path}: property before element")
            if t[1] == "list":
                elements[-1][2].append((t[4], ("list", t[2], t[3])))
            else:
                elements[-1][2].append((t[2], t[1]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        fail(f"{path}: unsupported PLY format {fmt}")
    verts, faces = [], []
    if fmt == "ascii":
        tokens = data[nl:].split()
        pos = 0
        for name, count, props in elements:
            for _ in range(count):
                rec = {}
                for pname, ptype in props:
                    if isinstance(ptype, tuple):
                        n = int(tokens[pos]); pos += 1
                        rec[pname] = [int(x) for x in tokens[pos:pos + n]]; pos += n
                    else:
                        rec[pname] = float(tokens[pos]); pos += 1
                if name == "vertex":
                    verts.append((rec["x"], rec["y"], rec["z"]))
                elif name == "face":
                    faces.append(tuple(rec.get("vertex_indices", rec.get("vertex_index", []))))
        return verts, faces
    end_c = "<" if fmt == "binary_little_endian" else ">"
    pos = nl
    for name, count, props in elements:
        simple = all(not isinstance(t, tuple) for _, t in props)
        if simple:
            st = struct.Struct(end_c + "".join(PLY_TYPES[t] for _, t in props))
            names = [p for p, _ in props]
            for rec in st.iter_unpack(data[pos:pos + st.size * count]):
                if name == "vertex":
                    d = dict(zip(names, rec))
                    verts.append((d["x"], d["y"], d["z"]))
            pos += st.size * count
            continue
        for _ in range(count):
            rec = {}
            for pname, ptype in props:
                if isinstance(ptype, tuple):
                    cs = struct.Struct(end_c + PLY_TYPES[ptype[1]])
                    n = cs.unpack_from(data, pos)[0]; pos += cs.size
                    its = struct.Struct(end_c + PLY_TYPES[ptype[2]] * n)
                    rec[pname] = its.unpack_from(data, pos); pos += its.size
                else:
                    s = struct.Struct(end_c + PLY_TYPES[ptype])
                    rec[pname] = s.unpack_from(data, pos)[0]; pos += s.size
            if name == "face":
                faces.append(tuple(rec.get("vertex_indices", rec.get("vertex_index", ()))))
            elif name == "vertex":
                verts.append((rec["x"], rec["y"], rec["z"]))
    return verts, faces


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser(prog="render_mesh.py")
    ap.add_argument("--mesh", required=True, help="PLY file (FLAME frame: y up, face +z)")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--size", type=int, default=512, help="image width and height")
    ap.add_argument("--engine", choices=("workbench", "cycles"), default="workbench")
    ap.add_argument("--samples", type=int, default=24, help="Cycles samples")
    ap.add_argument("--yaw", type=float, default=30.0, help="camera angle from the front, degrees")
    args = ap.parse_args(argv)
    if not 16 <= args.size <= 4096:
        fail("--size must be in 16 .. 4096")

    try:
        import bpy
    except ImportError:
        fail("run this script inside Blender: blender -b -P scripts/render_mesh.py -- ...")
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "addon"))
    from gdpnet_blender import preview

    verts, faces = read_ply(args.mesh)
    if not verts or not faces:
        fail(f"{args.mesh}: no vertices or no faces")
    n = len(verts)
    for f in faces:
        if len(f) < 3 or min(f) < 0 or max(f) >= n:
            fail(f"{args.mesh}: bad face {f}")

    # Empty scene.
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene

    # FLAME (x, y up, z front) -> Blender (x, -z, y): the face looks towards -y.
    bverts = [(x, -z, y) for x, y, z in verts]
    me = bpy.data.meshes.new("mesh")
    me.from_pydata(bverts, [], [tuple(f) for f in faces])
    me.validate(verbose=False)
    me.update()
    for p in me.polygons:
        p.use_smooth = True
    obj = bpy.data.objects.new("mesh", me)
    scene.collection.objects.link(obj)
    me.materials.append(preview.skin_material())

    # Frame the mesh, light it and set up the renderer (shared with the add-on's previews).
    centre, radius = preview.bounds(bverts)
    preview.add_camera_and_lights(scene, centre, radius, yaw_deg=args.yaw)
    scene.world = None  # configure_render makes the light grey world of these renders
    preview.configure_render(scene, args.size, args.engine, args.samples)
    preview.render_still(scene, args.out)
    print(f"render_mesh.py: wrote {args.out} ({n} vertices, {len(faces)} faces)")


if __name__ == "__main__":
    try:
        main()
    except SystemExit:
        raise
    except Exception as e:  # noqa: BLE001 - any Blender failure must exit non-zero
        fail(f"{type(e).__name__}: {e}")
