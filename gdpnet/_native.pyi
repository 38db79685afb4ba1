"""Type stub of the compiled module gdpnet._native (native/python/: convert.h and one bind_*.cpp per area)."""
from typing import Callable, Optional, Sequence, Union, overload

import os

import numpy as np
import numpy.typing as npt

__version__: str
build_info: dict  # isa, target, compiler, glibc_headers, openmp
MODEL_FORMAT_VERSION: int

# Paths: str, bytes or os.PathLike; names that are not UTF-8 pass as their bytes.
PathArg = Union[str, bytes, "os.PathLike[str]", "os.PathLike[bytes]"]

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
    adam_eps_relative: bool
    pairs_per_batch: int
    epochs: int
    seed: int
    threads: int
    progress_every: int
    checkpoint_path: str
    checkpoint_every_steps: int
    augment_probability: float
    augment_copies: int
    def validate(self) -> None: ...
    def to_json(self) -> str: ...

def apply_variant(variant: str, model_config: ModelConfig, train_config: TrainConfig) -> None: ...

# None: the mean style (equal weights over the model's identities); an identity index or
# name; or weights over the identities (normalised to sum 1).
Style = Union[None, int, str, Sequence[float], npt.NDArray[np.float32]]
Progress = Optional[Callable[[int, int], None]]
Cancel = Optional[Callable[[], bool]]

class Model:
    @staticmethod
    def load(path: PathArg) -> "Model": ...
    def save(self, path: PathArg) -> None: ...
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
    def resume(checkpoint: PathArg, epochs: int = 0) -> "Trainer": ...
    def initialize(self, data: dict, pca_power_iterations: int = 2, cancel: Cancel = None) -> None: ...
    def run(self, data: dict, validation: Optional[dict] = None,
            progress: Optional[Callable[[dict], None]] = None, cancel: Cancel = None) -> bool: ...
    def step(self, data: dict, frames: npt.ArrayLike) -> dict: ...
    def evaluate(self, data: dict) -> dict: ...
    def model(self) -> Model: ...
    def save_checkpoint(self, path: PathArg) -> None: ...
    history: list[dict]
    epoch: int
    global_step: int
    model_config: ModelConfig
    train_config: TrainConfig
    def steps_per_epoch(self, frames: int) -> int: ...
    data_scale: float
    effective_adam_eps: float
    def parameters_flat(self) -> npt.NDArray[np.float32]: ...

def pca(data: npt.ArrayLike, components: int = 50, power_iterations: int = 2,
        force_randomized: bool = False, seed: int = 0) -> dict: ...
def max_threads() -> int: ...

# --- meshes ---------------------------------------------------------------------------
def read_mesh(path: PathArg) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]: ...
def write_mesh(path: PathArg, vertices: npt.ArrayLike, faces: npt.ArrayLike) -> None: ...
def write_obj_sequence(dir: PathArg, prefix: PathArg, frames: npt.ArrayLike, faces: npt.ArrayLike) -> list[str]: ...
# {'vertices': (N, 3) float32, 'faces': (M, 3) int32, 'mouth_loop', 'lip_vertices', 'neck_loop': list[int],
#  'regions': (N,) uint8, 'region_names': list[str]}; region_names[regions[i]] is what vertex i shows:
#  "skin", "lips", "brows", "eye_white", "iris" or "pupil".
def demo_head() -> dict: ...

# --- audio, features, speech --------------------------------------------------------------
NATIVE_FEATURE_TYPE: str
def decode_audio(path: PathArg, sample_rate: int = 16000) -> tuple[npt.NDArray[np.float32], int]: ...
def resample(samples: npt.ArrayLike, in_rate: float, out_rate: float) -> npt.NDArray[np.float32]: ...
def audio_features(path: PathArg, fps: float = 60.0) -> npt.NDArray[np.float32]: ...
def samples_features(samples: npt.ArrayLike, sample_rate: int, fps: float = 60.0) -> npt.NDArray[np.float32]: ...
def add_white_noise(samples: npt.ArrayLike, snr_db: float, seed: int = 0) -> npt.NDArray[np.float32]: ...
def mix_noise(samples: npt.ArrayLike, noise: npt.ArrayLike, snr_db: float) -> npt.NDArray[np.float32]: ...
def coloured_noise(n: int, exponent: float, seed: int = 0) -> npt.NDArray[np.float32]: ...
def add_impulses(samples: npt.ArrayLike, sample_rate: int, per_second: float, amplitude: float,
                 seed: int = 0) -> npt.NDArray[np.float32]: ...
def synthesize(text: str, language: str = "en", variant: str = "", rate_wpm: int = 160, pitch: int = 50,
               pitch_range: int = 50) -> dict: ...

# --- synthetic corpus pieces ---------------------------------------------------------------
def articulation_track(phonemes: list, duration_s: float, fps: float, gains: Optional[Sequence[float]] = None,
                       timing_offset_s: float = 0.0, stops_at_release: bool = True) -> npt.NDArray[np.float32]: ...

