"""What atomic writes cost: gdpnet.atomic.save_npy against numpy.save, and the native
writers (a model file, an OBJ sequence) that write to a temporary file, fsync and rename.
Prints one JSON line per measurement: {"what", "bytes", "seconds" (median of --repeat)}.

    PYTHONPATH=. /usr/bin/python3 scripts/bench_atomic.py [--dir DIR] [--repeat 5]

DIR (default: a temporary folder under /tmp) decides the file system measured.
"""
import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import gdpnet  # noqa: E402
from gdpnet import atomic  # noqa: E402


def _median_seconds(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    folder = args.dir or tempfile.mkdtemp(prefix="gdpnet_bench_atomic_")
    os.makedirs(folder, exist_ok=True)
    for frames in (10, 300):
        a = np.random.default_rng(0).normal(0, 1, (frames, 5023, 3)).astype(np.float32)
        p = os.path.join(folder, "v.npy")
        for what, fn in (("numpy.save", lambda: np.save(p, a)), ("atomic.save_npy", lambda: atomic.save_npy(p, a))):
            s = _median_seconds(fn, args.repeat)
            print(json.dumps({"what": what, "frames": frames, "bytes": os.path.getsize(p), "seconds": round(s, 5)}),
                  flush=True)
    faces = gdpnet.demo_head()["faces"]
    n = int(faces.max()) + 1
    seq = np.random.default_rng(1).normal(0, 1, (60, n, 3)).astype(np.float32)
    out = os.path.join(folder, "seq")
    s = _median_seconds(lambda: gdpnet.write_obj_sequence(out, "f", seq, faces), args.repeat)
    size = sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out))
    print(json.dumps({"what": "write_obj_sequence (fsync per frame)", "frames": 60, "bytes": size,
                      "seconds": round(s, 5), "per_frame_ms": round(1e3 * s / 60, 3)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
