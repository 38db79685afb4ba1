"""The portable module (scripts/build_portable.sh) where none of the build's libraries exist.

* the wheel's contents: the package, the ready model git tracks (gdpnet/models/), the module
  under the developer build's name, the one bundled library (libsndfile) and the licence texts;
* its binaries: glibc 2.28 floor, no AVX-512 instruction, only PyInit__native exported
  (scripts/portable/check_module.py);
* a chroot holding only glibc's libraries, a CPython 3.11 (the interpreter, its standard
  library and those of its extension modules that need nothing but glibc), NumPy from its
  manylinux wheel and the gdpnet wheel: scripts/portable/smoke.py imports gdpnet there,
  decodes WAV/FLAC/OGG/MP3, computes features, trains, saves, loads and predicts, bakes with
  the shipped ready model where the wheel holds one, reads a
  PLY, decimates a mesh, and checks /proc/self/maps for any file from outside that set.
  Where the developer build is importable, its decoding, features and a model's prediction
  are the reference the portable module must match.

Skipped when build/portable/wheel/ has no wheel; the chroot needs root, chroot, unshare and
ffmpeg (for the FLAC/OGG/MP3 files).
"""
import glob
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import wave
import zipfile

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VERSION = open(os.path.join(ROOT, "VERSION")).read().split()[0]
WHEEL_DIR = os.path.join(ROOT, "build", "portable", "wheel")
WHEEL = os.path.join(WHEEL_DIR, f"gdpnet-{VERSION}-cp311-cp311-manylinux_2_28_x86_64.whl")
MODULE = "gdpnet/_native.cpython-311-x86_64-linux-gnu.so"
READY_MODEL = os.path.join(ROOT, "gdpnet", "models", "ready.safetensors")
CACHE = os.environ.get("GDPNET_PORTABLE_CACHE", os.path.expanduser("~/.cache/gdpnet/portable"))
# NumPy for the chroot: its manylinux wheel, pinned here (scripts/build_portable.sh fetches it).
NUMPY_REQUIREMENT = os.path.join(ROOT, "scripts", "portable", "requirements-test.txt")
# glibc's shared libraries, the only host libraries the chroot gets.
GLIBC = ["libc.so.6", "libm.so.6", "libmvec.so.1", "libpthread.so.0", "libdl.so.2", "librt.so.1",
         "libutil.so.1", "libresolv.so.2"]
GLIBC_DIR = "/lib/x86_64-linux-gnu"
# System libraries that NumPy's manylinux wheel needs (the manylinux policy lets it): the
# chroot has them for NumPy; the module's own maps are checked before NumPy is loaded.
NUMPY_SYSTEM_LIBS = ["libgcc_s.so.1"]
# ... and one that this machine's CPython 3.11 (binascii, zlib) and NumPy's libraries both need.
PYTHON_SYSTEM_LIBS = ["libz.so.1"]
LD_SO = "/lib64/ld-linux-x86-64.so.2"
# Libraries of the developer build and its toolchain: none may be in the chroot.
BUILD_LIBS = ("libstdc++", "libgcc_s", "libgomp", "libomp", "libsndfile.so", "libsoxr", "libOpenMesh",
              "libespeak", "libFLAC", "libvorbis", "libogg", "libopus", "libmpg123", "libmp3lame")
LICENCES = ["llvm-openmp", "openmesh", "libsoxr", "libsndfile", "llvm-libcxx", "llvm-libcxxabi",
            "llvm-libunwind", "zig", "eigen", "nlohmann-json", "pybind11"]

pytestmark = pytest.mark.skipif(
    not glob.glob(os.path.join(WHEEL_DIR, "*.whl")),
    reason="no portable wheel in build/portable/wheel/ (bash scripts/build_portable.sh builds it)")


def _load_script(name):
    """scripts/portable/<name>.py as a module."""
    found = importlib.util.spec_from_file_location(
        name, os.path.join(ROOT, "scripts", "portable", f"{name}.py"))
    mod = importlib.util.module_from_spec(found)
    found.loader.exec_module(mod)
    return mod


def _load_check_module():
    return _load_script("check_module")


def _load_smoke():
    return _load_script("smoke")


