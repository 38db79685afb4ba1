"""The Blender 4.2+ extension installs and bakes through Blender's extension system (driver).

    PYTHONPATH=<repo> /usr/bin/python3 blender_tests/test_extension.py --fixtures DIR \
        --bpy-python ~/.cache/gdpnet/bpy/<version>/bin/python [--zip FILE.zip]

1. Builds the extension zip with scripts/build_addon.sh into a temporary folder (the portable
   build when build/portable has one, else the developer module with --dev; the output says
   which), or takes --zip.
2. Checks the zip's contents against its manifest: the wheels it lists are in it, LICENSE
   and licenses/ are, and the licence is GPL-3.0-or-later as in pyproject.toml.
3. Validates it with Blender's own validator: the code of `blender --command extension
   validate` (bl_pkg's command line, inside the bpy module).
4. Starts the bpy Python in a clean environment (no PYTHONPATH, no user site-packages, HOME
   and every BLENDER_USER_* folder in the temporary folder, so no real Blender set-up is read
   or changed), adds a local repository there and installs the zip into it with the code of
   `blender --command extension install-file -r REPO -e FILE.zip`, which enables it.
5. Inside that Blender: the add-on is bl_ext.<repo>.gdpnet_blender from the repository folder;
   gdpnet and its native module come from the site-packages Blender unpacked the wheel into,
   not from this checkout; the bundled libraries of a portable wheel are the ones loaded. It
   bakes the demo head with speech.wav through the installed add-on's bake() and checks the
   shape keys and that the evaluated mesh follows the model's own prediction at every frame.
   Then removes it (`blender --command extension remove REPO.gdpnet_blender`): the add-on
   and the unpacked wheel are gone.

Prints Blender's validation and install lines; exits 1 with a message on any failure.
The same file is the Blender-side script (--inside), run by the bpy Python.
"""
import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
REPO_ID = "gdpnet_test"
LICENSE = "SPDX:GPL-3.0-or-later"


def fail(msg):
    sys.exit(f"FAIL test_extension: {msg}")


def run(cmd, env, what, timeout=300):
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
    except subprocess.TimeoutExpired:
        fail(f"{what}: no result after {timeout} s")
    if r.returncode != 0:
        fail(f"{what} (exit {r.returncode})\n--- stdout\n{r.stdout[-4000:]}\n--- stderr\n{r.stderr[-4000:]}")
    return r


def clean_env(tmp):
    """An environment that reads and writes nothing of this user's Python or Blender."""
    env = {k: os.environ[k] for k in ("PATH", "LANG", "LC_ALL", "TMPDIR", "TERM") if k in os.environ}
    home = os.path.join(tmp, "home")
    for sub in ("home", "resources", "config", "scripts", "extensions"):
        os.makedirs(os.path.join(tmp, sub), exist_ok=True)
    env.update(HOME=home, PYTHONNOUSERSITE="1", PYTHONDONTWRITEBYTECODE="1",
               BLENDER_USER_RESOURCES=os.path.join(tmp, "resources"),
               BLENDER_USER_CONFIG=os.path.join(tmp, "config"),
               BLENDER_USER_SCRIPTS=os.path.join(tmp, "scripts"),
               BLENDER_USER_EXTENSIONS=os.path.join(tmp, "extensions"))
    return env


def check_zip(path):
    """The zip holds what its manifest and the licence terms ask for."""
    import tomllib

    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        if "blender_manifest.toml" not in names or "__init__.py" not in names:
            fail(f"{path}: blender_manifest.toml and __init__.py must be at the zip's root")
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    wheels = manifest.get("wheels") or []
    if len(wheels) != 1:
        fail(f"the manifest lists {len(wheels)} wheels, expected the gdpnet wheel: {wheels}")
    for w in wheels:
        if w.removeprefix("./") not in names:
            fail(f"the manifest lists {w}, which is not in the zip")
    if "LICENSE" not in names or not any(n.startswith("licenses/") for n in names):
        fail("the zip carries no LICENSE or licenses/")
    if manifest.get("license") != [LICENSE]:
        fail(f"the manifest's license is {manifest.get('license')}, expected [{LICENSE!r}]")
    with open(os.path.join(REPO, "pyproject.toml"), "rb") as f:
        project = tomllib.load(f)["project"]
    lic = project.get("license")
    lic = lic.get("text") if isinstance(lic, dict) else lic  # {text = ...} for setuptools < 77
    if lic != LICENSE.removeprefix("SPDX:"):
        fail(f"pyproject.toml's license is {lic!r}, the manifest's is {LICENSE}")
    return manifest, os.path.basename(wheels[0])


