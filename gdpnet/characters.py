"""Characters made in code for retargeting demos and tests (no FLAME data, no bpy).

Each is a head in the head frame (metres, y up, face towards +z; FLAME's frame) with its own
shape keys, the kinds an animator brings:

* ``arkit_head()``: a wider demo head with ARKit-style keys (all 52 names; the mouth keys built
  from the mouth rig and local sculpts, eye/brow/nose/cheek keys that move the face away from
  the mouth, ``tongueOut`` empty as on a head without a tongue);
* ``viseme_head()``: a re-meshed demo head (every triangle split in four, the vertices in a
  shuffled order: another vertex count and order) with the 15 common visemes (``viseme_sil``
  ... ``viseme_ou``), each a pose of the mouth rig;
* ``closed_head()``: the demo head with its mouth sewn shut (no open loop), a
  ``gdpnet_lips`` group over both lips and a few ``_L``/``_R`` spelled keys;
* ``plain_head()``: a head without keys, ten times the size (the rig target).

``to_blender(ch)`` turns a character into Blender's frame (z up, facing -y), as a user's
character usually is. A character is a dict: name, vertices (N, 3) float32, faces (F, 3)
int32, keys {name: (N, 3) float32 positions of the key at 1}, lips_group (indices or None),
regions (N,) uint8 or None (the demo head's face regions, for colouring).
"""
from __future__ import annotations

import numpy as np

from . import _native as nat

__all__ = ["arkit_head", "viseme_head", "closed_head", "plain_head", "to_blender", "VISEMES", "all_characters"]

#: Mouth-rig poses (jaw, round, protrude, spread, close, tuck) of the 15 common visemes.
VISEMES = {
    "sil": (0, 0, 0, 0, 0, 0), "PP": (0.05, 0, 0, 0, 1, 0), "FF": (0.12, 0, 0, 0.1, 0, 1),
    "TH": (0.25, 0, 0, 0.2, 0, 0), "DD": (0.3, 0, 0, 0.15, 0, 0), "kk": (0.35, 0, 0, 0.1, 0, 0),
    "CH": (0.2, 0.45, 0.7, 0, 0, 0), "SS": (0.12, 0, 0, 0.45, 0, 0), "nn": (0.25, 0, 0, 0.1, 0, 0),
    "RR": (0.2, 0.55, 0.35, 0, 0, 0), "aa": (1.0, 0, 0, 0.1, 0, 0), "E": (0.5, 0, 0, 0.6, 0, 0),
    "ih": (0.35, 0, 0, 0.5, 0, 0), "oh": (0.6, 0.6, 0.3, 0, 0, 0), "ou": (0.2, 1.0, 0.8, 0, 0, 0),
}


def _demo():
    h = nat.demo_head()
    return (np.asarray(h["vertices"], np.float32), np.asarray(h["faces"], np.int32),
            np.asarray(h["mouth_loop"], np.int32), np.asarray(h["lip_vertices"], np.int32),
            np.asarray(h["regions"], np.uint8) if "regions" in h else None)


def _rig_poses(v, lips, poses) -> np.ndarray:
    """(P, N, 3) positions of the mouth rig at each pose (P, 6)."""
    rig = nat.MouthRig(np.ascontiguousarray(v, np.float32), [int(i) for i in lips])
    return rig.animate(np.asarray(poses, np.float32), len(v))


class _Mouth:
    """Where the mouth is, for the local sculpts: centre, half width, side weights."""

    def __init__(self, v, lips):
        p = v[lips].astype(np.float64)
        self.c = p.mean(0)
        self.hw = float(p[:, 0].max() - p[:, 0].min()) / 2
        self.v = v.astype(np.float64)
        self.rel = (self.v - self.c) / self.hw  # positions in half widths from the centre

    def blob(self, at, radius):
        """A smooth bump of weights (N,) around ``at`` (half widths from the centre)."""
        d = (self.rel - np.asarray(at, float)) / np.asarray(radius, float)
        return np.exp(-np.sum(d * d, 1)) * (self.rel[:, 2] > -2.0)

    def side(self, sign):
        """Weights of the left (+1) or right (-1) half of the face, summing to 1 over both."""
        t = np.clip(0.5 + sign * self.rel[:, 0] / 0.8, 0, 1)
        return t * t * (3 - 2 * t)

    def upper(self):
        return self.blob((0, 0.45, 0.1), (1.25, 0.55, 1.0)) * (self.rel[:, 1] >= 0)

    def lower(self):
        return self.blob((0, -0.45, 0.1), (1.25, 0.6, 1.0)) * (self.rel[:, 1] < 0)

    def move(self, weights, direction_hw):
        """(N, 3) displacement: ``weights`` times a direction in half widths."""
        return weights[:, None] * (np.asarray(direction_hw, float) * self.hw)[None]