@pytest.fixture(scope="module")
def wheel():
    if not os.path.isfile(WHEEL):
        pytest.fail(f"build/portable/wheel/ holds {os.listdir(WHEEL_DIR)} but not {os.path.basename(WHEEL)}: "
                    "run bash scripts/build_portable.sh again")
    return WHEEL


@pytest.fixture(scope="module")
def unpacked(wheel, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("wheel"))
    zipfile.ZipFile(wheel).extractall(out)
    return out


def test_wheel_contents(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert MODULE in names
    libs = [n for n in names if n.startswith("gdpnet.libs/") and not n.endswith("/")]
    assert len(libs) == 1 and os.path.basename(libs[0]).startswith("libsndfile-"), libs
    tracked = subprocess.run(["git", "-C", ROOT, "ls-files", "--", "gdpnet/*.py", "gdpnet/*.pyi"],
                             check=True, capture_output=True, text=True).stdout.split()
    tracked = [p for p in tracked if os.path.dirname(p) == "gdpnet"]
    missing = sorted(set(tracked) - set(names))
    assert not missing, f"tracked package files missing from the wheel: {missing}"
    # The shipped ready model and its provenance (docs/ready-model.md), as git tracks them.
    models = [p for p in subprocess.run(["git", "-C", ROOT, "ls-files", "--", "gdpnet/models"], check=True,
                                        capture_output=True, text=True).stdout.split()
              if os.path.dirname(p) == "gdpnet/models"]
    missing = sorted(set(models) - set(names))
    assert not missing, f"tracked model files missing from the wheel: {missing}"
    for p in models:
        assert zipfile.ZipFile(wheel).read(p) == open(os.path.join(ROOT, p), "rb").read(), \
            f"{p} in the wheel differs from the checkout's: run bash scripts/build_portable.sh again"
    for component in LICENCES:
        assert any(n.startswith(f"gdpnet/licenses/{component}/") for n in names), f"no licence text for {component}"
    requires = zipfile.ZipFile(wheel).read("gdpnet/_native.requires").decode().split()
    assert requires[0] == "x86-64-v3" and {"avx2", "fma"} <= set(requires[1:]), requires
    info = zipfile.ZipFile(wheel).read(f"gdpnet-{VERSION}.dist-info/WHEEL").decode()
    assert "Tag: cp311-cp311-manylinux_2_28_x86_64" in info, info


def test_glibc_floor_isa_and_exports(unpacked):
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "portable", "check_module.py"),
                           unpacked, "--json"], capture_output=True, text=True)
    report = json.loads(proc.stdout)
    assert proc.returncode == 0, proc.stderr
    assert report["isa"]["avx512_total"] == 0
    assert report["isa"]["instructions"] > 100000 and report["isa"]["fma"] > 0  # real code, AVX2/FMA used
    newest = tuple(int(x) for x in report["newest_glibc"].replace("GLIBC_", "").split("."))
    assert newest <= (2, 28), report["newest_glibc"]
    assert report["exports"] == ["PyInit__native"]
    runpath = report["files"][MODULE]["runpath"]
    assert runpath == "$ORIGIN/../gdpnet.libs", runpath


def test_isa_check_sees_avx512(tmp_path):
    """The instruction counter finds EVEX code when it is there (a tiny object made with the
    system's assembler), so a 0 for the module means something."""
    asm = tmp_path / "a.s"
    asm.write_text(".text\nvpaddd %zmm1, %zmm2, %zmm3\nvpaddd %ymm17, %ymm2, %ymm3\nkmovw %k1, %eax\n"
                   "vaddps %ymm1, %ymm2, %ymm3\n")
    obj = tmp_path / "a.o"
    if not shutil.which("as"):
        pytest.skip("no assembler (binutils)")
    subprocess.run(["as", str(asm), "-o", str(obj)], check=True)
    c = _load_check_module().isa_counts(str(obj))
    assert (c["evex"], c["zmm"], c["opmask"], c["avx512_total"], c["ymm"]) == (2, 1, 1, 3, 2), c


