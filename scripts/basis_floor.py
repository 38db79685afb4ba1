"""The best error a trained model's output layer can express on a corpus.

GDPnet and VOCA end in a linear layer y = template + b + W c (W: 3N x 50, initialised as
the PCA basis of the training displacements, then trained). Whatever the encoder and
decoder do, a prediction lies in template + b + span(W). This script projects every
ground-truth frame onto that affine space (least squares per frame) and reports the mean
vertex error of the projection in mm per split: if it is far below the model's own
error, the output basis is not what limits the model.

    /usr/bin/python3 scripts/basis_floor.py --model M.safetensors --data DIR [--json]
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from gdpnet import _native as nat  # noqa: E402
from gdpnet import vocaset  # noqa: E402


def basis_floor(model, ds, split: str, every: int = 1) -> dict:
    """{'mve_mm', 'frames'}: projection error of the split's frames (every ``every``-th
    sentence) onto the model's output space."""
    params = model.parameters()
    w = params["dec.out.weight"].astype(np.float64)  # (3N, K)
    b = params["dec.out.bias"].astype(np.float64)    # (3N,)
    pinv = np.linalg.pinv(w)                        # (K, 3N)
    total, frames = 0.0, 0
    for subj, sent in ds.available(split)[::every]:
        gt = ds.sentence_vertices(subj, sent).reshape(-1, w.shape[0]).astype(np.float64)
        d = gt - ds.templates[subj].reshape(1, -1) - b
        residual = d - (d @ pinv.T) @ w.T
        err = np.linalg.norm(residual.reshape(len(d), -1, 3), axis=2).mean(axis=1)
        total += float(err.sum())
        frames += len(err)
    return {"mve_mm": 1e3 * total / max(frames, 1), "frames": frames}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", required=True, help="a VOCASET folder or synthetic corpus")
    ap.add_argument("--train-every", type=int, default=8,
                    help="use every k-th training sentence (default 8; the training split is large)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        model = nat.Model.load(args.model)
        ds = vocaset.VocaSet(args.data)
    except (OSError, ValueError, RuntimeError) as e:
        raise SystemExit(f"basis_floor: {e}")
    if model.num_vertices != ds.num_vertices:
        raise SystemExit(f"basis_floor: the model has {model.num_vertices} vertices, the data {ds.num_vertices}")
    out = {}
    for split in ("train", "val", "test"):
        if ds.split_sentences(split):
            out[split] = basis_floor(model, ds, split, args.train_every if split == "train" else 1)
    if args.json:
        print(json.dumps(out))
    else:
        for split, r in out.items():
            print(f"{split:5s} output-basis floor {r['mve_mm']:.4f} mm ({r['frames']} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
