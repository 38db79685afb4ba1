"""GDPnet for Blender: speech-driven 3D facial animation.

The maths runs in the C++ core (``gdpnet._native``); this package re-exports it and
adds the command line (``python3 -m gdpnet``) and small Python helpers.

    import gdpnet
    model = gdpnet.Model.load("model.safetensors")
    verts = model.predict(features, template, style="FaceTalk_170728_03272_TA")
"""
from ._cpu import check_before_import as _check_cpu

_check_cpu()  # before loading the module: a CPU without its instructions would get SIGILL

try:
    from ._native import (  # noqa: F401
        MODEL_FORMAT_VERSION,
        MGCN,
        MGCNConfig,
        MeshHierarchy,
        MouthRig,
        articulation_track,
        NATIVE_FEATURE_TYPE,
        add_impulses,
        add_white_noise,
        audio_features,
        boundary_loops,
        find_mouth_loop,
        coloured_noise,
        decode_audio,
        demo_head,
        mix_noise,
        resample,
        samples_features,
        synthesize,
        Cancelled,
        Constraint,
        FormatError,
        Model,
        ModelConfig,
        TrainConfig,
        Trainer,
        __version__,
        apply_variant,
        max_threads,
        parse_constraint,
        pca,
        read_mesh,
        write_mesh,
        write_obj_sequence,
    )
except ImportError as exc:  # pragma: no cover - only without a build
    raise ImportError(
        "gdpnet's native module is not built. From the repository root run "
        "'bash scripts/build.sh' (or 'bash .ci/run'); see README.md. (" + str(exc) + ")"
    ) from exc

from .training import TrainSpec, make_configs, run_training, train  # noqa: E402,F401
from .ready import ready_model_path  # noqa: E402,F401

__all__ = [
    "MODEL_FORMAT_VERSION", "MGCN", "MGCNConfig", "MeshHierarchy", "MouthRig", "articulation_track", "NATIVE_FEATURE_TYPE", "add_impulses", "add_white_noise",
    "audio_features", "boundary_loops", "find_mouth_loop", "coloured_noise", "decode_audio", "demo_head", "mix_noise", "resample", "samples_features",
    "synthesize", "Cancelled", "Constraint", "FormatError", "Model", "ModelConfig",
    "TrainConfig", "TrainSpec", "Trainer", "__version__", "apply_variant", "make_configs", "max_threads",
    "parse_constraint", "pca", "read_mesh", "ready_model_path", "run_training", "train", "write_mesh", "write_obj_sequence",
]
