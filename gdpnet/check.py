"""``python3 -m gdpnet check``: can this machine run GDPnet? One line per check.

It reports the CPU, glibc and Python, which native module was loaded and what it was built
for, the shared libraries that came from outside Python and the gdpnet package, and then
runs the core once end to end on made-up data: a small model predicts vertices, a WAV file
is decoded into features, a mesh is written and read back. Exit status 0 when everything
works. Inside Blender, the same checks run with

    blender -b --python-exit-code 1 --python-expr "import gdpnet.check as c; c.main([])"
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import wave

import numpy as np

# x86-64 micro-architecture levels as /proc/cpuinfo names their flags (v2 and below are
# assumed by every x86-64 CPU the module could target).
LEVELS = {
    "x86-64-v3": ["avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe"],
    "x86-64-v4": ["avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"],
}


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


GLIBC = ("ld-linux", "libc.so", "libm.so", "libpthread.so", "libdl.so", "librt.so", "libutil.so",
         "libresolv.so", "libnss_", "libmvec.so", "libanl.so")


def _foreign_libraries(pkg_dir: str) -> list[str]:
    """Shared libraries mapped into this process from outside glibc, Python's own folders and
    the gdpnet package (with its bundled gdpnet.libs): what the machine must provide."""
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split(None, 5)[5].strip() for line in f if len(line.split(None, 5)) == 6}
    except OSError:
        return []
    import site
    import sysconfig

    paths_py = sysconfig.get_paths()
    dirs = [paths_py.get(k) for k in ("stdlib", "platstdlib", "purelib", "platlib")]
    dirs += list(getattr(site, "getsitepackages", lambda: [])()) + [os.path.dirname(pkg_dir)]
    roots = {os.path.realpath(d) for d in dirs if d}
    out = []
    for p in sorted(paths):
        name = os.path.basename(p)
        if ".so" not in name or not p.startswith("/") or name.startswith(GLIBC):
            continue
        rp = os.path.realpath(p)
        if not any(rp.startswith(r + os.sep) for r in roots):
            out.append(p)
    return out


def _write_tone(path: str, seconds: float = 0.5, rate: int = 16000) -> None:
    t = np.arange(int(seconds * rate)) / rate
    x = (0.3 * np.sin(2 * np.pi * 220 * t) * 32767).astype("<i2")
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(x.tobytes())


def _smoke(g) -> list[tuple[str, bool, str]]:
    """Runs the core on made-up data; (name, ok, detail) per step."""
    results = []

    def step(name, fn):
        try:
            results.append((name, True, fn()))
        except Exception as exc:  # noqa: BLE001 - a check reports every failure and goes on
            results.append((name, False, f"{type(exc).__name__}: {exc}"))

    with tempfile.TemporaryDirectory(prefix="gdpnet_check_") as tmp:
        wav = os.path.join(tmp, "tone.wav")

        def audio():
            _write_tone(wav)
            f = g.audio_features(wav, fps=30)
            return f"features {tuple(f.shape)} from a 0.5 s WAV"

        def predict():
            from .bake import mean_style
            from .bench import _features, _synthetic, _trainer

            n = 300
            model = _trainer(_synthetic(64, n), n, threads=0).model()
            v = model.predict(_features(30, seed=0), np.zeros((n, 3), np.float32), style=mean_style(model))
            if not np.all(np.isfinite(v)):
                raise RuntimeError("the prediction is not finite")
            return f"vertices {tuple(v.shape)}, {g.max_threads()} threads"

        def mesh():
            head = g.demo_head()
            p = os.path.join(tmp, "head.ply")
            g.write_mesh(p, head["vertices"], head["faces"])
            v, f = g.read_mesh(p)
            if not np.array_equal(v, head["vertices"]):
                raise RuntimeError("the mesh read back differs from the one written")
            return f"PLY with {len(v)} vertices written and read back"

        step("audio", audio)
        step("predict", predict)
        step("mesh", mesh)
    return results


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="one JSON object instead of lines")


def main(argv=None) -> int:
    """The check with its own argument parser (for Blender: ``main([])``)."""
    p = argparse.ArgumentParser(prog="gdpnet check", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return run(p.parse_args(argv))


def run(args) -> int:
    """Prints the report; 0 when every check passed, 1 otherwise."""
    from . import _native as nat
    from ._cpu import cpu_flags, required_flags

    import gdpnet as g

    flags = cpu_flags() or set()
    levels = [lv for lv, fl in LEVELS.items() if all(f in flags for f in fl)]
    req = required_flags()
    pkg_dir = os.path.dirname(os.path.abspath(g.__file__))
    info = {
        "cpu": _cpu_model(),
        "cpu_levels": levels,
        "machine": platform.machine(),
        "glibc": " ".join(platform.libc_ver()),
        "python": platform.python_version(),
        "gdpnet": g.__version__,
        "module": nat.__file__,
        "build": dict(nat.build_info),
        "module_requires": req[0] if req else "the CPU it was built on (developer build)",
        "system_libraries": _foreign_libraries(pkg_dir),
    }
    smoke = _smoke(g)
    ok = all(r[1] for r in smoke)
    if args.json:
        info["checks"] = {name: {"ok": good, "detail": detail} for name, good, detail in smoke}
        info["ok"] = ok
        print(json.dumps(info))
    else:
        for k, v in info.items():
            print(f"{k:<18} {', '.join(v) if isinstance(v, list) else v}")
        for name, good, detail in smoke:
            print(f"{'check ' + name:<18} {'ok' if good else 'FAILED'}: {detail}")
        print("gdpnet check: " + ("this machine runs GDPnet" if ok else "FAILED (see above)"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