def test_checks_refuse_the_developer_module(tmp_path):
    """The same checks on the developer module (-march=native, Debian's libraries) fail on
    each count where that build differs."""
    dev = os.path.join(ROOT, MODULE)
    if not os.path.isfile(dev):
        pytest.skip("no developer module (bash scripts/build.sh)")
    os.makedirs(tmp_path / "gdpnet")
    shutil.copy(dev, tmp_path / MODULE)
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "portable", "check_module.py"),
                           str(tmp_path), "--json"], capture_output=True, text=True)
    report = json.loads(proc.stdout)
    assert proc.returncode == 1
    problems = "\n".join(report["problems"])
    for lib in ("libstdc++.so.6", "libgomp.so.1", "libsndfile.so.1"):
        assert f"needs {lib}" in problems, problems
    assert "exports" in problems and "not only PyInit__native" in problems
    if "avx512f" in (open("/proc/cpuinfo").read() if os.path.exists("/proc/cpuinfo") else ""):
        assert report["isa"]["avx512_total"] > 0  # -march=native on this AVX-512 machine


# --- the chroot -------------------------------------------------------------------------------

def _python_candidates():
    env = os.environ.get("GDPNET_CHROOT_PYTHON")
    if env:
        yield env
    for cfg in sorted(glob.glob(os.path.join(CACHE, "tools", "*", "venv", "pyvenv.cfg"))):
        for line in open(cfg):
            if line.startswith("home"):
                yield os.path.join(line.split("=", 1)[1].strip(), "python3.11")
    yield from sorted(glob.glob(os.path.expanduser("~/.pyenv/versions/3.11*/bin/python3.11")))


def _find_python(needed):
    """A CPython 3.11 whose interpreter needs only glibc and libraries inside its own prefix."""
    probe = ("import json, os, sys, sysconfig; print(json.dumps({'v': sys.version_info[:2], "
             "'exe': os.path.realpath(sys.executable), 'prefix': sys.base_prefix, "
             "'stdlib': sysconfig.get_path('stdlib'), 'libdir': sysconfig.get_config_var('LIBDIR')}))")
    for exe in _python_candidates():
        if not os.path.exists(exe):
            continue
        try:
            info = json.loads(subprocess.run([exe, "-I", "-c", probe], check=True, capture_output=True,
                                             text=True).stdout)
        except (OSError, subprocess.CalledProcessError, ValueError):
            continue
        if tuple(info["v"]) != (3, 11):
            continue
        libs = [n for n in needed(info["exe"]) if n not in GLIBC and n != "ld-linux-x86-64.so.2"]
        if all(info["libdir"] and os.path.exists(os.path.join(info["libdir"], n)) for n in libs):
            info["libs"] = libs
            return info
    return None


def _copy(src, dst):
    os.makedirs(os.path.dirname(dst), exist_ok=True)
    try:
        os.link(os.path.realpath(src), dst)
    except OSError:
        shutil.copy2(src, dst)


def _tone(path, seconds=1.5, rate=44100):
    t = np.arange(int(seconds * rate)) / rate
    x = 0.5 * np.sin(2 * np.pi * 440 * t) + 0.2 * np.sin(2 * np.pi * 1320 * t)
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes((x * 32767).astype("<i2").tobytes())


def _numpy_wheel():
    """NumPy's pinned manylinux wheel from the downloads cache, fetched with pip if missing."""
    import hashlib
    import re

    text = open(NUMPY_REQUIREMENT).read()
    version, sha = re.search(r"^numpy==(\S+) --hash=sha256:([0-9a-f]{64})", text, re.M).groups()
    downloads = os.path.join(CACHE, "downloads")

    def cached():
        for p in glob.glob(os.path.join(downloads, f"numpy-{version}-cp311-cp311-manylinux*_x86_64*.whl")):
            if hashlib.sha256(open(p, "rb").read()).hexdigest() == sha:
                return p
        return None

    if cached() is None:
        os.makedirs(downloads, exist_ok=True)
        for py in [sys.executable, shutil.which("python3") or ""]:
            if py and subprocess.run([py, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary", ":all:",
                                      "--platform", "manylinux_2_17_x86_64", "--python-version", "3.11",
                                      "--implementation", "cp", "--abi", "cp311", "--require-hashes",
                                      "-r", NUMPY_REQUIREMENT, "-d", downloads], capture_output=True).returncode == 0:
                break
    path = cached()
    if path is None:
        pytest.skip(f"NumPy {version}'s wheel is not in {downloads} and pip could not fetch it")
    return path


