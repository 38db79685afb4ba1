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


def frame_vertices(obj, frames, scene=None):
    """The evaluated vertices of ``obj`` at each of ``frames``, in object space: (F, N, 3)."""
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
    return np.stack(co)


def moving_bounds(obj, frames, scene=None, share=0.4, margin=1.5):
    """(centre, radius) around the vertices that move most over ``frames`` (those whose
    displacement range exceeds ``share`` of the largest), widened by ``margin``: a close-up
    of the mouth for a speech bake. Falls back to the whole object when nothing moves."""
    scene = scene or bpy.context.scene
    co = frame_vertices(obj, frames, scene)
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


def _view_half_width(radius, lens=85.0, sensor=36.0):
    """Half the width the camera of add_camera_and_lights sees at its target, for ``radius``."""
    half_fov = math.atan(sensor / (2 * lens))
    return radius * 1.02 / math.cos(half_fov)


def mouth_framing(obj, frames, scene=None, fill=0.45, share=0.4, yaw_deg=20.0, lens=85.0, top=0.0):
    """(centre, radius) for add_camera_and_lights: a close-up of the mouth in which the
    mouth fills about ``fill`` of the width and the chin and the nose tip are in view.

    The mouth is found as moving_bounds finds it: the vertices whose displacement range
    over ``frames`` exceeds ``share`` of the largest, weighted by their motion squared.
    Its width is the motion-weighted spread across the view, as the width of a uniform
    spread (sqrt(12) standard deviations). The face is taken to look towards -y with z up
    (FLAME's front after the y-up to z-up turn). On the average shape over ``frames``, in a
    column as wide as half the mouth: the nose tip is the most forward vertex above the
    mouth (at most 1.5 mouth widths up), the chin the lowest vertex below it (at most
    1.5 widths down) that lies less than 0.6 widths behind the lips' front. The view is
    widened until both fit (seen in perspective from add_camera_and_lights' camera), with
    a margin of 0.1 widths, below the top share ``top`` of the view (kept free for a
    label). ``yaw_deg`` and ``lens``: those add_camera_and_lights will be given. Falls back
    to object_bounds when nothing moves."""
    scene = scene or bpy.context.scene
    frames = [int(f) for f in frames]
    if not frames:
        raise ValueError("mouth_framing needs at least one frame")
    if not 0.05 <= float(fill) <= 1.0:
        raise ValueError(f"fill must be in 0.05 .. 1 (the mouth's share of the view width), not {fill}")
    if not 0.0 <= float(top) <= 0.5:
        raise ValueError(f"top must be in 0 .. 0.5 (the share of the view kept free at the top), not {top}")
    m = float(top)
    co = frame_vertices(obj, frames, scene).astype(np.float64)  # (F, N, 3)
    motion = np.linalg.norm(co.max(0) - co.min(0), axis=1)  # (N,)
    if len(motion) == 0 or motion.max() <= 0:
        return object_bounds([obj], frames, scene)
    mw = np.array(obj.matrix_world, np.float64)
    world = co @ mw[:3, :3].T + mw[:3, 3]  # (F, N, 3)
    rest = world.mean(0)  # (N, 3)
    sel = motion >= share * motion.max()
    w = motion[sel] ** 2
    mouth = rest[sel]  # (M, 3)
    centre = (w[:, None] * mouth).sum(0) / w.sum()
    yaw = math.radians(yaw_deg)
    right = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    lateral = mouth @ right
    spread = math.sqrt(max(float((w * (lateral - lateral @ w / w.sum()) ** 2).sum() / w.sum()), 0.0))
    width = max(spread * math.sqrt(12.0), float(np.ptp(lateral)) * 0.25, 1e-6)
    column = np.abs(rest[:, 0] - centre[0]) < 0.25 * width
    front = mouth[:, 1].min()  # the lips' front (smallest y)
    above = column & (rest[:, 2] > centre[2]) & (rest[:, 2] < centre[2] + 1.5 * width)
    below = column & (rest[:, 2] < centre[2]) & (rest[:, 2] > centre[2] - 1.5 * width) \
        & (rest[:, 1] < front + 0.6 * width)
    nose = chin = None  # (height, depth) of the points that must be in view
    if above.any():
        nose = rest[above][np.argmin(rest[above][:, 1])][[2, 1]]
    if below.any():
        chin = rest[below][np.argmin(rest[below][:, 2])][[2, 1]]
    # The view shows heights z - half .. z + half at the target's depth; its top share m is
    # kept free, so a point above must stay under z + half (1 - 2 m). A point nearer the
    # camera by d looks larger by g = dist / (dist - d) (dist = half / tan(fov / 2)).
    pad = 0.1 * width
    tan_half = 36.0 / (2 * lens)

    def grow(depth, half):
        dist = half / tan_half
        return dist / max(dist - (centre[1] - depth), 0.25 * dist)

    half = width / (2 * float(fill))
    if nose is not None and chin is not None:
        for _ in range(3):  # the growth depends on the distance, the distance on the half width
            span = nose[0] + pad - (chin[0] - pad)
            half = max(width / (2 * float(fill)),
                       span / ((1 - 2 * m) / grow(nose[1], half) + 1 / grow(chin[1], half)))
    z = centre[2] + m * half  # the mouth in the middle of the part of the view below the top
    lowest = highest = None
    if nose is not None:  # z must be at least this for the nose tip to show
        lowest = nose[0] + pad - half * (1 - 2 * m) / grow(nose[1], half)
    if chin is not None:  # and at most this for the chin
        highest = chin[0] - pad + half / grow(chin[1], half)
    if lowest is not None and highest is not None:
        z = (lowest + highest) / 2
    elif lowest is not None:
        z = max(z, lowest)
    elif highest is not None:
        z = min(z, highest)
    target = Vector((centre[0], centre[1], z))
    return target, half / _view_half_width(1.0, lens)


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


