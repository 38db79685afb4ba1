"""The phoneme contact sheet (addon/gdpnet_blender/preview.py): two small animated faces,
one row each, cells at phonemes picked by gdpnet.phonemes.pick_frames, rendered with
Workbench: the sheet's size, cells that differ exactly where the mouth differs, burnt
labels and row titles, region colours, a mouth framing that shows mouth, nose tip and
chin, and a scene left as it was.

    blender -b --factory-startup --python-exit-code 1 -P blender_tests/test_preview.py -- --fixtures DIR
"""
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness as h  # noqa: E402

from gdpnet import phonemes  # noqa: E402
from gdpnet_blender import preview  # noqa: E402

bpy = h.bpy
np = h.np
h.parse_args()  # --fixtures: given by CTest to every Blender test; this one needs none
TMP = tempfile.mkdtemp(prefix="gdpnet_preview_")
FPS = 24
CELL = 64
MOUTH_Z = -0.02  # the slit's height (m); the face looks towards -y, z up
NOSE = (0.0, 0.0)  # (x, z) of the nose tip
CHIN_Z = -0.09  # the face's lower edge
# /m/ then /ɑ/, twice: pick_frames gives two bilabial and two open-vowel cells
SPEECH = [("t", 0.1), ("m", 0.2), ("ɑ", 0.4), ("t", 0.6), ("s", 0.8), ("m", 1.2), ("ɑ", 1.4), ("t", 1.6)]


def _face(name, x_scale=1.0, location=(0.0, 0.0, 0.0)):
    """A curved grid facing -y with a mouth slit, a nose bump and an "open" shape key that
    drops the lower lip; regions (N,): 1 around the slit (lips), 0 elsewhere."""
    xs = np.linspace(-0.06, 0.06, 25) * x_scale
    zs = np.linspace(CHIN_Z, 0.05, 29)  # 5 mm rows
    gx, gz = np.meshgrid(xs, zs)  # (Z, X)
    gy = -0.02 * (1 - (gx / (0.08 * x_scale)) ** 2) \
        - 0.02 * np.exp(-((gx - NOSE[0]) ** 2 + (gz - NOSE[1]) ** 2) / (2 * 0.008 ** 2))
    verts = np.stack([gx, gy, gz], -1).reshape(-1, 3)  # (N, 3)
    nx = len(xs)
    row = int(np.searchsorted(zs, MOUTH_Z)) - 1  # the quad row that holds the slit
    faces = []
    for j in range(len(zs) - 1):
        for i in range(nx - 1):
            cx = (xs[i] + xs[i + 1]) / 2
            if j == row and abs(cx) < 0.025 * x_scale:
                continue  # the slit
            a = j * nx + i
            faces.append((a, a + 1, a + nx + 1, a + nx))
    obj = h.mesh_object(name, verts, faces)
    obj.location = location
    lip_z = (zs[row] + zs[row + 1]) / 2
    d = (verts[:, 0] / (0.035 * x_scale)) ** 2 + ((verts[:, 2] - lip_z) / 0.012) ** 2
    regions = (d < 1).astype(np.uint8)
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="open", from_mix=False)
    drop = np.zeros_like(verts)
    low = verts[:, 2] <= zs[row]
    drop[low, 2] = -0.012 * np.exp(-verts[low, 0] ** 2 / (2 * (0.02 * x_scale) ** 2)) \
        * np.exp(-(verts[low, 2] - zs[row]) ** 2 / (2 * 0.02 ** 2))
    key.data.foreach_set("co", (verts + drop).astype(np.float32).reshape(-1))
    return obj, key, regions


def _animate(key, cells):
    """The mouth open on the open-vowel cells' frames, closed on the others."""
    for c in cells:
        key.value = 1.0 if c["cls"] == "open" else 0.0
        key.keyframe_insert("value", frame=c["frame"])


def _cells():
    cells = phonemes.pick_frames(SPEECH, FPS, start_frame=1, per_class=2, classes=("open", "bilabial"),
                                 duration_s=2.0)
    h.check([c["cls"] for c in cells] == ["bilabial", "open", "bilabial", "open"],
            f"picked {[(c['phoneme'], c['cls']) for c in cells]}")
    return cells


def _scene(cells):
    a, ka, regions = _face("alpha")
    b, kb, _ = _face("beta", x_scale=1.25, location=(0.5, 0.0, 0.0))
    _animate(ka, cells)
    _animate(kb, cells)
    preview.region_colours(a, regions, ["skin", "lips"])
    return a, b


