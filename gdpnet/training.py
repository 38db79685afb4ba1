"""Training: one typed description of a run, one builder of the configs, one runner.

    train_spec = TrainSpec(variant="f", epochs=50, seed=0, augment_probability=0.5)
    result = run_training(train_spec, train, identity_names, validation=val, fps=60.0)
    result.model.save("model.safetensors")

``python3 -m gdpnet train``, ``python3 -m gdpnet ablation`` and :func:`train` (the one-call
API on NumPy arrays) all describe a run with a :class:`TrainSpec`, turn it into the
native ModelConfig and TrainConfig with :func:`build_configs` and train with
:func:`run_training`. The data (feature windows, noise-augmented windows, geometry
latents) is the caller's: ``run_training`` calls ``prepare(train_config)`` once the
configs are final, so that a caller can add what they ask for.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Dict, Mapping, Optional, Sequence

from . import frontends
from ._native import (Constraint, Model, ModelConfig, TrainConfig, Trainer, apply_variant,
                      parse_constraint)

__all__ = ["TrainSpec", "TrainResult", "HSIC_CONSTRAINTS", "build_configs", "make_configs", "open_trainer",
           "run_training", "train", "variant_constraint"]

#: The constraints of the HSIC family (variants b, d, e, f use the normalised one).
HSIC_CONSTRAINTS = (Constraint.HSIC, Constraint.NORMALIZED_HSIC)

Progress = Optional[Callable[[dict], None]]
Cancel = Optional[Callable[[], bool]]


@dataclass(frozen=True)
class TrainSpec:
    """What to train; None (or 0 for the learning rate) keeps the variant's value.

    variant              one of the paper's variants a-f (docs/spec.md §4)
    epochs, seed, threads
    learning_rate        None or 0: the variant's (the paper's 1e-4)
    lambda1              weight of the geometry constraint; None: the variant's (0.1)
    constraint           replaces the variant's constraint ('none', 'huber', 'hsic', 'nhsic')
    feature_type         a front end's name or alias (gdpnet.frontends); None: the default
                         front end. A name no front end has is written to the model as it is.
    augment_probability  probability that a training pair sees a noisy copy of its audio;
                         it applies when > 0 and the front end computes from audio, and the
                         data then holds ``augment_copies`` degraded renderings. None: the
                         TrainConfig's own values are kept (the data is the caller's)
    augment_copies       degraded renderings per training sentence
    absolute_eps         Adam's eps absolute (1e-8) instead of relative to the data's scale
    checkpoint           write a resumable checkpoint here during training
    resume               resume from this checkpoint: its configs replace everything above
                         except ``epochs``
    train_options        further TrainConfig fields by name, set last
    """
    variant: str = "f"
    epochs: Optional[int] = None
    seed: Optional[int] = None
    threads: Optional[int] = None
    learning_rate: Optional[float] = None
    lambda1: Optional[float] = None
    constraint: Optional[str] = None
    feature_type: Optional[str] = None
    augment_probability: Optional[float] = None
    augment_copies: int = 1
    absolute_eps: bool = False
    checkpoint: Optional[str] = None
    resume: Optional[str] = None
    train_options: Mapping[str, object] = field(default_factory=dict)

    def front_end(self) -> Optional[frontends.FrontEnd]:
        """The registered front end of ``feature_type`` (None for a name none has)."""
        if self.feature_type is None:
            return frontends.DEFAULT
        return frontends.find(self.feature_type)

    def model_feature_type(self) -> str:
        """The feature type the model file records."""
        fe = self.front_end()
        return fe.name if fe is not None else str(self.feature_type)

    @property
    def augments(self) -> bool:
        """Noise augmentation applies: a positive probability and a front end that
        computes its windows from audio."""
        fe = self.front_end()
        return (self.augment_probability is not None and self.augment_probability > 0
                and fe is not None and fe.noise_augmentation)


@dataclass
class TrainResult:
    """What run_training returns."""
    model: Model
    history: list
    completed: bool               # False when cancelled
    epochs: int                   # epochs done in all (a resumed run counts the checkpoint's)
    train_config: TrainConfig
    effective_adam_eps: float
    initialize_s: float           # feature statistics, PCA, weight init (0 when resuming)
    run_s: float                  # the training loop


def make_configs(variant: str = "f", *, num_vertices: int = 5023, feature_dim: int = frontends.DEEPSPEECH.dim,
                 num_identities: int = 8, feature_type: str = frontends.DEEPSPEECH.name, fps: float = 60.0,
                 **train_options) -> tuple[ModelConfig, TrainConfig]:
    """Model and train configs for one of the paper's ablation variants (a-f); the
    defaults are the paper's sizes (VOCASET, DeepSpeech windows).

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