#: Name of the colour attribute region_colours writes.
REGION_ATTRIBUTE = "gdpnet_regions"

#: Linear RGB of each region name (gdpnet.demo_head()'s "region_names"); a name not here
#: gets the skin colour.
REGION_COLOURS = {
    "skin": (0.80, 0.58, 0.47),
    "lips": (0.52, 0.13, 0.13),
    "brows": (0.10, 0.06, 0.035),
    "eye_white": (0.86, 0.85, 0.82),
    "iris": (0.12, 0.28, 0.55),
    "pupil": (0.015, 0.015, 0.015),
}


def region_colours(obj, regions, names, attribute=REGION_ATTRIBUTE, colours=None, material=True):
    """Colours ``obj``'s mesh by region: a colour attribute ``attribute`` (per vertex,
    linear RGBA floats) holding ``colours[names[code]]`` (default REGION_COLOURS) for each
    vertex's code in ``regions`` ((N,) integers, one per vertex of the mesh), made the
    active and render colour. With ``material``, every material slot of the object gets
    region_material(attribute) (Cycles and Eevee; Workbench shows the attribute with
    workbench_attribute_colouring()). Replaces an attribute of that name. Returns the
    attribute's name."""
    if obj is None or obj.type != "MESH":
        raise ValueError(f"region_colours needs a mesh object, not {getattr(obj, 'type', obj)!r}")
    me = obj.data
    n = len(me.vertices)
    codes = np.asarray(regions)
    if codes.ndim != 1 or len(codes) != n:
        raise ValueError(f"regions must hold one code per vertex: shape {codes.shape} for a mesh of {n} vertices")
    if codes.size and not np.issubdtype(codes.dtype, np.integer):
        raise ValueError(f"regions must be integer codes, not {codes.dtype}")
    names = [str(x) for x in names]
    if codes.size and (codes.min() < 0 or codes.max() >= len(names)):
        bad = int(codes.min() if codes.min() < 0 else codes.max())
        raise ValueError(f"region code {bad} has no name ({len(names)} names: {', '.join(names)})")
    table = dict(REGION_COLOURS, **(colours or {}))
    skin = table.get("skin", REGION_COLOURS["skin"])
    palette = np.array([tuple(table.get(nm, skin))[:3] + (1.0,) for nm in names] or [skin + (1.0,)],
                       np.float32)  # (R, 4)
    old = me.color_attributes.get(attribute)
    if old is not None:
        me.color_attributes.remove(old)
    attr = me.color_attributes.new(attribute, "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", palette[codes.astype(np.int64)].reshape(-1) if n else palette[:0].reshape(-1))
    attr = me.color_attributes.get(attribute)  # the new one, after the collection changed
    me.color_attributes.active_color = attr
    if hasattr(me.color_attributes, "render_color_index"):
        names_now = [a.name for a in me.color_attributes]
        me.color_attributes.render_color_index = names_now.index(attribute)
    if material:
        mat = region_material(attribute)
        if len(me.materials) == 0:
            me.materials.append(mat)
        for i in range(len(me.materials)):
            me.materials[i] = mat
    me.update()
    return attribute


