"""One-call training on NumPy arrays, on top of gdpnet.Trainer."""
from __future__ import annotations

from typing import Callable, Optional, Sequence

from ._native import ModelConfig, TrainConfig, Trainer, apply_variant


def make_configs(variant: str = "f", *, num_vertices: int = 5023, feature_dim: int = 29,
                 num_identities: int = 8, feature_type: str = "deepspeech", fps: float = 60.0,
                 **train_options) -> tuple[ModelConfig, TrainConfig]:
    """Model and train configs for one of the paper's ablation variants (a-f).

    ``train_options`` set TrainConfig fields by name (epochs=..., seed=..., threads=...).
    """
    mc, tc = ModelConfig(), TrainConfig()
    mc.num_vertices, mc.feature_dim, mc.num_identities = num_vertices, feature_dim, num_identities
    mc.feature_type, mc.fps = feature_type, fps
    apply_variant(variant, mc, tc)
    for key, value in train_options.items():
        if not hasattr(tc, key):
            raise ValueError(f"unknown training option '{key}'")
        setattr(tc, key, value)
    mc.validate()
    tc.validate()
    return mc, tc


def train(data: dict, identity_names: Sequence[str], variant: str = "f", *,
          validation: Optional[dict] = None,
          progress: Optional[Callable[[dict], None]] = None,
          cancel: Optional[Callable[[], bool]] = None, **options):
    """Trains a model on ``data`` (a dict of arrays, see Trainer.run) and returns
    ``(model, history, completed)``. Sizes are read from the arrays."""
    feats, verts = data["features"], data["vertices"]
    feature_type = options.pop("feature_type", None)
    if feature_type is None:
        feature_type = "deepspeech" if feats.shape[2] == 29 else "gdpnet-logmel40-v1"
    mc, tc = make_configs(variant, num_vertices=verts.shape[1], feature_dim=feats.shape[2],
                          num_identities=len(identity_names), feature_type=feature_type, **options)
    trainer = Trainer(mc, tc, list(identity_names))
    trainer.initialize(data)
    completed = trainer.run(data, validation, progress, cancel)
    return trainer.model(), trainer.history, completed
