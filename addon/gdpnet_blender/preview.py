"""Preview renders: a camera framing a mesh, two lights, Workbench or Cycles (CPU).

Shared by the headless bake (``--preview``) and scripts/render_mesh.py. Only bpy,
mathutils and NumPy are used (no gdpnet), so the module works without the native core.
"""
from __future__ import annotations

import math
import os
import tempfile

import bpy
import numpy as np
from mathutils import Vector


def bounds(points):
    """(centre, radius) of world-space points (an (n, 3) array or a list of vectors)."""
    p = np.asarray([tuple(v) for v in points], np.float64).reshape(-1, 3)
    lo, hi = p.min(0), p.max(0)
    return Vector((lo + hi) / 2), max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)


def object_bounds(objects, frames=None, scene=None):
    """(centre, radius) of the evaluated objects' bounding boxes, over ``frames`` if given."""
    scene = scene or bpy.context.scene
    pts = []
    for f in (frames or [scene.frame_current]):
        scene.frame_set(int(f))
        dg = bpy.context.evaluated_depsgraph_get()
        for obj in objects:
            ev = obj.evaluated_get(dg)
            pts += [ev.matrix_world @ Vector(c) for c in ev.bound_box]
    return bounds(pts)


def moving_bounds(obj, frames, scene=None, share=0.4, margin=1.5):
    """(centre, radius) around the vertices that move most over ``frames`` (those whose
    displacement range exceeds ``share`` of the largest), widened by ``margin``: a close-up
    of the mouth for a speech bake. Falls back to the whole object when nothing moves."""
    scene = scene or bpy.context.scene
    co = []
    for f in frames:
        scene.frame_set(int(f))
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        me = ev.to_mesh()
        a = np.empty(len(me.vertices) * 3, np.float32)
        me.vertices.foreach_get("co", a)
        ev.to_mesh_clear()
        co.append(a.reshape(-1, 3))
    co = np.stack(co)
    motion = np.linalg.norm(co.max(0) - co.min(0), axis=1)
    if motion.max() <= 0:
        return object_bounds([obj], frames, scene)
    mw = np.array(obj.matrix_world, np.float64)
    sel = motion >= share * motion.max()
    pts = co[:, sel].reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]
    _, radius = bounds(pts)
    # aim at the motion-weighted centre (the lips), not the middle of the box (the chin)
    w = np.tile(motion[sel] ** 2, len(co))
    return Vector((w[:, None] * pts).sum(0) / w.sum()), radius * margin


def skin_material():
    """A skin-coloured Principled BSDF material (for Cycles; Workbench uses a single colour)."""
    mat = bpy.data.materials.new("skin")
    mat.diffuse_color = (0.80, 0.62, 0.52, 1.0)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (0.80, 0.58, 0.47, 1.0)
        bsdf.inputs["Roughness"].default_value = 0.55
    return mat


def _aim(obj, target):
    obj.rotation_euler = (target - obj.location).to_track_quat("-Z", "Y").to_euler()


def add_camera_and_lights(scene, centre, radius, yaw_deg=30.0, lens=85.0):
    """A camera looking at ``centre`` from the -y side (a face towards -y: FLAME's front
    after the y-up to z-up turn), ``yaw_deg`` around z, and a key and a fill sun light.
    Sets scene.camera; returns the new objects (for removal)."""
    cam_data = bpy.data.cameras.new("preview camera")
    cam_data.lens = lens
    cam_data.clip_start = radius * 0.01
    cam_data.clip_end = radius * 100
    cam = bpy.data.objects.new("preview camera", cam_data)
    scene.collection.objects.link(cam)
    yaw = math.radians(yaw_deg)
    view = Vector((math.sin(yaw), -math.cos(yaw), 0.12)).normalized()
    fov = 2 * math.atan(cam_data.sensor_width / (2 * cam_data.lens))
    dist = radius / math.sin(fov / 2) * 1.02
    cam.location = centre + view * dist
    _aim(cam, centre)
    scene.camera = cam
    made = [cam]
    for name, energy, direction, size in (("key", 3.5, (-0.8, -1.0, 0.9), 0.2),
                                          ("fill", 1.2, (1.0, -0.6, 0.1), 0.5)):
        ld = bpy.data.lights.new(f"preview {name}", "SUN")
        ld.energy = energy
        ld.shadow_soft_size = size
        lo = bpy.data.objects.new(f"preview {name}", ld)
        lo.location = centre + Vector(direction).normalized() * dist
        _aim(lo, centre)
        scene.collection.objects.link(lo)
        made.append(lo)
    return made


