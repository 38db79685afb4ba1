"""The legacy add-on zip works on its own in Blender 3.x (driver: /usr/bin/python3).

    PYTHONPATH=. /usr/bin/python3 blender_tests/test_zip.py --fixtures DIR [--blender blender] [--zip FILE]

Builds gdpnet_blender.zip with scripts/build_addon.sh (the portable build when build/portable
has one, else the developer module with --dev; the output says which), checks that it carries
LICENSE, licenses/ and the vendored package, installs it into a temporary user scripts folder
(BLENDER_USER_SCRIPTS) of a Blender without PYTHONPATH, bakes through the panel's operator
(zip_check.py, which also checks where gdpnet and its bundled libraries were loaded from),
then runs the installed copy's headless command.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)


def run(cmd, env, what):
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=240)
    if r.returncode != 0:
        sys.exit(f"FAIL {what} (exit {r.returncode})\n--- stdout\n{r.stdout[-3000:]}\n--- stderr\n{r.stderr[-3000:]}")
    return r


def check_zip(path):
    """Licences, the add-on and the vendored package are in the zip; no extension manifest."""
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
    need = ["gdpnet_blender/__init__.py", "gdpnet_blender/LICENSE", "gdpnet_blender/vendor/gdpnet/__init__.py"]
    missing = [n for n in need if n not in names]
    if not any(n.startswith("gdpnet_blender/licenses/") for n in names):
        missing.append("gdpnet_blender/licenses/")
    if not any(n.startswith("gdpnet_blender/vendor/gdpnet/_native") and n.endswith(".so") for n in names):
        missing.append("gdpnet_blender/vendor/gdpnet/_native*.so")
    if missing:
        sys.exit(f"FAIL {path} lacks {', '.join(missing)}")
    if any(n.endswith("blender_manifest.toml") for n in names):
        sys.exit(f"FAIL {path} holds a blender_manifest.toml: Blender 4.2+ would take it for an extension")
    return any(n.startswith("gdpnet_blender/vendor/gdpnet.libs/") for n in names)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--fixtures", required=True)
    p.add_argument("--blender", default="blender")
    p.add_argument("--zip", help="test this legacy zip instead of building one")
    a = p.parse_args()
    model, audio = os.path.join(a.fixtures, "head.safetensors"), os.path.join(a.fixtures, "speech.wav")
    with tempfile.TemporaryDirectory(prefix="gdpnet_zip_") as tmp:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        if a.zip:
            if not os.path.isfile(a.zip):
                sys.exit(f"FAIL --zip {a.zip} does not exist")
            zip_path, kind = os.path.abspath(a.zip), "given"
        else:
            portable = os.path.isdir(os.path.join(REPO, "build", "portable", "wheel"))
            cmd = ["bash", os.path.join(REPO, "scripts", "build_addon.sh"), "--out-dir", os.path.join(tmp, "out")]
            run(cmd + ([] if portable else ["--dev"]), env, "build_addon.sh")
            zip_path = os.path.join(tmp, "out", "gdpnet_blender.zip")
            kind = "portable build" if portable else \
                "developer module (build/portable has no wheel: bash scripts/build_portable.sh)"
        bundled = check_zip(zip_path)
        print(f"test_zip: {os.path.basename(zip_path)} ({kind})")
        env["BLENDER_USER_SCRIPTS"] = os.path.join(tmp, "scripts")
        r = run([a.blender, "-b", "--factory-startup", "--python-exit-code", "1", "-P",
                 os.path.join(HERE, "zip_check.py"), "--", "--zip", zip_path, "--model", model, "--audio", audio]
                + (["--bundled"] if bundled else []),
                env, "install, enable and bake from the zip")
        for ln in r.stdout.splitlines():
            if ln.startswith("zip_check:"):
                print(ln)
        installed = os.path.join(tmp, "scripts", "addons", "gdpnet_blender", "headless.py")
        out = os.path.join(tmp, "x.blend")
        r = run([a.blender, "-b", "--factory-startup", "--python-exit-code", "1", "-P", installed, "--",
                 "--model", model, "--audio", audio, "--demo-head", "--out", out], env,
                "the installed headless command")
        if not os.path.isfile(out) or "gdpnet bake: " not in r.stdout:
            sys.exit(f"FAIL the installed headless command wrote no {out}\n{r.stdout[-2000:]}")
        # The machine check a user runs headless (README, "Check a machine").
        r = run([a.blender, "-b", "--python-exit-code", "1", "--python-expr",
                 "import sys, gdpnet_blender as g; sys.exit(g.check())"], env,
                "the installed add-on's machine check")
        if "this machine runs GDPnet" not in r.stdout:
            sys.exit(f"FAIL the installed add-on's check printed no verdict\n{r.stdout[-2000:]}")
        print(next(ln for ln in r.stdout.splitlines() if ln.startswith("build ")))
        print("PASS test_zip")
    return 0


if __name__ == "__main__":
    sys.exit(main())