def _reference(data_dir):
    """The developer build's results for the chroot's inputs (None without a developer build)."""
    try:
        import gdpnet
    except ImportError:
        return None
    if not os.path.abspath(gdpnet._native.__file__).startswith(os.path.join(ROOT, "gdpnet") + os.sep):
        return None
    ref = {}
    for ext in ("wav", "flac"):
        ref[f"samples_{ext}"], _ = gdpnet.decode_audio(os.path.join(data_dir, f"tone.{ext}"))
    ref["features"] = gdpnet.audio_features(os.path.join(data_dir, "tone.wav"), fps=30)
    smoke = _load_smoke()
    t, data = smoke.toy_trainer(gdpnet, np, n=40, d=40, frames=160, segment=80, epochs=4, seed=2)
    feats, template = data["features"], data["templates"]
    t.initialize(data)
    t.run(data)
    model = t.model()
    model.save(os.path.join(data_dir, "model.safetensors"))
    ref["model_features"] = feats[:50]
    ref["model_template"] = template[0]
    ref["predicted"] = model.predict(feats[:50], template[0], style=1)
    if os.path.isfile(READY_MODEL):
        from gdpnet import bake

        head = gdpnet.demo_head()
        ref["ready_vertices"] = bake.plan_bake(None, head["vertices"], audio=os.path.join(data_dir, "tone.wav"),
                                               scene_fps=24.0).frame_vertices()
    np.savez(os.path.join(data_dir, "reference.npz"), **ref)
    return ref


@pytest.fixture(scope="module")
def chroot(wheel, tmp_path_factory):
    if os.geteuid() != 0:
        pytest.skip("the chroot test needs root")
    for tool in ("chroot", "unshare", "mount", "ffmpeg", "readelf"):
        if not shutil.which(tool):
            pytest.skip(f"the chroot test needs {tool}")
    needed = _load_check_module().needed
    py = _find_python(needed)
    if py is None:
        pytest.skip("no CPython 3.11 that needs only glibc and its own libpython "
                    "(set GDPNET_CHROOT_PYTHON to one, e.g. a pyenv 3.11)")
    root = str(tmp_path_factory.mktemp("chroot"))

    for name in GLIBC:
        if os.path.exists(os.path.join(GLIBC_DIR, name)):
            _copy(os.path.join(GLIBC_DIR, name), root + os.path.join(GLIBC_DIR, name))
    _copy(LD_SO, root + LD_SO)
    for name in NUMPY_SYSTEM_LIBS + PYTHON_SYSTEM_LIBS:
        _copy(os.path.join(GLIBC_DIR, name), root + os.path.join(GLIBC_DIR, name))

    # The interpreter, its libpython, the standard library without tests, tools and
    # third-party packages, and only the extension modules that need nothing but glibc
    # and zlib.
    allowed = set(GLIBC) | {"ld-linux-x86-64.so.2"} | set(py["libs"]) | set(PYTHON_SYSTEM_LIBS)
    _copy(py["exe"], root + py["exe"])
    for n in py["libs"]:
        _copy(os.path.join(py["libdir"], n), root + os.path.join(py["libdir"], n))
    skip_dirs = {"site-packages", "test", "tests", "idlelib", "tkinter", "turtledemo", "ensurepip", "lib2to3"}
    skipped_ext = []
    for dirpath, dirnames, filenames in os.walk(py["stdlib"]):
        dirnames[:] = [d for d in dirnames if d not in skip_dirs and not d.startswith("config-")]
        for fn in filenames:
            src = os.path.join(dirpath, fn)
            if fn.endswith(".so"):
                if not set(needed(src)) <= allowed:
                    skipped_ext.append(fn.split(".")[0])
                    continue
            _copy(src, root + src)
    os.makedirs(os.path.join(root, "tmp"))
    os.makedirs(os.path.join(root, "proc"))

    site = os.path.join(root, "site")
    zipfile.ZipFile(_numpy_wheel()).extractall(site)
    zipfile.ZipFile(wheel).extractall(site)
    for dirpath, _, filenames in os.walk(site):
        for fn in filenames:
            if ".so" in fn:
                os.chmod(os.path.join(dirpath, fn), 0o755)

    data = os.path.join(root, "data")
    os.makedirs(data)
    _tone(os.path.join(data, "tone.wav"))
    for ext, codec in (("flac", "flac"), ("ogg", "libvorbis"), ("mp3", "libmp3lame")):
        subprocess.run(["ffmpeg", "-v", "error", "-y", "-i", os.path.join(data, "tone.wav"), "-c:a", codec,
                        os.path.join(data, f"tone.{ext}")], check=True)
    with open(os.path.join(data, "head.ply"), "w") as f:
        f.write("ply\nformat ascii 1.0\ncomment a tetrahedron\nelement vertex 4\nproperty float x\n"
                "property float y\nproperty float z\nelement face 4\nproperty list uchar int vertex_indices\n"
                "end_header\n0 0 0\n1 0 0\n0 1 0\n1.5e-42 -2e-50 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n")
    ref = _reference(data)
    shutil.copy(os.path.join(ROOT, "scripts", "portable", "smoke.py"), os.path.join(root, "smoke.py"))

    present = [os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs]
    foreign = [p for p in present if any(os.path.basename(p).startswith(b) for b in BUILD_LIBS)
               and (".so" in os.path.basename(p) or p.endswith(".a")) and "/site/gdpnet.libs/" not in p
               and os.path.basename(p) not in NUMPY_SYSTEM_LIBS + PYTHON_SYSTEM_LIBS]
    assert not foreign, f"the chroot holds libraries of the build: {foreign}"
    maps_ok = [os.path.join(GLIBC_DIR, n) for n in GLIBC + PYTHON_SYSTEM_LIBS] + [
        LD_SO, py["prefix"], os.path.dirname(py["exe"]), "/site/gdpnet", "/site/gdpnet.libs"]
    maps_numpy = ["/site/numpy", "/site/numpy.libs"] + [os.path.join(GLIBC_DIR, n) for n in NUMPY_SYSTEM_LIBS]
    ready_in_wheel = "gdpnet/models/ready.safetensors" in zipfile.ZipFile(wheel).namelist()
    return {"root": root, "python": py, "maps_ok": maps_ok, "maps_numpy": maps_numpy, "reference": ref is not None,
            "skipped_extensions": skipped_ext, "ready_model": ready_in_wheel}


