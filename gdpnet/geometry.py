"""Geometry latents r_hat for the constrained variants (docs/spec.md §3).

The MGCN autoencoder (``gdpnet.MGCN``, docs/mgcn.md) is trained on the training frames'
displacements from their speaker's template, then encodes every training frame once; the
(F, 64) latents are the ``rhat`` array the Trainer pulls GDPnet's latent towards. The
MGCN needs the mesh's faces: ``--mesh`` or the ``template.ply`` that ``gdpnet synth``
writes beside the corpus (for VOCASET pass a FLAME-topology mesh, e.g. FLAME_sample.ply).
"""
from __future__ import annotations

import os
import sys
import time
from typing import Callable, Optional

import numpy as np

from . import _native as nat

#: MGCN training defaults (docs/mgcn.md): epochs and frames sampled from the training split.
MGCN_EPOCHS = 8
MGCN_MAX_FRAMES = 8192


def mesh_faces(ds, mesh: Optional[str] = None) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of the corpus's topology: ``mesh`` or DIR/template.ply."""
    path = mesh or os.path.join(ds.root, "template.ply")
    if not os.path.isfile(path):
        raise ValueError(f"the geometry autoencoder needs the mesh's faces: no {path}; pass --mesh "
                         "with a mesh of the data's topology (FLAME_sample.ply for VOCASET)")
    v, f = nat.read_mesh(path)
    if len(v) != ds.num_vertices:
        raise ValueError(f"{path} has {len(v)} vertices, the data {ds.num_vertices}")
    return v, f


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def latents_for(ds, train: dict, cache_path: Optional[str], seed: int = 0,
                progress: Optional[Callable[[str], None]] = _say, mesh: Optional[str] = None,
                epochs: int = MGCN_EPOCHS, max_frames: int = MGCN_MAX_FRAMES, threads: int = 0):
    """r_hat (F, 64) float32 for the training arrays ``train`` and a dict of figures.

    With ``cache_path``: an MGCN saved there earlier (same vertex count) is reused,
    otherwise the trained one is saved there."""
    info = {}
    t0 = time.perf_counter()
    if cache_path and os.path.isfile(cache_path):
        mg = nat.MGCN.load(cache_path)
        if mg.num_vertices != ds.num_vertices:
            raise ValueError(f"{cache_path}: an MGCN for {mg.num_vertices} vertices, the data has {ds.num_vertices}")
        info["mgcn"] = f"loaded {cache_path}"
    else:
        template, faces = mesh_faces(ds, mesh)
        mg = nat.MGCN(nat.MGCNConfig(), template, faces, seed=seed)

        def on_epoch(p):
            if progress and isinstance(p, dict) and p.get("epoch_end", True):
                progress(f"mgcn: epoch {p.get('epoch', 0) + 1}/{epochs} loss {p.get('loss', float('nan')):.4g}")

        losses = mg.train(train["vertices"], epochs=epochs, seed=seed, max_frames=max_frames, threads=threads,
                          templates=train["templates"], template_index=train["template_index"], progress=on_epoch)
        info.update(mgcn_epochs=epochs, mgcn_frames=int(min(len(train["vertices"]), max_frames or 1 << 62)),
                    mgcn_loss=[float(x) for x in losses])
        if cache_path:
            mg.save(cache_path)
    info["mgcn_train_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    rhat = mg.encode(train["vertices"], templates=train["templates"], template_index=train["template_index"],
                     threads=threads)
    info["encode_s"] = time.perf_counter() - t1
    info["frames"] = int(len(rhat))
    if progress:
        progress(f"mgcn: {len(rhat)} frames encoded in {info['encode_s']:.1f} s "
                 f"(MGCN {info['mgcn_train_s']:.1f} s)")
    return np.ascontiguousarray(rhat, np.float32), info