def region_material(attribute=REGION_ATTRIBUTE):
    """A Principled BSDF material whose base colour is the colour attribute ``attribute``
    (for Cycles and Eevee; its viewport colour, for Workbench's material mode, is the skin
    colour). One per attribute name: made once, then reused."""
    name = f"gdpnet regions ({attribute})"
    mat = bpy.data.materials.get(name)
    if mat is not None:
        return mat
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = REGION_COLOURS["skin"] + (1.0,)
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    bsdf = nodes.get("Principled BSDF")
    if bsdf is None:
        bsdf = nodes.new("ShaderNodeBsdfPrincipled")
        out = nodes.get("Material Output") or nodes.new("ShaderNodeOutputMaterial")
        mat.node_tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    bsdf.inputs["Roughness"].default_value = 0.5
    col = nodes.new("ShaderNodeVertexColor")  # "Color Attribute" in the node menu
    col.layer_name = attribute
    col.location = (bsdf.location[0] - 260, bsdf.location[1])
    mat.node_tree.links.new(col.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def attribute_colour_type():
    """Workbench's shading colour type that shows a colour attribute: 'ATTRIBUTE' where the
    enum has it, else 'VERTEX' (its identifier in Blender 3.4 to 5.0)."""
    items = bpy.types.View3DShading.bl_rna.properties["color_type"].enum_items.keys()
    return "ATTRIBUTE" if "ATTRIBUTE" in items else "VERTEX"


def workbench_attribute_colouring(scene, on=True, colour=(0.80, 0.62, 0.52)):
    """Workbench render colours from the active colour attribute (``on``), or one colour."""
    sh = scene.display.shading
    if on:
        sh.color_type = attribute_colour_type()
    else:
        sh.color_type = "SINGLE"
        sh.single_color = colour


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


def stamp_note(scene, text, font_size=None):
    """Burns ``text`` into each render (Blender's stamp, the note only: the top left, over a
    light band, dark letters); an empty text turns the stamp off. Returns the previous
    stamp settings for restore_stamp()."""
    r = scene.render
    saved = stamp_frame_numbers(scene)
    for a in ("stamp_note_text", "stamp_foreground", "stamp_background"):
        v = getattr(r, a)
        saved[a] = v if isinstance(v, str) else tuple(v)
    for a in saved:
        if a.startswith("use_stamp_") and a != "use_stamp_labels":
            try:
                setattr(r, a, a == "use_stamp_note")
            except (AttributeError, TypeError):
                pass
    r.use_stamp = bool(text)
    r.stamp_note_text = str(text)
    r.stamp_font_size = int(font_size or max(10, r.resolution_y // 14))
    r.stamp_foreground = (0.03, 0.03, 0.03, 1.0)
    r.stamp_background = (1.0, 1.0, 1.0, 0.7)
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


# --- the phoneme sheet ---------------------------------------------------------------------

#: Background of the phoneme sheet's title column (sRGB, as stored in the PNG).
SHEET_BACKGROUND = (0.93, 0.93, 0.94)


class _Saved:
    """Attributes of Blender structs, saved to be put back (restore)."""

    def __init__(self, pairs):
        self.values = []
        for owner, names in pairs:
            for a in names:
                try:
                    v = getattr(owner, a)
                except AttributeError:
                    continue
                self.values.append((owner, a, v if isinstance(v, (str, int, float, bool)) or v is None
                                    else tuple(v)))

    def restore(self):
        for owner, a, v in reversed(self.values):
            try:
                setattr(owner, a, v)
            except (AttributeError, TypeError, ValueError):
                pass


def _read_png(path, w, h):
    """(h, w, 4) float pixels of a PNG, rows bottom-up (Blender's order)."""
    img = bpy.data.images.load(path)
    try:
        if tuple(img.size) != (w, h):
            raise RuntimeError(f"{path}: rendered {tuple(img.size)}, expected {(w, h)}")
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)


def title_width(names, size, font_size):
    """Width of the phoneme sheet's title column: room for the longest name at
    ``font_size`` (a monospace cell about 0.62 of the size wide), within size/3 .. 2 size."""
    longest = max((len(str(n)) for n in names), default=0)
    return int(min(2 * size, max(size // 3, math.ceil(0.62 * font_size * longest) + font_size)))


def _title(scene, text, w, h, font_size, tmp):
    """(h, w, 4) pixels: ``text`` in dark letters on SHEET_BACKGROUND, centred vertically.
    Rendered by Workbench with nothing visible, a transparent film and the note stamp."""
    r = scene.render
    keep = _Saved([(r, ("engine", "resolution_x", "resolution_y", "film_transparent")),
                   (r.image_settings, ("color_mode",))])
    saved = stamp_note(scene, text, font_size)
    r.stamp_background = (1.0, 1.0, 1.0, 0.0)
    try:
        r.engine = "BLENDER_WORKBENCH"
        r.resolution_x, r.resolution_y = w, h
        r.film_transparent = True
        r.image_settings.color_mode = "RGBA"
        path = os.path.join(tmp, "title.png")
        render_still(scene, path)
        px = _read_png(path, w, h)
    finally:
        restore_stamp(scene, saved)
        keep.restore()
    out = np.empty((h, w, 4), np.float32)
    out[..., :3] = SHEET_BACKGROUND
    out[..., 3] = 1.0
    a = px[..., 3:4]
    ink = np.nonzero(a[..., 0] > 0.02)[0]
    if len(ink):  # move the text's rows to the middle (the stamp puts it at the top)
        top, bottom = ink.max(), ink.min()
        shift = (h - (top - bottom + 1)) // 2 - bottom
        px = np.roll(px, shift, axis=0)
        a = px[..., 3:4]
    out[..., :3] = px[..., :3] * a + out[..., :3] * (1 - a)
    return out


def phoneme_sheet(scene, objects, cells, path, size=256, engine="workbench", yaw_deg=20.0,
                  samples=16, fill=0.45, font_size=None, title=True):
    """Renders a phoneme contact sheet to the PNG ``path``: one row per object of
    ``objects`` (only that object visible, its own camera from mouth_framing over the
    cells' frames), one column per cell of ``cells`` (gdpnet.phonemes.pick_frames' dicts:
    "frame" and "label"; a cell without a label shows none), the label burnt into the top
    of each cell (Blender's note stamp) and, with ``title``, a column on the left with each
    row's object name. Cells are ``size`` pixels square; ``engine``: "workbench" or
    "cycles" (``samples`` per pixel). Workbench colours an object by its colour attribute
    REGION_ATTRIBUTE where it has one (region_colours), else in one skin colour. The
    scene's camera, frame, visibility, stamp and render settings are put back afterwards.

    Returns {"path", "width", "height", "rows", "columns", "cell", "title_width"}:
    the sheet is title_width + columns * cell wide and rows * cell high."""
    objects = list(objects)
    cells = list(cells)
    if not objects:
        raise ValueError("phoneme_sheet needs at least one object")
    for o in objects:
        if getattr(o, "type", None) != "MESH":
            raise ValueError(f"phoneme_sheet: {getattr(o, 'name', o)!r} is not a mesh object")
        if scene.objects.get(o.name) is None:
            raise ValueError(f"phoneme_sheet: object {o.name!r} is not in scene {scene.name!r}")
    if not cells:
        raise ValueError("phoneme_sheet needs at least one cell (a dict with 'frame' and 'label')")
    frames, labels = [], []
    for i, c in enumerate(cells):
        if not isinstance(c, dict) or "frame" not in c:
            raise ValueError(f"cell {i}: {c!r} is not a dict with a 'frame'")
        try:
            frames.append(int(c["frame"]))
        except (TypeError, ValueError):
            raise ValueError(f"cell {i}: frame {c['frame']!r} is not an integer") from None
        labels.append(str(c.get("label") or ""))
    if not 16 <= int(size) <= 4096:
        raise ValueError(f"size must be in 16 .. 4096 pixels, not {size}")
    if engine not in ("workbench", "cycles"):
        raise ValueError(f"engine must be 'workbench' or 'cycles', not {engine!r}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"{path}: folder {folder} does not exist")
    size = int(size)
    font = int(font_size or max(10, min(64, size // 12)))
    tw = title_width([o.name for o in objects], size, font) if title else 0
    band = min(0.3, 1.6 * font / size)  # the label's share of the cell height
    rows, columns = len(objects), len(cells)
    sheet = np.empty((rows * size, tw + columns * size, 4), np.float32)
    sheet[..., :3] = SHEET_BACKGROUND
    sheet[..., 3] = 1.0

    r = scene.render
    shading = scene.display.shading
    keep = _Saved([(scene, ("camera", "frame_current")),
                   (r, ("engine", "resolution_x", "resolution_y", "resolution_percentage", "film_transparent",
                        "filepath")),
                   (r.image_settings, ("file_format", "color_mode", "compression")),
                   (shading, ("light", "color_type", "single_color", "show_cavity", "cavity_type",
                              "show_shadows", "show_specular_highlight", "background_type",
                              "background_color")),
                   (scene.display, ("render_aa",)),
                   (scene.view_settings, ("view_transform", "look", "exposure"))]
                  + ([(scene.cycles, ("device", "samples", "use_denoising", "max_bounces"))]
                     if hasattr(scene, "cycles") else []))
    hidden = {o.name: o.hide_render for o in scene.objects}
    frame = scene.frame_current
    made = []
    try:
        configure_render(scene, size, engine, samples)
        try:  # the region colours as given (Filmic and AgX pale them), Cycles' suns dimmed to fit
            scene.view_settings.view_transform = "Standard"
            scene.view_settings.look = "None"
            scene.view_settings.exposure = -1.4 if engine == "cycles" else 0.0
        except TypeError:
            pass
        with tempfile.TemporaryDirectory(prefix="gdpnet_sheet_") as tmp:
            for row, obj in enumerate(objects):
                for o in scene.objects:
                    o.hide_render = o != obj
                centre, radius = mouth_framing(obj, frames, scene, fill=fill, yaw_deg=yaw_deg, top=band)
                made = add_camera_and_lights(scene, centre, radius, yaw_deg=yaw_deg)
                workbench_attribute_colouring(scene, obj.data.color_attributes.get(REGION_ATTRIBUTE) is not None)
                y0 = (rows - 1 - row) * size  # Blender's pixel rows run bottom-up
                for col, (f, label) in enumerate(zip(frames, labels)):
                    saved = stamp_note(scene, label, font)
                    try:
                        tile = os.path.join(tmp, f"{row}_{col}.png")
                        render_still(scene, tile, f)
                    finally:
                        restore_stamp(scene, saved)
                    x0 = tw + col * size
                    sheet[y0:y0 + size, x0:x0 + size] = _read_png(tile, size, size)
                if title:  # the row's camera, nothing visible
                    for o in scene.objects:
                        o.hide_render = True
                    sheet[y0:y0 + size, :tw] = _title(scene, obj.name, tw, size, font, tmp)
                remove_objects(made)
                made = []
    finally:
        remove_objects(made)
        for o in scene.objects:
            if o.name in hidden:
                o.hide_render = hidden[o.name]
        keep.restore()
        scene.frame_set(frame)
    out = bpy.data.images.new("gdpnet phoneme sheet", sheet.shape[1], sheet.shape[0])
    try:
        out.pixels.foreach_set(sheet.reshape(-1))
        out.filepath_raw = os.path.abspath(path)
        out.file_format = "PNG"
        out.save()
    finally:
        bpy.data.images.remove(out)
    return {"path": os.path.abspath(path), "width": sheet.shape[1], "height": sheet.shape[0], "rows": rows,
            "columns": columns, "cell": size, "title_width": tw}