def test_portable_module_in_chroot(chroot):
    root, py = chroot["root"], chroot["python"]
    args = ["/smoke.py", "--data", "/data", "--expect-prefix", "/site"]
    for p in chroot["maps_ok"]:
        args += ["--allow-map", p]
    for p in chroot["maps_numpy"]:
        args += ["--allow-map-numpy", p]
    # A private mount namespace: /proc is mounted for the chroot and gone when it ends.
    cmd = ["unshare", "--mount", "--fork", "sh", "-c", 'mount -t proc proc "$1/proc" && exec chroot "$@"',
           "sh", root, py["exe"], "-s"] + args
    env = {"PATH": "/usr/sbin:/usr/bin:/sbin:/bin", "PYTHONPATH": "/site", "PYTHONNOUSERSITE": "1",
           "PYTHONDONTWRITEBYTECODE": "1", "TMPDIR": "/tmp", "HOME": "/tmp", "LC_ALL": "C"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    lines = proc.stdout.strip().splitlines()
    assert lines, f"smoke.py printed nothing (exit {proc.returncode}):\n{proc.stderr[-3000:]}"
    result = json.loads(lines[-1])
    print(json.dumps({k: result[k] for k in ("native", "threads", "reference", "checks", "mapped_module_alone")},
                     indent=1))
    failed = {k: v for k, v in result["checks"].items() if not v.startswith("ok")}
    assert not failed, f"{failed}\n{proc.stderr[-3000:]}"
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert result["native"] == "/site/" + MODULE
    expected = {"module_location", "decode_wav", "decode_flac", "decode_ogg", "decode_mp3", "features",
                "train_save_load_predict", "read_ply", "mesh_round_trip_and_hierarchy", "openmp",
                "synthesize_says_unavailable", "mapped_files_module_alone", "mapped_files"} | ({"reference_model"} if chroot["reference"] else set()) \
        | ({"ready_model"} if chroot["ready_model"] else set())
    assert set(result["checks"]) == expected
    assert any(m.startswith("/site/gdpnet.libs/libsndfile-") for m in result["mapped_module_alone"])
    assert not any("libgcc_s" in m or "libstdc++" in m for m in result["mapped_module_alone"])