def driver(a):
    if not os.path.isfile(a.bpy_python):
        fail(f"--bpy-python {a.bpy_python} does not exist (make the environments: bash scripts/bpy_envs.sh)")
    model, audio = (os.path.join(a.fixtures, f) for f in ("head.safetensors", "speech.wav"))
    for f in (model, audio):
        if not os.path.isfile(f):
            fail(f"fixture {f} is missing (blender_tests/make_fixtures.py writes it)")
    with tempfile.TemporaryDirectory(prefix="gdpnet_ext_") as tmp:
        env = clean_env(tmp)
        if a.zip:
            if not os.path.isfile(a.zip):
                fail(f"--zip {a.zip} does not exist")
            zip_path, kind = os.path.abspath(a.zip), "given"
        else:
            portable = os.path.isdir(os.path.join(REPO, "build", "portable", "wheel"))
            cmd = ["bash", os.path.join(REPO, "scripts", "build_addon.sh"), "--out-dir", os.path.join(tmp, "out")]
            if not portable:
                cmd.append("--dev")
            r = run(cmd, dict(os.environ), "scripts/build_addon.sh")
            zips = [f for f in os.listdir(os.path.join(tmp, "out")) if f.startswith("gdpnet_blender-")]
            if len(zips) != 1:
                fail(f"build_addon.sh wrote {zips}, expected one gdpnet_blender-<version>-<platform>.zip")
            zip_path = os.path.join(tmp, "out", zips[0])
            kind = "portable build" if portable else \
                "developer module (build/portable has no wheel: bash scripts/build_portable.sh)"
        manifest, wheel = check_zip(zip_path)
        print(f"test_extension: {os.path.basename(zip_path)} ({kind}), wheel {wheel}")

        r = run([a.bpy_python, "-I", os.path.abspath(__file__), "--inside", "validate", "--zip", zip_path],
                env, "Blender's extension validator")
        for line in r.stdout.splitlines():
            if line.startswith(("validate:", "Success", "STATUS", "FATAL", "Error")):
                print(f"  {line}")

        r = run([a.bpy_python, "-I", os.path.abspath(__file__), "--inside", "install", "--zip", zip_path,
                 "--repo-dir", os.path.join(tmp, "repo"), "--model", model, "--audio", audio],
                env, "install, enable and bake in Blender")
        lines = r.stdout.splitlines()
        log = [ln for ln in lines if ln.startswith(("STATUS", "WARNING")) or "Writing user preferences" in ln]
        if not any("Installed" in ln and manifest["id"] in ln for ln in log):
            fail(f"Blender printed no install line for {manifest['id']}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
        for line in lines:
            if line.startswith("ext_check:") or line in log:
                print(f"  {line.strip()}")
        prefs = os.path.join(env["BLENDER_USER_CONFIG"], "userpref.blend")
        if not os.path.isfile(prefs):
            fail(f"Blender wrote its preferences elsewhere than {prefs}")
    print("PASS test_extension")
    return 0


# ---------------------------------------------------------------------------------------------
# Blender side (the bpy Python, isolated: nothing of this repository is on sys.path)

def inside_validate(a):
    import bpy
    from bl_pkg import bl_extension_cli

    print(f"validate: Blender {bpy.app.version_string}, blender --command extension validate {a.zip}", flush=True)
    return bl_extension_cli.cli_extension_handler(["validate", a.zip])


def inside_install(a):
    import bpy
    import numpy as np
    from bl_pkg import bl_extension_cli

    def check(cond, msg):
        if not cond:
            raise SystemExit(f"ext_check: FAIL {msg}")

    ext_root = os.path.realpath(os.environ["BLENDER_USER_EXTENSIONS"])
    check(os.path.realpath(bpy.utils.user_resource("EXTENSIONS")) == ext_root,
          f"Blender's extensions folder is {bpy.utils.user_resource('EXTENSIONS')}, not {ext_root}")
    rc = bl_extension_cli.cli_extension_handler(["repo-add", "--name", "GDPnet test", "--directory", a.repo_dir,
                                                 REPO_ID])
    check(rc == 0, f"repo-add {REPO_ID} returned {rc}")
    sys.stdout.flush()
    rc = bl_extension_cli.cli_extension_handler(["install-file", "-r", REPO_ID, "-e", a.zip])
    sys.stdout.flush()
    check(rc == 0, f"install-file returned {rc}")

    name = f"bl_ext.{REPO_ID}.gdpnet_blender"
    check(name in bpy.context.preferences.addons, f"{name} is not enabled after install-file -e")
    mod = sys.modules.get(name)
    check(mod is not None, f"{name} is enabled but not imported")
    repo_dir = os.path.realpath(a.repo_dir)
    check(os.path.realpath(mod.__file__).startswith(repo_dir + os.sep), f"{name} loaded from {mod.__file__}")

    gdpnet = mod._deps.gdpnet()
    site = os.path.join(ext_root, ".local", "lib", f"python{sys.version_info[0]}.{sys.version_info[1]}",
                        "site-packages")
    for m in (gdpnet, gdpnet._native):
        check(os.path.realpath(m.__file__).startswith(site + os.sep),
              f"{m.__name__} loaded from {m.__file__}, not from the wheel's site-packages {site}")
    libs_dir = os.path.join(site, "gdpnet.libs")
    with open("/proc/self/maps") as f:
        mapped = sorted({ln.split()[-1] for ln in f if ln.rstrip().endswith(".so") or ".so." in ln})
    bundled = [os.path.basename(p) for p in mapped if p.startswith(libs_dir + os.sep)]
    if os.path.isdir(libs_dir):
        check(bundled, f"none of the wheel's bundled libraries ({os.listdir(libs_dir)}) is loaded")
    info = dict(getattr(gdpnet._native, "build_info", {}))
    print(f"ext_check: Blender {bpy.app.version_string}: add-on {name} from {os.path.dirname(mod.__file__)}; "
          f"gdpnet {gdpnet.__version__} from {os.path.dirname(gdpnet.__file__)} "
          f"(module for {info.get('isa', '?')}, glibc {info.get('glibc_headers', '?')}); "
          f"bundled libraries loaded: {', '.join(bundled) or 'none (developer build)'}", flush=True)

    # Bake the demo head with the installed add-on's bake() and compare with the model itself.
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    head = gdpnet.demo_head()
    me = bpy.data.meshes.new("head")
    me.from_pydata(head["vertices"].tolist(), [], head["faces"].tolist())
    obj = bpy.data.objects.new("head", me)
    scene = bpy.context.scene
    scene.collection.objects.link(obj)
    scene.render.fps, scene.render.fps_base = 24, 1
    start = 5
    mod.bake(obj, a.model, audio=a.audio, style="bob", mode="basis", start_frame=start, scene=scene)
    keys = obj.data.shape_keys
    check(keys is not None and len(keys.key_blocks) > 1, "the bake wrote no shape keys")
    model = gdpnet.Model.load(a.model)
    ref = model.predict(gdpnet.audio_features(a.audio, fps=model.fps), head["vertices"], style="bob")
    ref = gdpnet.bake.resample(ref, model.fps, 24.0)
    rest = head["vertices"].astype(np.float64)
    # blender_tests/mesh_eval.py by its path: the repository stays off sys.path here.
    found = importlib.util.spec_from_file_location("mesh_eval", os.path.join(HERE, "mesh_eval.py"))
    mesh_eval = importlib.util.module_from_spec(found)
    found.loader.exec_module(mesh_eval)
    worst, moved = mesh_eval.deviation(obj, ref, start, rest)
    check(moved > 1e-3, f"the evaluated mesh moves at most {moved:.3g} m over the bake")
    check(worst <= 1e-5, f"the evaluated mesh differs from the prediction by up to {worst:.3g} m")
    print(f"ext_check: baked {len(keys.key_blocks)} shape keys, {len(ref)} frames from frame {start}: "
          f"the mesh moves up to {moved * 1000:.2f} mm, max error against the prediction {worst:.2g} m",
          flush=True)

    # The machine check a user runs in Blender (README, "Check a machine") passes with the
    # installed package and finds no system library besides glibc in the portable build.
    import io
    import json as _json
    from contextlib import redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = mod.check(["--json"])
    report = _json.loads(buf.getvalue())
    check(rc == 0 and report["ok"], f"gdpnet check failed inside Blender: {report}")
    if os.path.isdir(libs_dir):
        check(report["module_requires"] == "x86-64-v3",
              f"the portable module names no CPU requirement: {report['module_requires']}")
        # Blender's own process may map some of these (bpy 4.2 loads the system's libgomp),
        # so only libraries Blender does not use are named here; the module's own needs are
        # checked on the binary (scripts/portable/check_module.py) and in a chroot.
        gdpnet_libs = [p for p in report["system_libraries"]
                       if any(k in os.path.basename(p) for k in ("sndfile", "OpenMesh", "soxr", "espeak"))]
        check(not gdpnet_libs, f"the module pulled in system libraries: {gdpnet_libs}")
    print(f"ext_check: gdpnet check in Blender: ok ({report['build']['isa']}, "
          f"requires {report['module_requires']})", flush=True)

    # Uninstalling (blender --command extension remove REPO.ID) takes the wheel's files away too.
    rc = bl_extension_cli.cli_extension_handler(["remove", f"{REPO_ID}.gdpnet_blender"])
    sys.stdout.flush()
    check(rc == 0, f"remove returned {rc}")
    check(name not in bpy.context.preferences.addons, f"{name} is still enabled after remove")
    left = [p for p in (os.path.join(repo_dir, "gdpnet_blender"), os.path.join(site, "gdpnet"))
            if os.path.exists(p)]
    check(not left, f"remove left {left}")
    print(f"ext_check: removed: no add-on in {repo_dir}, no gdpnet in {site}", flush=True)
    return 0


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--fixtures")
    p.add_argument("--bpy-python")
    p.add_argument("--zip", help="test this extension zip instead of building one")
    p.add_argument("--inside", choices=["validate", "install"], help=argparse.SUPPRESS)
    p.add_argument("--repo-dir", help=argparse.SUPPRESS)
    p.add_argument("--model", help=argparse.SUPPRESS)
    p.add_argument("--audio", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.inside == "validate":
        return inside_validate(a)
    if a.inside == "install":
        return inside_install(a)
    if not a.fixtures or not a.bpy_python:
        p.error("--fixtures and --bpy-python are required")
    return driver(a)


if __name__ == "__main__":
    sys.exit(main())
