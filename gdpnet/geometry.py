"""Geometry latents r_hat for the constrained variants (SPEC section 3): the MGCN encoder."""
from __future__ import annotations


def latents_for(ds, train: dict, cache_path: str, seed: int = 0, progress=None):
    raise ValueError("the MGCN geometry autoencoder is not built yet; constrained variants need it")
