"""Writes the portable gdpnet wheel before auditwheel repairs it (scripts/build_portable.sh).

The wheel holds every git-tracked gdpnet/*.py and *.pyi, the git-tracked files of
gdpnet/models/ (the shipped ready model and its provenance, docs/ready-model.md), the
portable module under the developer build's file name
(gdpnet/_native.cpython-311-x86_64-linux-gnu.so, so no loader is needed),
gdpnet/_native.requires (the CPU flags gdpnet/_cpu.py checks before loading it), the
third-party licence texts in gdpnet/licenses/ (they travel with the package folder, into
the Blender add-on too) and the metadata. Its tag is
cp311-cp311-linux_x86_64; auditwheel then bundles libsndfile and retags it manylinux_2_28.
"""
from __future__ import annotations

import argparse
import base64
import hashlib
import io
import os
import subprocess
import sys
import zipfile

MODULE_NAME = "_native.cpython-311-x86_64-linux-gnu.so"
TAG = "cp311-cp311-linux_x86_64"
# A fixed time stamp: the same inputs give the same wheel.
EPOCH = (2020, 1, 1, 0, 0, 0)


#: Package data: the folders inside gdpnet/ whose git-tracked files the wheel carries.
DATA_DIRS = ("gdpnet/models",)


def tracked_sources(root: str) -> list[str]:
    """gdpnet/*.py and gdpnet/*.pyi known to git (the package's own files, nothing stray),
    and the git-tracked files directly inside DATA_DIRS (the ready model)."""
    try:
        out = subprocess.run(["git", "-C", root, "ls-files", "-z", "--", "gdpnet/*.py", "gdpnet/*.pyi",
                              *DATA_DIRS], check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        sys.exit(f"make_wheel: cannot list the package's files with git in {root}: {exc}")
    files = sorted(p for p in out.decode().split("\0")
                   if p and (os.path.dirname(p) == "gdpnet" and p.endswith((".py", ".pyi"))
                             or os.path.dirname(p) in DATA_DIRS))
    if "gdpnet/__init__.py" not in files:
        sys.exit(f"make_wheel: git lists no gdpnet/__init__.py in {root}")
    missing = [p for p in files if not os.path.isfile(os.path.join(root, p))]
    if missing:
        sys.exit(f"make_wheel: tracked but missing in the work tree: {', '.join(missing)}")
    return files


def record_line(name: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{name},sha256={digest},{len(data)}"


def metadata(version: str) -> str:
    return "\n".join([
        "Metadata-Version: 2.1",
        "Name: gdpnet",
        f"Version: {version}",
        "Summary: GDPnet speech-driven 3D facial animation: C++ core, Python module, Blender add-on "
        "(portable build: x86-64-v3, glibc 2.28+, no speech synthesiser)",
        "License: GPL-3.0-or-later; bundled components under their own licences, see gdpnet/licenses/",
        "Requires-Python: >=3.11,<3.12",
        "Requires-Dist: numpy",
        "", ""])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--root", required=True, help="repository root")
    ap.add_argument("--version", required=True)
    ap.add_argument("--module", required=True, help="the built portable _native module")
    ap.add_argument("--licenses", required=True, help="folder of third-party licence texts")
    ap.add_argument("--requires", required=True,
                    help="the CPU level and flags the module needs (gdpnet/_native.requires, read by gdpnet/_cpu.py)")
    ap.add_argument("--out", required=True, help="folder the wheel is written to")
    a = ap.parse_args()
    if not os.path.isfile(a.module):
        sys.exit(f"make_wheel: no module at {a.module}")
    if not os.path.isdir(a.licenses):
        sys.exit(f"make_wheel: no licence folder at {a.licenses}")

    entries: list[tuple[str, bytes, int]] = []  # (name in the wheel, data, unix mode)
    for rel in tracked_sources(a.root):
        with open(os.path.join(a.root, rel), "rb") as f:
            entries.append((rel, f.read(), 0o644))
    with open(a.module, "rb") as f:
        entries.append((f"gdpnet/{MODULE_NAME}", f.read(), 0o755))
    entries.append(("gdpnet/_native.requires", (" ".join(a.requires.split()) + "\n").encode(), 0o644))
    for dirpath, dirnames, filenames in os.walk(a.licenses):
        dirnames.sort()
        for fn in sorted(filenames):
            path = os.path.join(dirpath, fn)
            rel = os.path.relpath(path, a.licenses).replace(os.sep, "/")
            with open(path, "rb") as f:
                entries.append((f"gdpnet/licenses/{rel}", f.read(), 0o644))

    dist = f"gdpnet-{a.version}.dist-info"
    project_license = os.path.join(a.root, "LICENSE")
    if os.path.isfile(project_license):
        with open(project_license, "rb") as f:
            entries.append((f"{dist}/LICENSE", f.read(), 0o644))
    entries.append((f"{dist}/METADATA", metadata(a.version).encode(), 0o644))
    wheel_info = f"Wheel-Version: 1.0\nGenerator: gdpnet scripts/portable/make_wheel.py\nRoot-Is-Purelib: false\nTag: {TAG}\n\n"
    entries.append((f"{dist}/WHEEL", wheel_info.encode(), 0o644))
    entries.append((f"{dist}/entry_points.txt", b"[console_scripts]\ngdpnet = gdpnet.cli:main\n", 0o644))
    entries.append((f"{dist}/top_level.txt", b"gdpnet\n", 0o644))
    record = "\n".join([record_line(n, d) for n, d, _ in entries] + [f"{dist}/RECORD,,", ""])
    entries.append((f"{dist}/RECORD", record.encode(), 0o644))

    os.makedirs(a.out, exist_ok=True)
    target = os.path.join(a.out, f"gdpnet-{a.version}-{TAG}.whl")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data, mode in entries:
            info = zipfile.ZipInfo(name, EPOCH)
            info.external_attr = (0o100000 | mode) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data)
    with open(target, "wb") as f:
        f.write(buf.getvalue())
    print(f"make_wheel: {target} ({len(entries)} files)")


if __name__ == "__main__":
    main()
