#!/usr/bin/env python3
"""Reconstruction error of the MGCN geometry autoencoder on a VOCASET-layout corpus.

Trains gdpnet.MGCN on the train split's displacements (vertex - speaker template),
then reports the mean vertex error (mean over frames and vertices of the Euclidean
distance, mm) of encode -> decode on the val and test splits, next to PCA-64 fitted on
the same training frames and the "mean displacement" baseline. Prints one JSON object.

    cd /work/mgcn && PYTHONPATH=. /usr/bin/python3 scripts/eval_mgcn.py /tmp/mgcn_corpus
"""
import argparse
import json
import time

import numpy as np

import gdpnet
from gdpnet.vocaset import VocaSet


def split_displacements(ds, split):
    frames = []
    for subj, sent in ds.available(split):
        frames.append(ds.sentence_vertices(subj, sent) - ds.templates[subj][None])
    return np.ascontiguousarray(np.concatenate(frames), dtype=np.float32)


def mean_vertex_error_mm(a, b):
    return float(np.linalg.norm(a - b, axis=-1).mean() * 1000.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corpus")
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--lr-decay", type=float, default=0.8)
    ap.add_argument("--max-frames", type=int, default=8192)
    ap.add_argument("--decoder-order", type=int, default=None)
    ap.add_argument("--linear-latent", action="store_true", help="COMA's linear latent instead of tanh")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save", default=None, help="write the trained MGCN here")
    ap.add_argument("--topology", default="/work/shared/data/flame/FLAME_sample.ply",
                    help="mesh whose faces the corpus uses")
    args = ap.parse_args()

    ds = VocaSet(args.corpus)
    train = split_displacements(ds, "train")
    subj = ds.available("train")[0][0]
    template = ds.templates[subj]
    _, faces = gdpnet.read_mesh(args.topology)  # the corpus shares this mesh's topology
    cfg = gdpnet.MGCNConfig()
    cfg.tanh_latent = not args.linear_latent
    if args.decoder_order:
        cfg.decoder_order = args.decoder_order
    t0 = time.time()
    model = gdpnet.MGCN(cfg, template, faces, seed=args.seed)
    t_hier = time.time() - t0
    t0 = time.time()
    losses = model.train(train, epochs=args.epochs, batch=args.batch, lr=args.lr, seed=args.seed,
                         max_frames=args.max_frames, lr_decay=args.lr_decay)
    t_train = time.time() - t0
    if args.save:
        model.save(args.save)
    pca = gdpnet.pca(train.reshape(len(train), -1), components=64)
    comps, mean = pca["components"], pca["mean"]
    out = {"config": json.loads(cfg.to_json()), "train_frames": len(train),
           "trained_frames": min(len(train), args.max_frames) if args.max_frames else len(train),
           "epochs": args.epochs, "batch": args.batch, "lr": args.lr, "lr_decay": args.lr_decay,
           "epoch_loss": [round(x, 5) for x in losses], "hierarchy_s": round(t_hier, 2),
           "train_s": round(t_train, 1), "fusion_weights": model.fusion_weights, "splits": {}}
    # Most of the head does not move in speech: also report the vertices that do
    # (training RMS displacement about the mean above 0.1 mm).
    active = np.sqrt(((train - mean.reshape(1, -1, 3)) ** 2).sum(-1).mean(0)) > 1e-4
    out["active_vertices"] = int(active.sum())
    for split in ("train", "val", "test"):
        d = train if split == "train" else split_displacements(ds, split)
        t0 = time.time()
        r = model.encode(d)
        t_enc = time.time() - t0
        rec = model.decode(r)
        if split == "train":  # scale of r_hat (GDPnet's r is tanh-bounded)
            out["rhat_std_mean"] = round(float(r.std(0).mean()), 4)
            out["rhat_abs_max"] = round(float(np.abs(r).max()), 4)
        flat = d.reshape(len(d), -1)
        pca_rec = (mean + ((flat - mean) @ comps.T) @ comps).reshape(d.shape)
        out["splits"][split] = {
            "frames": len(d),
            "mgcn_mm": round(mean_vertex_error_mm(rec, d), 4),
            "pca64_mm": round(mean_vertex_error_mm(pca_rec, d), 4),
            "mean_only_mm": round(mean_vertex_error_mm(mean.reshape(1, -1, 3), d), 4),
            "active_mgcn_mm": round(mean_vertex_error_mm(rec[:, active], d[:, active]), 4),
            "active_pca64_mm": round(mean_vertex_error_mm(pca_rec[:, active], d[:, active]), 4),
            "active_mean_only_mm": round(mean_vertex_error_mm(mean.reshape(1, -1, 3)[:, active], d[:, active]), 4),
            "encode_frames_per_s": round(len(d) / t_enc, 1),
        }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
