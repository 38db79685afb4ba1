"""Does this CPU run the native module? Checked before the module is loaded.

A distributable build of ``gdpnet._native`` is compiled for one instruction set level
(x86-64-v3: AVX2, FMA, BMI1/2, F16C, LZCNT, MOVBE) and writes the CPU flags it needs, as
/proc/cpuinfo names them, into ``gdpnet/_native.requires`` beside the module. Loading such
a module on an older CPU would kill the process with SIGILL at its first vector
instruction, so ``gdpnet`` compares the flags first and raises ImportError naming the
missing ones. A developer build (``-march=native``) has no such file: it runs where it was
built.
"""
from __future__ import annotations

import os

HERE = os.path.dirname(os.path.abspath(__file__))
REQUIRES = os.path.join(HERE, "_native.requires")


def cpu_flags() -> set[str] | None:
    """The CPU's feature flags from /proc/cpuinfo, or None where that cannot be read."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        return None
    return None


def required_flags(path: str = REQUIRES) -> tuple[str, list[str]] | None:
    """(level, flags) the module at ``path`` needs, or None for a developer build.

    The file holds one line: the level's name, then the flags, separated by spaces.
    """
    try:
        with open(path) as f:
            words = f.read().split()
    except FileNotFoundError:
        return None
    return (words[0], words[1:]) if words else None


def missing_flags(path: str = REQUIRES) -> tuple[str, list[str]]:
    """(level, flags this CPU lacks); an empty list where nothing is missing or unknown."""
    req = required_flags(path)
    have = cpu_flags()
    if req is None or have is None:
        return ("native" if req is None else req[0]), []
    level, flags = req
    return level, [f for f in flags if f not in have]


def check_before_import() -> None:
    """Raises ImportError when the CPU lacks an instruction the module needs."""
    level, missing = missing_flags()
    if missing:
        raise ImportError(
            f"gdpnet's native module is built for {level} CPUs, and this CPU lacks "
            f"{', '.join(missing)}. GDPnet needs an x86-64 CPU with AVX2 and FMA (Intel Haswell "
            f"of 2013 or later, AMD Excavator/Zen or later); on another CPU build the module "
            f"from source (bash scripts/build.sh), which targets the machine it runs on.")