def variant_constraint(variant: str) -> Constraint:
    """The geometry constraint a variant trains with."""
    mc, tc = ModelConfig(), TrainConfig()
    apply_variant(variant, mc, tc)
    return tc.constraint


def build_configs(train_spec: TrainSpec, *, num_vertices: int, feature_dim: int, num_identities: int,
                  fps: float = 60.0) -> tuple[ModelConfig, TrainConfig]:
    """The ModelConfig and TrainConfig of ``train_spec`` for data of these sizes."""
    fe = train_spec.front_end()
    if fe is not None and feature_dim != fe.dim:
        raise ValueError(f"the training features have {feature_dim} features per row, but the "
                         f"'{fe.name}' front end gives {fe.dim}")
    options: Dict[str, object] = {}
    for key in ("epochs", "seed", "threads", "lambda1"):
        if getattr(train_spec, key) is not None:
            options[key] = getattr(train_spec, key)
    if train_spec.learning_rate:
        options["learning_rate"] = train_spec.learning_rate
    if train_spec.constraint:
        options["constraint"] = parse_constraint(train_spec.constraint)
    if train_spec.checkpoint:
        options["checkpoint_path"] = train_spec.checkpoint
    options["adam_eps_relative"] = not train_spec.absolute_eps
    if train_spec.augment_probability is not None:
        # Without augmented windows in the data the trainer must not ask for them.
        options["augment_probability"] = float(train_spec.augment_probability) if train_spec.augments else 0.0
        options["augment_copies"] = int(train_spec.augment_copies) if train_spec.augments else 1
    options.update(train_spec.train_options)
    return make_configs(train_spec.variant, num_vertices=num_vertices, feature_dim=feature_dim,
                        num_identities=num_identities, feature_type=train_spec.model_feature_type(), fps=fps,
                        **options)


def open_trainer(train_spec: TrainSpec, data: dict, identity_names: Sequence[str], *, fps: float = 60.0) -> Trainer:
    """A new Trainer for ``train_spec`` sized by ``data`` (or the checkpoint's, when resuming)."""
    if train_spec.resume:
        return Trainer.resume(train_spec.resume, int(train_spec.epochs or 0))
    mc, tc = build_configs(train_spec, num_vertices=int(data["vertices"].shape[1]),
                           feature_dim=int(data["features"].shape[2]), num_identities=len(identity_names),
                           fps=fps)
    return Trainer(mc, tc, list(identity_names))


def run_training(train_spec: TrainSpec, data: dict, identity_names: Sequence[str], *,
                 validation: Optional[dict] = None, fps: float = 60.0,
                 prepare: Optional[Callable[[TrainConfig], None]] = None,
                 progress: Progress = None, cancel: Cancel = None) -> TrainResult:
    """Trains ``train_spec`` on ``data`` (a dict of arrays, see Trainer.run), validating on
    ``validation`` each epoch.

    prepare   prepare(train_config): called once the configs are final and before the
              trainer reads ``data``, e.g. to add the noise-augmented windows or the
              geometry latents ('rhat') the configs ask for
    progress  progress(dict) from Trainer.run; cancel() -> True stops after the step
    """
    trainer = open_trainer(train_spec, data, identity_names, fps=fps)
    if prepare is not None:
        prepare(trainer.train_config)
    t0 = time.perf_counter()
    if not train_spec.resume:
        trainer.initialize(data, cancel=cancel)
    t1 = time.perf_counter()
    completed = trainer.run(data, validation, progress, cancel)
    t2 = time.perf_counter()
    return TrainResult(model=trainer.model(), history=trainer.history, completed=bool(completed),
                       epochs=int(trainer.epoch), train_config=trainer.train_config,
                       effective_adam_eps=float(trainer.effective_adam_eps), initialize_s=t1 - t0,
                       run_s=t2 - t1)


def train(data: dict, identity_names: Sequence[str], variant: str = "f", *,
          validation: Optional[dict] = None,
          progress: Progress = None, cancel: Cancel = None, **options):
    """Trains a model on ``data`` (a dict of arrays, see Trainer.run) and returns
    ``(model, history, completed)``. Sizes are read from the arrays; the front end from
    ``feature_type=`` or else from the features per row (gdpnet.frontends.for_dim).
    ``fps=`` sets the model's frame rate (default 60); the other options set TrainConfig
    fields by name."""
    feature_type = options.pop("feature_type", None)
    fps = float(options.pop("fps", 60.0))
    if feature_type is None:
        dim = int(data["features"].shape[2])
        fe = frontends.for_dim(dim)
        if fe is None:
            raise ValueError(f"no front end has {dim} features per row; pass feature_type=")
        feature_type = fe.name
    result = run_training(TrainSpec(variant=variant, feature_type=feature_type, train_options=options), data,
                          identity_names, validation=validation, fps=fps, progress=progress, cancel=cancel)
    return result.model, result.history, result.completed
