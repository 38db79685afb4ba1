"""Type stub of the compiled module gdpnet._native (see native/python/module.cpp)."""
from typing import Callable, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str
MODEL_FORMAT_VERSION: int

class FormatError(ValueError): ...
class Cancelled(RuntimeError): ...

class Constraint:
    NONE: "Constraint"
    HUBER: "Constraint"
    HSIC: "Constraint"
    NORMALIZED_HSIC: "Constraint"

def parse_constraint(name: str) -> Constraint: ...

class ModelConfig:
    num_vertices: int
    window: int
    feature_dim: int
    num_identities: int
    filters: list[int]
    latent: int
    decoder_hidden: int
    num_coeffs: int
    dense: bool
    attention: bool
    feature_type: str
    fps: float
    def validate(self) -> None: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> "ModelConfig": ...

class TrainConfig:
    constraint: Constraint
    lambda1: float
    lambda2: float
    huber_xi: float
    learning_rate: float
    beta1: float
    beta2: float
    adam_eps: float
    pairs_per_batch: int
    epochs: int
    seed: int
    threads: int
    progress_every: int
    checkpoint_path: str
    checkpoint_every_steps: int
    def validate(self) -> None: ...
    def to_json(self) -> str: ...

def apply_variant(variant: str, model_config: ModelConfig, train_config: TrainConfig) -> None: ...

Style = Union[None, int, str, Sequence[float], npt.NDArray[np.float32]]
Progress = Optional[Callable[[int, int], None]]
Cancel = Optional[Callable[[], bool]]

class Model:
    @staticmethod
    def load(path: str) -> "Model": ...
    def save(self, path: str) -> None: ...
    config: ModelConfig
    identity_names: list[str]
    feature_type: str
    fps: float
    num_vertices: int
    metadata: dict[str, str]
    feature_mean: npt.NDArray[np.float32]
    feature_std: npt.NDArray[np.float32]
    basis: npt.NDArray[np.float32]  # (3N, K)
    bias: npt.NDArray[np.float32]   # (3N,)
    def parameters(self) -> dict[str, npt.NDArray[np.float32]]: ...
    def style(self, style: Style) -> npt.NDArray[np.float32]: ...
    def predict_coefficients(self, features: npt.ArrayLike, style: Style = None, threads: int = 0,
                             chunk_frames: int = 512, progress: Progress = None,
                             cancel: Cancel = None) -> npt.NDArray[np.float32]: ...
    def predict(self, features: npt.ArrayLike, template: npt.ArrayLike, style: Style = None,
                threads: int = 0, chunk_frames: int = 512, progress: Progress = None,
                cancel: Cancel = None) -> npt.NDArray[np.float32]: ...

class Trainer:
    def __init__(self, model_config: ModelConfig, train_config: TrainConfig,
                 identity_names: Sequence[str]) -> None: ...
    @staticmethod
    def resume(checkpoint: str, epochs: int = 0) -> "Trainer": ...
    def initialize(self, data: dict, pca_power_iterations: int = 2, cancel: Cancel = None) -> None: ...
    def run(self, data: dict, validation: Optional[dict] = None,
            progress: Optional[Callable[[dict], None]] = None, cancel: Cancel = None) -> bool: ...
    def step(self, data: dict, frames: npt.ArrayLike) -> dict: ...
    def evaluate(self, data: dict) -> dict: ...
    def model(self) -> Model: ...
    def save_checkpoint(self, path: str) -> None: ...
    history: list[dict]
    epoch: int
    global_step: int
    model_config: ModelConfig
    train_config: TrainConfig
    def steps_per_epoch(self, frames: int) -> int: ...
    def parameters_flat(self) -> npt.NDArray[np.float32]: ...

def pca(data: npt.ArrayLike, components: int = 50, power_iterations: int = 2,
        force_randomized: bool = False, seed: int = 0) -> dict: ...
def max_threads() -> int: ...