def _arkit_keys(v, lips) -> dict:
    """ARKit-style keys (all 52 names) of a head: positions at 1 (N, 3) float32."""
    m = _Mouth(v, lips)
    rig = _rig_poses(v, lips, np.eye(6) * 1.0)
    jaw, rnd, pro, spread, close, tuck = (r.astype(np.float64) - m.v for r in rig)
    d = {}
    d["jawOpen"] = jaw
    d["mouthClose"] = close
    d["mouthFunnel"] = 0.6 * rnd + 0.7 * pro
    d["mouthPucker"] = 1.0 * rnd + 1.0 * pro
    d["mouthRollLower"] = tuck
    d["mouthRollUpper"] = m.move(m.upper(), (0, -0.06, -0.08))
    d["mouthShrugLower"] = m.move(m.lower(), (0, 0.09, 0.03))
    d["mouthShrugUpper"] = m.move(m.upper(), (0, 0.06, 0.02))
    jaw_region = m.blob((0, -1.6, 0), (1.6, 1.3, 2.0)) * (m.rel[:, 1] < -0.1)
    d["jawForward"] = m.move(jaw_region, (0, 0, 0.12))
    face = m.blob((0, 0, 0), (1.5, 1.0, 1.5))
    for name, sign in (("Left", 1), ("Right", -1)):
        s = m.side(sign)
        corner = m.blob((sign * 1.0, 0, 0), (0.55, 0.45, 0.8))
        d[f"mouthStretch{name}"] = spread * s[:, None]
        d[f"mouthSmile{name}"] = m.move(corner, (sign * 0.22, 0.3, -0.08))
        d[f"mouthFrown{name}"] = m.move(corner, (sign * 0.05, -0.28, 0))
        d[f"mouthDimple{name}"] = m.move(corner, (sign * 0.12, 0.02, -0.1))
        d[f"mouthPress{name}"] = close * s[:, None]
        d[f"mouthLowerDown{name}"] = m.move(m.lower() * s, (0, -0.22, 0.02))
        d[f"mouthUpperUp{name}"] = m.move(m.upper() * s, (0, 0.18, 0.02))
        d[f"jaw{name}"] = m.move(jaw_region, (sign * 0.15, 0, 0))
        d[f"mouth{name}"] = m.move(face, (sign * 0.25, 0, 0))
        eye = (sign * 1.35, 3.4, -0.5)
        lid = m.blob((eye[0], eye[1] + 0.25, eye[2]), (0.6, 0.35, 0.6))
        d[f"eyeBlink{name}"] = m.move(lid, (0, -0.18, 0))
        d[f"eyeSquint{name}"] = m.move(m.blob((eye[0], eye[1] - 0.3, eye[2]), (0.6, 0.3, 0.6)), (0, 0.06, 0))
        d[f"eyeWide{name}"] = m.move(lid, (0, 0.07, 0))
        for look, direction in (("Down", (0, -0.03, 0)), ("Up", (0, 0.03, 0)),
                                ("In", (-sign * 0.03, 0, 0)), ("Out", (sign * 0.03, 0, 0))):
            d[f"eyeLook{look}{name}"] = m.move(m.blob(eye, (0.35, 0.3, 0.4)), direction)
        brow = m.blob((sign * 1.3, 4.3, -0.4), (0.9, 0.4, 0.8))
        d[f"browDown{name}"] = m.move(brow, (0, -0.12, 0))
        d[f"browOuterUp{name}"] = m.move(m.blob((sign * 1.8, 4.3, -0.8), (0.6, 0.4, 0.8)), (0, 0.12, 0))
        d[f"cheekSquint{name}"] = m.move(m.blob((sign * 1.4, 2.4, -0.3), (0.6, 0.4, 0.6)), (0, 0.07, 0))
        d[f"noseSneer{name}"] = m.move(m.blob((sign * 0.55, 1.75, 0.2), (0.3, 0.3, 0.4)), (0, 0.06, 0))
    d["browInnerUp"] = m.move(m.blob((0, 4.2, -0.2), (0.7, 0.4, 0.8)), (0, 0.12, 0))
    d["cheekPuff"] = m.move(m.blob((1.7, 0.3, -0.6), (0.7, 0.8, 0.9)), (0.15, 0, 0.05)) + \
        m.move(m.blob((-1.7, 0.3, -0.6), (0.7, 0.8, 0.9)), (-0.15, 0, 0.05))
    d["tongueOut"] = np.zeros_like(m.v)  # the head has no tongue: the key is empty
    from .retarget import ARKIT
    return {name: (m.v + d[name]).astype(np.float32) for name in ARKIT}


def arkit_head() -> dict:
    """The demo head, 8% wider and 5% shorter, with ARKit-style keys (52 names, in ARKit's order)."""
    v, f, loop, lips, regions = _demo()
    v = (v * np.array([1.08, 0.95, 1.0], np.float32)).astype(np.float32)
    return dict(name="ARKit head", vertices=v, faces=f, keys=_arkit_keys(v, loop), lips_group=None,
                regions=regions)


