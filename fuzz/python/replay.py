"""Replays inputs through a target of targets.py in plain Python (no atheris), with the
full traceback of a finding.

    /usr/bin/python3 fuzz/python/replay.py TARGET FILE...
"""
import os
import sys
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import targets  # noqa: E402


def main(argv) -> int:
    if len(argv) < 2 or argv[0] not in targets.TARGETS:
        print(f"usage: replay.py TARGET FILE... (targets: {', '.join(targets.TARGETS)})", file=sys.stderr)
        return 2
    bad = 0
    for path in argv[1:]:
        with open(path, "rb") as f:
            data = f.read()
        try:
            targets.TARGETS[argv[0]](data)
            print(f"{path}: ok")
        except BaseException:  # noqa: BLE001 - every finding is reported
            bad += 1
            print(f"{path}: FINDING")
            traceback.print_exc()
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
