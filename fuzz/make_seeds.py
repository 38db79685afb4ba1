"""Writes the seed corpora of the fuzz targets (fuzz/corpus/<target>/) with the project's
own writers: a tiny model, training checkpoint and MGCN file, meshes through write_mesh
(PLY, OBJ) plus hand-written ASCII/big-endian PLY and OBJ variants, short WAV files
(and FLAC, OGG, MP3, AIFF through ffmpeg when it is installed) and the three JSON
configs. Every file is a few KB at most.

    PYTHONPATH=. /usr/bin/python3 fuzz/make_seeds.py [OUT]   (default fuzz/corpus)
"""
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import wave

import numpy as np

import gdpnet
from gdpnet import _native


def tiny_configs():
    """The smallest GDPnet that validates: N=4, D=2, S=2 and two-unit layers."""
    mc, tc = gdpnet.make_configs("f", num_vertices=4, feature_dim=2, num_identities=2,
                                 feature_type="toy", epochs=1, pairs_per_batch=2, threads=1)
    mc.num_coeffs, mc.latent, mc.decoder_hidden, mc.filters = 2, 2, 2, [2, 2, 2, 2]
    mc.validate()
    return mc, tc


def toy_data(mc, frames=24):
    rng = np.random.default_rng(0)
    n, d, w = mc.num_vertices, mc.feature_dim, mc.window
    return {
        "features": rng.normal(size=(frames, w, d)).astype(np.float32),
        "vertices": (0.01 * rng.normal(size=(frames, n, 3))).astype(np.float32),
        "templates": np.zeros((2, n, 3), np.float32),
        "template_index": np.asarray([i % 2 for i in range(frames)], np.int32),
        "identity": np.asarray([i % 2 for i in range(frames)], np.int32),
        "sequence_start": np.asarray([1 if i in (0, frames // 2) else 0 for i in range(frames)], np.uint8),
        "rhat": np.tanh(rng.normal(size=(frames, mc.latent))).astype(np.float32),
    }


def write(out, target, name, data):
    os.makedirs(os.path.join(out, target), exist_ok=True)
    with open(os.path.join(out, target, name), "wb") as f:
        f.write(data)


def read(path):
    with open(path, "rb") as f:
        return f.read()


def grid_mesh(nx=4, ny=4):
    """A flat (nx x ny) grid bent into a dome: (nx*ny, 3) vertices, triangles."""
    xs, ys = np.meshgrid(np.linspace(-1, 1, nx), np.linspace(-1, 1, ny))
    v = np.stack([xs.ravel(), ys.ravel(), 0.3 * (1 - xs.ravel() ** 2 - ys.ravel() ** 2)], 1)
    f = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            f += [[a, a + 1, a + nx + 1], [a, a + nx + 1, a + nx]]
    return v.astype(np.float32), np.asarray(f, np.int32)


def models(out, tmp):
    mc, tc = tiny_configs()
    t = gdpnet.Trainer(mc, tc, ["a", "b"])
    data = toy_data(mc)
    t.initialize(data)
    path = os.path.join(tmp, "m.safetensors")
    t.model().save(path)
    write(out, "model", "tiny.gdpnet", read(path))
    write(out, "safetensors", "model.safetensors", read(path))
    ck = os.path.join(tmp, "c.ckpt")
    t.save_checkpoint(ck)
    write(out, "checkpoint", "tiny.ckpt", read(ck))
    write(out, "safetensors", "checkpoint.safetensors", read(ck))
    write(out, "config_json", "model_config.json", mc.to_json().encode())
    write(out, "config_json", "train_config.json", tc.to_json().encode())


def mgcn(out, tmp):
    v, f = grid_mesh(5, 5)
    c = _native.MGCNConfig()
    c.orders, c.filters, c.latent, c.decoder_order = [1, 2], [2], 2, 1
    m = _native.MGCN(c, v, f, [2.0], 0)
    path = os.path.join(tmp, "g.mgcn")
    m.save(path)
    write(out, "mgcn", "tiny.mgcn", read(path))
    write(out, "safetensors", "mgcn.safetensors", read(path))
    write(out, "config_json", "mgcn_config.json", c.to_json().encode())


def meshes(out, tmp):
    v, f = grid_mesh(3, 3)
    for ext in ("ply", "obj"):
        path = os.path.join(tmp, "grid." + ext)
        gdpnet.write_mesh(path, v, f)
        write(out, "mesh_" + ext, "grid." + ext, read(path))
    tet_v = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    tet_f = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    ascii_ply = ["ply", "format ascii 1.0", "comment tetrahedron", "element vertex 4",
                 "property float x", "property float y", "property float z",
                 "element face 4", "property list uchar int vertex_indices", "end_header"]
    ascii_ply += ["%g %g %g" % p for p in tet_v] + ["3 %d %d %d" % t for t in tet_f]
    write(out, "mesh_ply", "tet_ascii.ply", ("\n".join(ascii_ply) + "\n").encode())
    # Big-endian binary with a quad, a double coordinate type and an extra vertex property.
    quad_v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
    head = ("ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty double x\n"
            "property double y\nproperty double z\nproperty uchar red\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n").encode()
    body = b"".join(struct.pack(">dddB", *p, 200) for p in quad_v) + struct.pack(">B4i", 4, 0, 1, 2, 3)
    write(out, "mesh_ply", "quad_be.ply", head + body)
    obj = ["# quad, texture and normal indices, a negative index", "o quad"]
    obj += ["v %g %g %g" % p for p in quad_v] + ["vt 0 0", "vt 1 0", "vt 1 1", "vn 0 0 1"]
    obj += ["f 1/1/1 2/2/1 3/3/1 4/1/1", "v 0.5 0.5 1", "f -1 1 2", "s off", "g part"]
    write(out, "mesh_obj", "quad.obj", ("\n".join(obj) + "\n").encode())


def audio(out, tmp):
    rate = 8000
    t = np.arange(400) / rate
    tone = 0.5 * np.sin(2 * np.pi * 440 * t)
    pcm = (tone * 32767).astype("<i2")
    path = os.path.join(tmp, "mono.wav")
    with wave.open(path, "wb") as w:
        w.setnchannels(1), w.setsampwidth(2), w.setframerate(rate)
        w.writeframes(pcm.tobytes())
    write(out, "audio", "mono16.wav", read(path))
    stereo = np.stack([pcm, pcm[::-1]], 1).astype("<i2")
    path = os.path.join(tmp, "stereo.wav")
    with wave.open(path, "wb") as w:
        w.setnchannels(2), w.setsampwidth(2), w.setframerate(22050)
        w.writeframes(stereo[:200].tobytes())
    write(out, "audio", "stereo16.wav", read(path))
    ffmpeg = shutil.which("ffmpeg")
    if not ffmpeg:
        print("make_seeds: no ffmpeg, only WAV audio seeds", file=sys.stderr)
        return
    src = os.path.join(tmp, "mono.wav")
    for name, args in [("f32.wav", ["-c:a", "pcm_f32le"]), ("u8.wav", ["-c:a", "pcm_u8"]),
                       ("tone.aiff", []), ("tone.flac", []), ("tone.ogg", ["-c:a", "libvorbis"]),
                       ("tone.mp3", ["-c:a", "libmp3lame", "-b:a", "32k"]),
                       ("tone.opus.ogg", ["-c:a", "libopus", "-ar", "48000"]),
                       ("alaw.wav", ["-c:a", "pcm_alaw"]), ("ima.wav", ["-c:a", "adpcm_ima_wav"])]:
        dst = os.path.join(tmp, name)
        r = subprocess.run([ffmpeg, "-v", "error", "-y", "-i", src, *args, dst], capture_output=True)
        if r.returncode == 0:
            write(out, "audio", name, read(dst))
        else:
            print("make_seeds: ffmpeg could not write %s: %s" % (name, r.stderr.decode().strip()), file=sys.stderr)


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")
    with tempfile.TemporaryDirectory() as tmp:
        models(out, tmp)
        mgcn(out, tmp)
        meshes(out, tmp)
        audio(out, tmp)
    for target in sorted(os.listdir(out)):
        files = os.listdir(os.path.join(out, target))
        size = sum(os.path.getsize(os.path.join(out, target, f)) for f in files)
        print("%-12s %3d files %8d bytes" % (target, len(files), size))


if __name__ == "__main__":
    main()
