"""Checks the portable gdpnet module in an unpacked wheel (a site folder) with binutils.

    python3 scripts/portable/check_module.py build/portable/site [--json]

For gdpnet/_native*.so and every library in gdpnet.libs/ it reports
  * the libraries each needs (DT_NEEDED): only glibc's and those the wheel carries;
  * the newest symbol version each needs from glibc: at most GLIBC_2.28 (manylinux_2_28),
    and no other library's versions (libstdc++'s GLIBCXX_, libgcc_s's GCC_, ...) but those
    the carried libraries define;
and for the module itself
  * AVX-512 instructions: EVEX-encoded ones (prefix byte 0x62), zmm registers, opmask
    registers (%k0-%k7): must be 0 (the module targets x86-64-v3, AVX2 + FMA);
  * the symbols it exports: only PyInit__native (libc++ and libomp inside stay hidden);
  * the symbols it leaves undefined: glibc's (versioned), CPython's (Py*, _Py*) and
    libsndfile's (sf_*); anything else would fail at import time.
Exits 1 naming each violation; --json prints the figures as one JSON object.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import re
import subprocess
import sys

GLIBC_LIBS = {"libc.so.6", "libm.so.6", "libmvec.so.1", "libpthread.so.0", "libdl.so.2", "librt.so.1",
              "ld-linux-x86-64.so.2"}
GLIBC_FLOOR = (2, 28)
EXPORTS = {"PyInit__native"}
# Weak references the C start-up files leave unresolved on purpose.
WEAK_OK = {"__gmon_start__", "_ITM_deregisterTMCloneTable", "_ITM_registerTMCloneTable"}
SEGMENT_OR_ADDR_PREFIX = {"26", "2e", "36", "3e", "64", "65", "67"}
OPMASK = re.compile(r"%k[0-7]\b")


def run(*cmd: str) -> str:
    try:
        return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    except FileNotFoundError:
        sys.exit(f"check_module: {cmd[0]} not found (Debian: binutils)")
    except subprocess.CalledProcessError as exc:
        sys.exit(f"check_module: {' '.join(cmd)} failed: {exc.stderr.strip()}")


def needed(path: str) -> list[str]:
    return re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", run("readelf", "-dW", path))


def runpath(path: str) -> str:
    m = re.search(r"\((?:RUNPATH|RPATH)\)\s+Library r(?:un)?path: \[([^\]]*)\]", run("readelf", "-dW", path))
    return m.group(1) if m else ""


def version_needs(path: str) -> list[str]:
    """Symbol versions the file needs from other libraries (GLIBC_2.14, ...)."""
    out = run("readelf", "-VW", path)
    part = out.split("Version needs section", 1)
    return sorted(set(re.findall(r"Name: (\S+)\s+Flags", part[1]))) if len(part) > 1 else []


def version_definitions(path: str) -> set[str]:
    """Symbol versions the file itself defines (libsndfile's libsndfile.so.1.0, ...)."""
    out = run("readelf", "-VW", path)
    part = out.split("Version definition section", 1)
    if len(part) < 2:
        return set()
    part = part[1].split("Version needs section", 1)[0].split("Version symbols section", 1)[0]
    return set(re.findall(r"Name: (\S+)", part))


def version_key(v: str) -> tuple[int, ...]:
    return tuple(int(x) for x in re.findall(r"\d+", v))


def dynamic_symbols(path: str) -> tuple[list[str], list[tuple[str, str]]]:
    """(exported names, [(undefined name with @version, binding)])."""
    exported, undefined = [], []
    for line in run("readelf", "--dyn-syms", "-W", path).splitlines():
        f = line.split()
        if len(f) < 8 or not f[0].endswith(":") or not f[0][:-1].isdigit():
            continue
        typ, bind, ndx, name = f[3], f[4], f[6], f[7]
        if not name or typ in ("SECTION", "FILE"):
            continue
        if ndx == "UND":
            undefined.append((name, bind))
        elif bind in ("GLOBAL", "WEAK", "UNIQUE"):
            exported.append(name.split("@")[0])
    return exported, undefined


def isa_counts(path: str) -> dict[str, int]:
    """AVX-512 (EVEX, zmm, opmask) and AVX2/FMA instruction counts of the file's code."""
    c = {"instructions": 0, "evex": 0, "zmm": 0, "opmask": 0, "avx512_total": 0, "ymm": 0, "fma": 0}
    proc = subprocess.Popen(["objdump", "-d", "--insn-width=16", path], stdout=subprocess.PIPE, text=True,
                            bufsize=1 << 20)
    assert proc.stdout is not None
    for line in proc.stdout:
        parts = line.rstrip("\n").split("\t")
        if len(parts) < 3 or not parts[0].strip().endswith(":"):
            continue
        c["instructions"] += 1
        code = parts[1].split()
        asm = parts[2]
        i = 0
        while i < len(code) and code[i] in SEGMENT_OR_ADDR_PREFIX:
            i += 1
        is_evex = i < len(code) and code[i] == "62"
        has_zmm = "%zmm" in asm
        has_k = bool(OPMASK.search(asm))
        c["evex"] += is_evex
        c["zmm"] += has_zmm
        c["opmask"] += has_k
        c["avx512_total"] += is_evex or has_zmm or has_k
        c["ymm"] += "%ymm" in asm
        c["fma"] += asm.lstrip().startswith("vfmadd") or asm.lstrip().startswith("vfmsub") \
            or asm.lstrip().startswith("vfnmadd")
    if proc.wait() != 0:
        sys.exit(f"check_module: objdump -d {path} failed")
    return c


def check(site: str) -> tuple[dict, list[str]]:
    problems: list[str] = []
    mods = glob.glob(os.path.join(site, "gdpnet", "_native*.so"))
    if len(mods) != 1:
        return {}, [f"expected one gdpnet/_native*.so in {site}, found {len(mods)}"]
    module = mods[0]
    libs = sorted(glob.glob(os.path.join(site, "gdpnet.libs", "*")))
    bundled = {os.path.basename(p) for p in libs}
    report: dict = {"module": os.path.relpath(module, site), "bundled": sorted(bundled), "files": {}}
    newest = (0,)
    provided = set().union(*(version_definitions(p) for p in libs)) if libs else set()
    for path in [module] + libs:
        rel = os.path.relpath(path, site)
        need = needed(path)
        vers = version_needs(path)
        glibc = [v for v in vers if v.startswith("GLIBC_")]
        top = max(glibc, key=version_key) if glibc else ""
        if top:
            newest = max(newest, version_key(top))
        report["files"][rel] = {"needed": need, "newest_glibc": top, "runpath": runpath(path)}
        for n in need:
            if n not in GLIBC_LIBS and n not in bundled:
                problems.append(f"{rel} needs {n}, which is neither glibc's nor carried in gdpnet.libs/")
        if top and version_key(top) > GLIBC_FLOOR:
            problems.append(f"{rel} needs {top}, newer than the glibc 2.28 floor")
        foreign = [v for v in vers if not v.startswith("GLIBC_") and v not in provided]
        if foreign:
            problems.append(f"{rel} needs symbol versions of other runtimes: {', '.join(foreign)}")
    report["newest_glibc"] = "GLIBC_" + ".".join(map(str, newest)) if newest != (0,) else ""

    exported, undefined = dynamic_symbols(module)
    report["exports"] = sorted(set(exported))
    if set(exported) != EXPORTS:
        extra = sorted(set(exported) - EXPORTS)
        problems.append(f"the module exports {len(exported)} symbols, not only PyInit__native: "
                        f"{', '.join(extra[:10])}{' ...' if len(extra) > 10 else ''}")
    bad_undef = []
    for name, bind in undefined:
        base, _, ver = name.partition("@")
        ver = ver.split()[0] if ver else ""
        if ver.startswith("GLIBC_") or base.startswith(("Py", "_Py")) or base.startswith("sf_"):
            continue
        if bind == "WEAK" and base in WEAK_OK:
            continue
        bad_undef.append(name)
    report["undefined_other"] = bad_undef
    if bad_undef:
        problems.append(f"the module leaves {len(bad_undef)} symbols undefined that nothing will provide: "
                        f"{', '.join(bad_undef[:10])}")

    report["isa"] = isa_counts(module)
    if report["isa"]["avx512_total"]:
        problems.append(f"the module has {report['isa']['avx512_total']} AVX-512 instructions "
                        f"(EVEX {report['isa']['evex']}, zmm {report['isa']['zmm']}, opmask {report['isa']['opmask']})")
    report["bundled_isa"] = {os.path.basename(p): isa_counts(p)["avx512_total"] for p in libs}
    report["problems"] = problems
    return report, problems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("site", help="folder holding gdpnet/ and gdpnet.libs/ (the unpacked wheel)")
    ap.add_argument("--json", action="store_true", help="print the report as one JSON object")
    a = ap.parse_args()
    report, problems = check(a.site)
    if a.json:
        print(json.dumps(report))
    elif report:
        for rel, info in report["files"].items():
            print(f"{rel}: needs {', '.join(info['needed'])}; newest glibc symbol {info['newest_glibc'] or '-'}"
                  + (f"; runpath {info['runpath']}" if info["runpath"] else ""))
        print(f"glibc floor: {report['newest_glibc']} is the newest symbol version needed (allowed: GLIBC_2.28)")
        isa = report["isa"]
        print(f"AVX-512 instructions in {report['module']}: {isa['avx512_total']} "
              f"(EVEX {isa['evex']}, zmm {isa['zmm']}, opmask {isa['opmask']}) of {isa['instructions']}; "
              f"AVX2 ymm {isa['ymm']}, FMA {isa['fma']}")
        for name, n in report["bundled_isa"].items():
            print(f"AVX-512 instructions in gdpnet.libs/{name}: {n}")
        print(f"exported symbols: {', '.join(report['exports'])}")
    for p in problems:
        print(f"check_module: FAIL: {p}", file=sys.stderr)
    if not problems and not a.json:
        print("check_module: OK")
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
