"""Exercises an installed portable gdpnet: the checks tests/test_portable.py runs in a chroot
that holds nothing but glibc, a CPython 3.11, NumPy and the wheel.

    python3 smoke.py --data DIR [--expect-prefix /site] [--allow-map PREFIX ...]

DIR holds tone.wav, tone.flac, tone.ogg, tone.mp3 (1.5 s: 440 Hz + 1320 Hz), head.ply
(ASCII, written by hand, with subnormal coordinates) and, when a developer build made them, reference.npz with
model.safetensors (the developer build's features, decoded samples and predictions).
Checks: the module's location; decoding of each format (rate, length, pitch); native
features; a small model trained here, saved, loaded and predicting; the reference model
predicting what the developer build predicted; the shipped ready model (where the package
holds one) baking tone.wav onto the demo head, against the developer build's vertices when
reference.npz has them; PLY/OBJ reading and writing; the mesh
hierarchy (OpenMesh's decimater); OpenMP threads; synthesize() saying this build has no
speech synthesiser; and, with --allow-map, that every file mapped into the process lies
under one of the allowed prefixes: once with the module loaded alone, once with NumPy and
the whole package (then --allow-map-numpy adds NumPy's own system libraries). Prints one JSON object; exits 1 if any check failed.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import traceback

RESULTS: dict[str, str] = {}
info: dict = {}


def toy_trainer(gdpnet, np, *, n, d, frames, segment, epochs, seed):
    """A small variant-(f) trainer over a toy corpus: `frames` frames of `n` vertices that
    follow `d` random features through a fixed random basis, two identities taking turns
    every `segment` frames. Returns (trainer, data); the trainer is not initialised."""
    rng = np.random.default_rng(seed + 4)
    feats = rng.normal(0, 1, (frames, 16, d)).astype(np.float32)
    template = rng.normal(0, 0.1, (1, n, 3)).astype(np.float32)
    basis = rng.normal(0, 0.01, (d, n * 3)).astype(np.float32)
    verts = (template + (np.tanh(feats[:, 8, :]) @ basis).reshape(frames, n, 3)).astype(np.float32)
    starts = np.zeros(frames, np.uint8)
    starts[::segment] = 1
    data = {"features": feats, "vertices": verts, "templates": template,
            "template_index": np.zeros(frames, np.int32),
            "identity": (np.arange(frames) // segment % 2).astype(np.int32),
            "sequence_start": starts, "rhat": rng.normal(0, 1, (frames, 16)).astype(np.float32)}
    mc, tc = gdpnet.make_configs("f", num_vertices=n, feature_dim=d, num_identities=2, feature_type="toy",
                                 epochs=epochs, pairs_per_batch=16, learning_rate=2e-3, seed=seed, threads=2)
    mc.num_coeffs, mc.latent, mc.decoder_hidden, mc.filters = 8, 16, 32, [8, 8, 16, 16]
    return gdpnet.Trainer(mc, tc, ["a", "b"]), data


def mapped_files() -> set[str]:
    """Paths of the files mapped into this process (/proc/self/maps)."""
    mapped = set()
    with open("/proc/self/maps") as fh:
        for line in fh:
            parts = line.split(maxsplit=5)
            if len(parts) == 6 and parts[5].startswith("/"):
                mapped.add(parts[5].strip().replace(" (deleted)", ""))
    return mapped


def outside(mapped: set[str], prefixes: list[str]) -> list[str]:
    allowed = [p.rstrip("/") for p in prefixes]
    return sorted(m for m in mapped if not any(m == p or m.startswith(p + "/") for p in allowed))


def check(name):
    def wrap(fn):
        def run(*args):
            try:
                detail = fn(*args)
                RESULTS[name] = "ok" + (f": {detail}" if detail else "")
            except Exception as exc:  # noqa: BLE001 - every failure is reported by name
                RESULTS[name] = "FAIL: " + "".join(traceback.format_exception_only(type(exc), exc)).strip()
        return run
    return wrap


def dominant_hz(x, rate):
    import numpy as np

    mid = x[len(x) // 4: 3 * len(x) // 4]
    spec = np.abs(np.fft.rfft(mid * np.hanning(len(mid))))
    return float(np.argmax(spec) * rate / len(mid))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--expect-prefix", help="gdpnet and its module must be loaded from under this folder")
    ap.add_argument("--allow-map", action="append", default=[],
                    help="a path prefix that mapped files may have (repeat); none: the maps are not checked")
    ap.add_argument("--allow-map-numpy", action="append", default=[],
                    help="a path prefix allowed once NumPy is loaded (its own system libraries)")
    a = ap.parse_args()

    if a.allow_map:
        # The module alone first, before NumPy brings in its own libraries (libgcc_s, libz):
        # what is mapped then is what gdpnet._native itself needs.
        @check("mapped_files_module_alone")
        def _():
            import glob
            import importlib.machinery
            import importlib.util

            paths = [p for d in sys.path if d for p in glob.glob(os.path.join(d, "gdpnet", "_native*.so"))]
            if not paths:
                raise AssertionError(f"no gdpnet/_native*.so on sys.path {sys.path}")
            loader = importlib.machinery.ExtensionFileLoader("gdpnet._native", paths[0])
            spec = importlib.util.spec_from_file_location("gdpnet._native", paths[0], loader=loader)
            importlib.util.module_from_spec(spec)
            # CPython keeps the loaded extension: the package's own import below reuses it.
            sys.modules.pop("gdpnet._native", None)
            if "numpy" in sys.modules:
                raise AssertionError("loading the module imported NumPy")
            mapped = mapped_files()
            stray = outside(mapped, a.allow_map)
            if stray:
                raise AssertionError(f"files mapped from outside the allowed set: {stray}")
            info["mapped_module_alone"] = sorted(mapped)
            return f"{len(mapped)} files, all allowed"
        _()

    import numpy as np

    import gdpnet

    data = a.data
    ref = None
    if os.path.exists(os.path.join(data, "reference.npz")):
        ref = dict(np.load(os.path.join(data, "reference.npz")))
    info.update({"gdpnet": gdpnet.__file__, "native": gdpnet._native.__file__, "version": gdpnet.__version__,
            "threads": gdpnet.max_threads(), "reference": ref is not None})

    @check("module_location")
    def _():
        b = gdpnet._native.build_info
        if b.get("target") == "native" or b.get("isa") != "x86-64-v3":
            raise AssertionError(f"build_info {dict(b)} is not the portable build's")
        if a.expect_prefix:
            for f in (gdpnet.__file__, gdpnet._native.__file__):
                if not os.path.abspath(f).startswith(a.expect_prefix.rstrip("/") + "/"):
                    raise AssertionError(f"{f} is not under {a.expect_prefix}")
        return gdpnet._native.__file__
    _()

    for ext in ("wav", "flac", "ogg", "mp3"):
        @check(f"decode_{ext}")
        def _(ext=ext):
            x, rate = gdpnet.decode_audio(os.path.join(data, f"tone.{ext}"))
            if rate != 16000 or x.dtype != np.float32 or x.ndim != 1:
                raise AssertionError(f"rate {rate}, dtype {x.dtype}, shape {x.shape}")
            dur = len(x) / rate
            # MP3 and Vorbis may add an encoder delay; the tone lasts 1.5 s.
            if not 1.45 <= dur <= 1.6:
                raise AssertionError(f"decoded {dur:.3f} s, expected 1.5 s")
            hz = dominant_hz(x, rate)
            if abs(hz - 440.0) > 5:
                raise AssertionError(f"dominant frequency {hz:.1f} Hz, expected 440 Hz")
            if ref is not None and ext in ("wav", "flac"):
                r = ref[f"samples_{ext}"]
                if r.shape != x.shape or float(np.max(np.abs(r - x))) > 1e-4:
                    raise AssertionError(f"differs from the developer build's decoding "
                                         f"(shapes {x.shape} / {r.shape})")
            return f"{dur:.3f} s, {hz:.1f} Hz"
        _()

    @check("features")
    def _():
        w = gdpnet.audio_features(os.path.join(data, "tone.wav"), fps=30)
        if w.shape != (45, 16, 40) or not np.all(np.isfinite(w)):
            raise AssertionError(f"shape {w.shape}, finite {bool(np.all(np.isfinite(w)))}")
        if ref is not None:
            err = float(np.max(np.abs(w - ref["features"])))
            if err > 5e-3:  # normalised log-mel: unit scale; compilers differ in the last bits
                raise AssertionError(f"differs from the developer build's features by {err:g}")
            return f"{w.shape}, max difference to the developer build {err:.2e}"
        return str(w.shape)
    _()

    @check("train_save_load_predict")
    def _():
        n, d, frames = 30, 40, 120
        t, data_ = toy_trainer(gdpnet, np, n=n, d=d, frames=frames, segment=60, epochs=3, seed=1)
        feats, template = data_["features"], data_["templates"]
        t.initialize(data_)
        before = t.evaluate(data_)["val_loss"]
        t.run(data_)
        after = t.evaluate(data_)["val_loss"]
        if not after < before:
            raise AssertionError(f"training did not lower the loss ({before:g} -> {after:g})")
        path = os.path.join(os.environ.get("TMPDIR", "/tmp"), "smoke.safetensors")
        t.model().save(path)
        m = gdpnet.Model.load(path)
        v = m.predict(feats[:20], template[0], style="b")
        if v.shape != (20, n, 3) or not np.all(np.isfinite(v)):
            raise AssertionError(f"prediction shape {v.shape}")
        if not np.array_equal(v, t.model().predict(feats[:20], template[0], style="b")):
            raise AssertionError("the loaded model predicts differently")
        return f"loss {before:.3g} -> {after:.3g}, predicted {v.shape}"
    _()

    if ref is not None:
        @check("reference_model")
        def _():
            m = gdpnet.Model.load(os.path.join(data, "model.safetensors"))
            v = m.predict(ref["model_features"], ref["model_template"], style=1)
            scale = float(np.max(np.abs(ref["predicted"] - ref["model_template"]))) or 1.0
            err = float(np.max(np.abs(v - ref["predicted"])))
            if v.shape != ref["predicted"].shape or err > 1e-4 * scale + 1e-6:
                raise AssertionError(f"differs from the developer build's prediction by {err:g} "
                                     f"(displacements up to {scale:g})")
            return f"{v.shape}, max difference {err:.2e} (displacements up to {scale:.2e})"
        _()

    if os.path.isfile(os.path.join(os.path.dirname(gdpnet.__file__), "models", "ready.safetensors")):
        @check("ready_model")
        def _():
            path = gdpnet.ready_model_path()
            if a.expect_prefix and not os.path.abspath(path).startswith(a.expect_prefix.rstrip("/") + "/"):
                raise AssertionError(f"{path} is not under {a.expect_prefix}")
            from gdpnet import bake

            h = gdpnet.demo_head()
            plan = bake.plan_bake(None, h["vertices"], audio=os.path.join(data, "tone.wav"), scene_fps=24.0)
            v = plan.frame_vertices()
            if v.shape != (plan.num_frames, len(h["vertices"]), 3) or not np.all(np.isfinite(v)):
                raise AssertionError(f"baked vertices of shape {v.shape}")
            if ref is not None and "ready_vertices" in ref:
                scale = float(np.max(np.abs(ref["ready_vertices"] - h["vertices"]))) or 1.0
                err = float(np.max(np.abs(v - ref["ready_vertices"])))
                if v.shape != ref["ready_vertices"].shape or err > 1e-4 * scale + 1e-6:
                    raise AssertionError(f"differs from the developer build's bake by {err:g} "
                                         f"(displacements up to {scale:g})")
                return f"{plan.num_frames} frames on the demo head, max difference {err:.2e}"
            return f"{plan.num_frames} frames on the demo head"
        _()

    @check("read_ply")
    def _():
        v, f = gdpnet.read_mesh(os.path.join(data, "head.ply"))
        # 1.5e-42 is subnormal in float32 and -2e-50 underflows to -0: both must read.
        want_v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1.5e-42, -2e-50, 1]], np.float32)
        want_f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32)
        if not (np.array_equal(v, want_v) and np.array_equal(f, want_f)):
            raise AssertionError(f"read {v.tolist()} / {f.tolist()}")
        return f"{len(v)} vertices, {len(f)} faces"
    _()

    @check("mesh_round_trip_and_hierarchy")
    def _():
        h = gdpnet.demo_head()
        tmp = os.environ.get("TMPDIR", "/tmp")
        for ext in ("ply", "obj"):
            p = os.path.join(tmp, f"demo.{ext}")
            gdpnet.write_mesh(p, h["vertices"], h["faces"])
            v, f = gdpnet.read_mesh(p)
            if not (np.array_equal(v, h["vertices"]) and np.array_equal(f, h["faces"])):
                raise AssertionError(f"{ext} round trip changed the mesh")
        hier = gdpnet.MeshHierarchy(h["vertices"], h["faces"])
        sizes = list(hier.sizes)
        if len(sizes) < 2 or sizes[0] != len(h["vertices"]) or any(b >= a for a, b in zip(sizes, sizes[1:])):
            raise AssertionError(f"hierarchy sizes {sizes}")
        return f"demo head {sizes[0]} vertices; decimated levels {sizes}"
    _()

    @check("openmp")
    def _():
        if gdpnet.max_threads() < 1:
            raise AssertionError(f"max_threads() = {gdpnet.max_threads()}")
        return f"{gdpnet.max_threads()} threads"
    _()

    @check("synthesize_says_unavailable")
    def _():
        try:
            gdpnet.synthesize("Hello.")
        except RuntimeError as exc:
            if "no speech synthesiser" not in str(exc):
                raise AssertionError(f"unexpected message: {exc}") from exc
            return None
        raise AssertionError("synthesize() returned instead of raising RuntimeError")
    _()

    if a.allow_map:
        @check("mapped_files")
        def _():
            mapped = mapped_files()
            stray = outside(mapped, a.allow_map + a.allow_map_numpy)
            info["mapped"] = sorted(mapped)
            if stray:
                raise AssertionError(f"files mapped from outside the allowed set: {stray}")
            if not any("gdpnet.libs/libsndfile" in m for m in mapped):
                raise AssertionError("the wheel's libsndfile is not the one loaded")
            return f"{len(mapped)} files, all allowed"
        _()

    info["checks"] = RESULTS
    print(json.dumps(info))
    return 0 if all(v.startswith("ok") for v in RESULTS.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