def _subdivide(v, f, regions=None, seed=1):
    """Every triangle split in four at its edge midpoints, then the vertices shuffled:
    (vertices, faces, old-to-new index map of the original vertices, regions)."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), 1)
    edges, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = len(v)
    mid = n + inv.reshape(3, -1).T  # (F, 3): midpoint of edges (0,1), (1,2), (2,0)
    nv = np.concatenate([v, (v[edges[:, 0]] + v[edges[:, 1]]) / 2]).astype(np.float32)
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    ab, bc, ca = mid[:, 0], mid[:, 1], mid[:, 2]
    nf = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                         np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)]).astype(np.int64)
    nr = None
    if regions is not None:
        nr = np.concatenate([regions, np.minimum(regions[edges[:, 0]], regions[edges[:, 1]])])
    perm = np.random.default_rng(seed).permutation(len(nv))  # new position of each vertex
    order = np.empty_like(perm)
    order[perm] = np.arange(len(nv))
    out_v = nv[order]
    out_r = nr[order] if nr is not None else None
    return out_v, perm[nf].astype(np.int32), perm[:n], out_r


def viseme_head() -> dict:
    """A re-meshed demo head (another vertex count and order) with the 15 visemes."""
    v0, f0, _, _, r0 = _demo()
    v, f, _, regions = _subdivide(v0, f0, r0)
    loop = np.asarray(nat.find_mouth_loop(v, f), np.int32)
    poses = _rig_poses(v, loop, list(VISEMES.values()))
    keys = {f"viseme_{name}": p.astype(np.float32) for name, p in zip(VISEMES, poses)}
    return dict(name="Viseme head", vertices=v, faces=f, keys=keys, lips_group=None, regions=regions)


def closed_head() -> dict:
    """The demo head with its mouth closed: the slit's upper and lower edges brought to
    0.8 mm apart and sewn with triangles (no open loop), the lips in a ``gdpnet_lips``
    group, keys spelled with _L/_R."""
    v, f, loop, lips, regions = _demo()
    v = v.copy()
    n = len(loop)
    half = n // 2  # loop[:half] is the upper lip's edge (right to left), loop[half:] the lower's back
    for k in range(half):
        a, b = loop[k], loop[n - 1 - k]
        mid = (v[a, 1] + v[b, 1]) / 2
        v[a, 1], v[b, 1] = mid + 0.0004, mid - 0.0004
    # sew the strip between the edges: quad (k, k+1) over (n-1-k, n-2-k), two triangles each
    tris = []
    for k in range(half - 1):
        a, b, c, d = loop[k], loop[k + 1], loop[n - 1 - k], loop[n - 2 - k]
        tris += [(a, c, b), (b, c, d)]
    faces = np.concatenate([f, np.asarray(tris, np.int32)])
    keys_arkit = _arkit_keys(v, loop)
    keep = {"jawOpen": "jawOpen", "mouthFunnel": "mouthFunnel", "mouthPucker": "mouthPucker",
            "mouthRollLower": "mouthRollLower", "mouthSmileLeft": "mouthSmile_L",
            "mouthSmileRight": "mouthSmile_R", "mouthStretchLeft": "mouthStretch_L",
            "mouthStretchRight": "mouthStretch_R", "mouthLowerDownLeft": "mouthLowerDown_L",
            "mouthLowerDownRight": "mouthLowerDown_R", "mouthUpperUpLeft": "mouthUpperUp_L",
            "mouthUpperUpRight": "mouthUpperUp_R", "eyeBlinkLeft": "eyeBlink_L", "eyeBlinkRight": "eyeBlink_R"}
    keys = {new: keys_arkit[old] for old, new in keep.items()}
    return dict(name="Closed head", vertices=v, faces=faces, keys=keys, lips_group=np.asarray(lips, np.int32),
                regions=regions)


def plain_head(scale: float = 10.0) -> dict:
    """The demo head without keys, ``scale`` times the size (a character in other units)."""
    v, f, _, _, regions = _demo()
    return dict(name="Plain head", vertices=(v * np.float32(scale)).astype(np.float32), faces=f, keys={},
                lips_group=None, regions=regions)


def to_blender(ch: dict) -> dict:
    """The character in Blender's frame (z up, facing -y): (x, y, z) -> (x, -z, y)."""
    def turn(p):
        p = np.asarray(p, np.float32)
        return np.stack([p[:, 0], -p[:, 2], p[:, 1]], 1).astype(np.float32)
    return dict(ch, vertices=turn(ch["vertices"]), keys={k: turn(p) for k, p in ch["keys"].items()})


def all_characters() -> list:
    """The four test characters, as a user would have them (Blender's frame for two)."""
    return [to_blender(arkit_head()), viseme_head(), closed_head(), to_blender(plain_head())]