def remove_objects(objects):
    """Removes objects made by add_camera_and_lights, with their data."""
    for obj in objects:
        data = obj.data
        bpy.data.objects.remove(obj)
        if data is not None and data.users == 0:
            (bpy.data.cameras if isinstance(data, bpy.types.Camera) else bpy.data.lights).remove(data)


def configure_render(scene, size, engine="workbench", samples=24, colour=(0.80, 0.62, 0.52)):
    """Square PNG output; Workbench (studio light, cavity) or Cycles on the CPU with
    denoising off (Debian's Blender has no OpenImageDenoise)."""
    r = scene.render
    r.resolution_x = r.resolution_y = int(size)
    r.resolution_percentage = 100
    r.image_settings.file_format = "PNG"
    r.image_settings.color_mode = "RGB"
    r.image_settings.compression = 90
    if scene.world is None:
        world = bpy.data.worlds.new("world")
        world.use_nodes = True
        bg = world.node_tree.nodes.get("Background")
        if bg is not None:
            bg.inputs["Color"].default_value = (0.9, 0.92, 0.95, 1.0)
            bg.inputs["Strength"].default_value = 0.35
        world.color = (0.92, 0.93, 0.95)  # Workbench's render background
        scene.world = world
    if engine == "workbench":
        r.engine = "BLENDER_WORKBENCH"
        sh = scene.display.shading
        sh.light = "STUDIO"
        sh.color_type = "SINGLE"
        sh.single_color = colour
        sh.show_cavity = True
        sh.cavity_type = "WORLD"
        sh.show_shadows = False
        sh.show_specular_highlight = True
        sh.background_type = "VIEWPORT"
        sh.background_color = (0.92, 0.93, 0.95)
        scene.display.render_aa = "8"
    else:
        r.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = samples
        scene.cycles.use_denoising = False
        scene.cycles.max_bounces = 4


def stamp_frame_numbers(scene):
    """Burns "Frame N" into each render (Blender's stamp, frame only). Returns the previous
    stamp settings for restore_stamp()."""
    r = scene.render
    names = ["use_stamp", "stamp_font_size"] + [a for a in dir(r) if a.startswith("use_stamp_")]
    saved = {}
    for a in names:
        try:
            saved[a] = getattr(r, a)
        except AttributeError:
            pass
    for a in saved:
        if a.startswith("use_stamp_") and a not in ("use_stamp_labels",):
            try:
                setattr(r, a, a == "use_stamp_frame")
            except (AttributeError, TypeError):
                pass
    r.use_stamp = True
    r.stamp_font_size = max(10, r.resolution_y // 14)
    return saved


def restore_stamp(scene, saved):
    for a, v in saved.items():
        try:
            setattr(scene.render, a, v)
        except (AttributeError, TypeError):
            pass


def render_still(scene, path, frame=None):
    """Renders one frame (default: the current one) to ``path`` (PNG)."""
    if frame is not None:
        scene.frame_set(int(frame))
    old = scene.render.filepath
    scene.render.filepath = os.path.abspath(path)
    try:
        bpy.ops.render.render(write_still=True)
    finally:
        scene.render.filepath = old


def contact_sheet(scene, frames, path, columns=None):
    """Renders ``frames`` and tiles them, row by row from the top left, into one PNG."""
    frames = [int(f) for f in frames]
    if len(frames) == 1:
        render_still(scene, path, frames[0])
        return
    columns = columns or int(math.ceil(math.sqrt(len(frames))))
    rows = int(math.ceil(len(frames) / columns))
    w, h = scene.render.resolution_x, scene.render.resolution_y
    sheet = np.ones((rows * h, columns * w, 4), np.float32)
    sheet[..., :3] = 0.92  # empty tiles: the preview background
    with tempfile.TemporaryDirectory(prefix="gdpnet_preview_") as tmp:
        for i, f in enumerate(frames):
            tile = os.path.join(tmp, f"{i}.png")
            render_still(scene, tile, f)
            img = bpy.data.images.load(tile)
            px = np.empty(w * h * 4, np.float32)
            img.pixels.foreach_get(px)
            bpy.data.images.remove(img)
            r, c = divmod(i, columns)
            # Blender's pixel rows run bottom-up: the sheet is assembled bottom-up too.
            sheet[(rows - 1 - r) * h:(rows - r) * h, c * w:(c + 1) * w] = px.reshape(h, w, 4)
    out = bpy.data.images.new("gdpnet contact sheet", columns * w, rows * h)
    out.pixels.foreach_set(sheet.reshape(-1))
    out.filepath_raw = os.path.abspath(path)
    out.file_format = "PNG"
    out.save()
    bpy.data.images.remove(out)
