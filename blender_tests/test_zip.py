"""The installable zip works on its own (driver: /usr/bin/python3).

    PYTHONPATH=. /usr/bin/python3 blender_tests/test_zip.py --fixtures DIR [--blender blender]

Builds the zip with scripts/build_addon.sh, installs it into a temporary user scripts
folder (BLENDER_USER_SCRIPTS) of a Blender without PYTHONPATH, bakes through the
panel's operator (zip_check.py), then runs the installed copy's headless command.
"""
import argparse
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)


def run(cmd, env, what):
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=240)
    if r.returncode != 0:
        sys.exit(f"FAIL {what} (exit {r.returncode})\n--- stdout\n{r.stdout[-3000:]}\n--- stderr\n{r.stderr[-3000:]}")
    return r


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--fixtures", required=True)
    p.add_argument("--blender", default="blender")
    a = p.parse_args()
    model, audio = os.path.join(a.fixtures, "head.safetensors"), os.path.join(a.fixtures, "speech.wav")
    with tempfile.TemporaryDirectory(prefix="gdpnet_zip_") as tmp:
        zip_path = os.path.join(tmp, "gdpnet_blender.zip")
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        run(["bash", os.path.join(REPO, "scripts", "build_addon.sh"), zip_path], env, "build_addon.sh")
        env["BLENDER_USER_SCRIPTS"] = os.path.join(tmp, "scripts")
        r = run([a.blender, "-b", "--factory-startup", "--python-exit-code", "1", "-P",
                 os.path.join(HERE, "zip_check.py"), "--", "--zip", zip_path, "--model", model, "--audio", audio],
                env, "install, enable and bake from the zip")
        print(next(ln for ln in r.stdout.splitlines() if ln.startswith("zip_check:")))
        installed = os.path.join(tmp, "scripts", "addons", "gdpnet_blender", "headless.py")
        out = os.path.join(tmp, "x.blend")
        r = run([a.blender, "-b", "--factory-startup", "--python-exit-code", "1", "-P", installed, "--",
                 "--model", model, "--audio", audio, "--demo-head", "--out", out], env,
                "the installed headless command")
        if not os.path.isfile(out) or "gdpnet bake: " not in r.stdout:
            sys.exit(f"FAIL the installed headless command wrote no {out}\n{r.stdout[-2000:]}")
        print("PASS test_zip")
    return 0


if __name__ == "__main__":
    sys.exit(main())