def _load(path):
    """(height, width, 3) pixels of a PNG, top row first."""
    img = bpy.data.images.load(path)
    w, hgt = img.size
    px = np.empty(w * hgt * 4, np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(hgt, w, 4)[::-1, :, :3]


def _cell(px, info, row, col):
    x0 = info["title_width"] + col * info["cell"]
    return px[row * info["cell"]:(row + 1) * info["cell"], x0:x0 + info["cell"]]


def test_sheet_layout_cells_labels_titles_and_colours():
    scene = bpy.context.scene
    cells = _cells()
    a, b = _scene(cells)
    before = {o.name for o in bpy.data.objects}
    frame, res = scene.frame_current, (scene.render.resolution_x, scene.render.resolution_y)
    path = os.path.join(TMP, "sheet.png")
    info = preview.phoneme_sheet(scene, [a, b], cells, path, size=CELL, engine="workbench")
    font = max(10, CELL // 12)
    tw = preview.title_width(["alpha", "beta"], CELL, font)
    h.check(tw > 0 and info["title_width"] == tw, f"title column {info['title_width']} (expected {tw})")
    px = _load(path)
    h.check(px.shape[:2] == (2 * CELL, tw + 4 * CELL) == (info["height"], info["width"]),
            f"sheet {px.shape[:2]}, info {info}: expected 2 rows x 4 columns of {CELL} px + {tw}")

    # the scene is as it was: no camera or lights left, frame and render size kept
    h.check({o.name for o in bpy.data.objects} == before, "objects left behind")
    h.check(scene.camera is None and scene.frame_current == frame
            and (scene.render.resolution_x, scene.render.resolution_y) == res, "scene settings changed")
    h.check(not a.hide_render and not b.hide_render, "visibility not restored")

    band = int(np.ceil(1.6 * font)) + 2  # the label's rows at the top of a cell
    for row in range(2):
        c = [_cell(px, info, row, k)[band:] for k in range(4)]
        same_closed = np.abs(c[0] - c[2]).max()
        same_open = np.abs(c[1] - c[3]).max()
        moved = (np.abs(c[0] - c[1]).max(-1) > 0.1).mean()
        h.check(same_closed < 0.02 and same_open < 0.02,
                f"row {row}: cells of the same mouth differ ({same_closed:.3f}, {same_open:.3f})")
        h.check(moved > 0.01, f"row {row}: the open and the closed mouth look alike ({moved:.4f} of the pixels)")
    h.check(np.abs(_cell(px, info, 0, 0) - _cell(px, info, 1, 0)).max() > 0.1, "the two rows look alike")

    # region colours: red lips on alpha (a colour attribute), none on beta (one skin colour)
    def reddish(img):
        r, g = img[..., 0], img[..., 1]
        return int(((r > 0.2) & (g < 0.7 * r)).sum())
    red_a = sum(reddish(_cell(px, info, 0, k)[band:]) for k in range(4))
    red_b = sum(reddish(_cell(px, info, 1, k)[band:]) for k in range(4))
    h.check(red_a > 20 and red_b == 0, f"red pixels: alpha {red_a}, beta {red_b}")

    # row titles: dark letters in the title column of each row
    for row in range(2):
        title = px[row * CELL:(row + 1) * CELL, :tw]
        h.check(title.min() < 0.35, f"row {row}: no title text (darkest {title.min():.2f})")

    # labels: the same sheet without labels differs only in the label band
    bare = os.path.join(TMP, "bare.png")
    preview.phoneme_sheet(scene, [a, b], [dict(c, label="") for c in cells], bare, size=CELL,
                          engine="workbench", title=False)
    q = _load(bare)
    h.check(q.shape[:2] == (2 * CELL, 4 * CELL), f"unlabelled, untitled sheet {q.shape[:2]}")
    info_bare = dict(info, title_width=0)
    for row in range(2):
        for k in range(4):
            diff = np.abs(_cell(px, info, row, k) - _cell(q, info_bare, row, k)).max(-1)
            h.check(diff[:band].max() > 0.3, f"cell {row},{k}: no label burnt in")
            h.check(diff[band:].max() < 0.02, f"cell {row},{k}: the label spills out of its band")


def test_mouth_framing_shows_mouth_nose_and_chin():
    from bpy_extras.object_utils import world_to_camera_view

    scene = bpy.context.scene
    cells = _cells()
    a, _ = _scene(cells)
    for o in bpy.data.objects:
        o.hide_render = o != a
    centre, radius = preview.mouth_framing(a, [c["frame"] for c in cells], scene, fill=0.45, top=0.15)
    made = preview.add_camera_and_lights(scene, centre, radius, yaw_deg=20.0)
    scene.render.resolution_x = scene.render.resolution_y = CELL  # square, as the sheet's cells
    bpy.context.view_layer.update()
    try:
        def at(x, z):  # the face's front point at (x, z), in the camera's view (0..1)
            best = min(a.data.vertices, key=lambda v: (v.co.x - x) ** 2 + (v.co.z - z) ** 2)
            return world_to_camera_view(scene, scene.camera, a.matrix_world @ best.co)

        left, right = at(-0.025, MOUTH_Z), at(0.025, MOUTH_Z)
        nose, chin = at(*NOSE), at(0.0, CHIN_Z)
        width = right.x - left.x
        h.check(0 < left.x < right.x < 1, f"mouth corners out of view ({left.x:.2f}, {right.x:.2f})")
        h.check(0.3 < width < 0.65, f"the mouth fills {width:.2f} of the view width")
        h.check(0 < chin.y < nose.y < 0.85, f"chin {chin.y:.2f} or nose tip {nose.y:.2f} out of view "
                                             "(or under the top 15%)")
    finally:
        preview.remove_objects(made)
    h.raises(ValueError, preview.mouth_framing, a, [], scene, match="at least one frame")
    h.raises(ValueError, preview.mouth_framing, a, [1], scene, fill=3, match="fill")


def test_region_colours_and_refusals():
    scene = bpy.context.scene
    a, _, regions = _face("alpha")
    n = len(a.data.vertices)
    name = preview.region_colours(a, regions, ["skin", "lips"])
    attr = a.data.color_attributes[name]
    col = np.empty(n * 4, np.float32)
    attr.data.foreach_get("color", col)
    col = col.reshape(n, 4)
    lips = np.asarray(preview.REGION_COLOURS["lips"], np.float32)
    skin = np.asarray(preview.REGION_COLOURS["skin"], np.float32)
    h.check(np.allclose(col[regions == 1, :3], lips) and np.allclose(col[regions == 0, :3], skin),
            "attribute colours are not the regions' colours")
    h.check(a.data.color_attributes.active_color.name == name, "the region colours are not the active colour")
    h.check(a.data.materials[0] == preview.region_material(name), "the region material is not assigned")
    preview.region_colours(a, np.zeros(n, np.uint8), ["skin"])  # again: replaces the attribute
    h.check(len([x for x in a.data.color_attributes if x.name == name]) == 1, "attribute doubled")

    h.raises(ValueError, preview.region_colours, a, regions[:-1], ["skin", "lips"], match="one code per vertex")
    h.raises(ValueError, preview.region_colours, a, regions + 1, ["skin", "lips"], match="region code 2 has no name")
    h.raises(ValueError, preview.region_colours, a, regions.astype(np.float32), ["skin", "lips"], match="integer")
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    h.raises(ValueError, preview.region_colours, cam, regions, ["skin"], match="mesh object")

    before = {o.name for o in bpy.data.objects}
    cells = [dict(frame=1, label="m  0.00 s")]
    png = os.path.join(TMP, "refused.png")
    h.raises(ValueError, preview.phoneme_sheet, scene, [], cells, png, match="at least one object")
    h.raises(ValueError, preview.phoneme_sheet, scene, [a], [], png, match="at least one cell")
    h.raises(ValueError, preview.phoneme_sheet, scene, [cam], cells, png, match="not a mesh")
    h.raises(ValueError, preview.phoneme_sheet, scene, [a], [{"label": "x"}], png, match="'frame'")
    h.raises(ValueError, preview.phoneme_sheet, scene, [a], cells, png, engine="eevee", match="engine")
    h.raises(ValueError, preview.phoneme_sheet, scene, [a], cells, png, size=8, match="size")
    h.raises(FileNotFoundError, preview.phoneme_sheet, scene, [a], cells, os.path.join(TMP, "no", "x.png"),
             match="does not exist")
    h.check({o.name for o in bpy.data.objects} == before and not os.path.exists(png), "a refused sheet left traces")


try:
    h.main(globals())
finally:
    shutil.rmtree(TMP, ignore_errors=True)