class MouthRig:
    def __init__(self, vertices: npt.ArrayLike, mouth_loop: Sequence[int]) -> None: ...
    def animate(self, track: npt.ArrayLike, num_vertices: int) -> npt.NDArray[np.float32]: ...
    def lip_gap(self, vertices: npt.ArrayLike) -> float: ...
    lip_region: list[int]

def boundary_loops(faces: npt.ArrayLike) -> list[list[int]]: ...
def find_mouth_loop(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> list[int]: ...

# MGCN geometry autoencoder (native/python/bind_mgcn.cpp, docs/mgcn.md)
class MeshHierarchy:
    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                 factors: Sequence[float] = (4, 4, 4, 4)) -> None: ...
    sizes: list[int]
    num_levels: int
    def vertices(self, level: int) -> npt.NDArray[np.float32]: ...
    def faces(self, level: int) -> npt.NDArray[np.int32]: ...
    def kept(self, level: int) -> list[int]: ...
    def down(self, x: npt.ArrayLike, level: int) -> npt.NDArray[np.float32]: ...
    def up(self, x: npt.ArrayLike, level: int) -> npt.NDArray[np.float32]: ...
    def laplacian(self, x: npt.ArrayLike, level: int) -> npt.NDArray[np.float32]: ...

class MGCNConfig:
    def __init__(self) -> None: ...
    orders: list[int]
    filters: list[int]
    latent: int
    decoder_order: int
    softmax_fusion: bool
    tanh_latent: bool
    def validate(self) -> None: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> MGCNConfig: ...

class MGCN:
    @overload
    def __init__(self, config: MGCNConfig, hierarchy: MeshHierarchy, seed: int = 0) -> None: ...
    @overload
    def __init__(self, config: MGCNConfig, template: npt.ArrayLike, faces: npt.ArrayLike,
                 factors: Sequence[float] = (4, 4, 4, 4), seed: int = 0) -> None: ...
    @staticmethod
    def load(path: PathArg) -> MGCN: ...
    def save(self, path: PathArg) -> None: ...
    def train(self, frames: npt.ArrayLike, epochs: int = 8, batch: int = 32, lr: float = 3e-3,
              seed: int = 0, progress: Optional[Callable[[dict], None]] = None,
              cancel: Optional[Callable[[], bool]] = None, max_frames: int = 8192,
              lr_decay: float = 0.8, threads: int = 0, templates: Optional[npt.ArrayLike] = None,
              template_index: Optional[npt.ArrayLike] = None) -> list[float]: ...
    def encode(self, frames: npt.ArrayLike, templates: Optional[npt.ArrayLike] = None,
               template_index: Optional[npt.ArrayLike] = None, threads: int = 0, chunk: int = 8,
               progress: Optional[Callable[[int, int], None]] = None,
               cancel: Optional[Callable[[], bool]] = None) -> npt.NDArray[np.float32]: ...
    def decode(self, latents: npt.ArrayLike, threads: int = 0) -> npt.NDArray[np.float32]: ...
    config: MGCNConfig
    hierarchy: MeshHierarchy
    num_vertices: int
    latent: int
    parameter_count: int
    fusion_weights: list[float]
    norm_scale: float
    normalised: bool
    steps: int

# Retargeting onto a character's shape keys (native/python/bind_retarget.cpp): mouth
# landmarks and scale-free mouth measures, and the bounded least-squares weight solver.
MEASURE_NAMES: list[str]  # lip_gap, mouth_width, protrusion, jaw_drop, upper_lip_raise, lower_lip_drop,
                          # corner_height, corner_asymmetry, mouth_shift

class MouthLandmarks:
    centre: npt.NDArray[np.float64]         # (3,)
    width: float
    upper: npt.NDArray[np.int32]
    lower: npt.NDArray[np.int32]
    left_corner: npt.NDArray[np.int32]
    right_corner: npt.NDArray[np.int32]
    chin: npt.NDArray[np.int32]
    upper_weights: npt.NDArray[np.float64]
    lower_weights: npt.NDArray[np.float64]
    left_weights: npt.NDArray[np.float64]
    right_weights: npt.NDArray[np.float64]
    chin_weights: npt.NDArray[np.float64]

def mouth_landmarks(rest: npt.ArrayLike, lips: Sequence[int]) -> MouthLandmarks: ...
def measure_displacements(landmarks: MouthLandmarks, displacement: npt.ArrayLike) -> npt.NDArray[np.float32]: ...
def solve_weights(effects: npt.ArrayLike, targets: npt.ArrayLike, smoothness: float = 0.01, ridge: float = 1e-4,
                  measure_weights: Optional[Sequence[float]] = None, max_sweeps: int = 200,
                  tolerance: float = 1e-4, progress: Progress = None, cancel: Cancel = None,
                  frame_weights: Optional[Sequence[float]] = None) -> dict: ...
