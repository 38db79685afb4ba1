"""The ready model: the model the package ships, used when no model is given.

``gdpnet/models/ready.safetensors`` is a variant (f) model trained by
``bash scripts/ready_model.sh`` on the built-in demo head (``gdpnet.demo_head()``) and a
synthetic espeak-ng corpus, so it holds nothing derived from FLAME or VOCASET data.
``gdpnet/models/ready.json`` beside it records how it was built (the commands and
settings, the git revision, the model file's sha256, the tool versions, the training
time and the test figures); docs/ready-model.md describes both.

    import gdpnet
    model = gdpnet.Model.load(gdpnet.ready_model_path())

``gdpnet.bake.plan_bake(None, ...)``, ``gdpnet.bake.load_model(None)`` and
``python3 -m gdpnet predict`` without ``--model`` use it.
"""
from __future__ import annotations

import hashlib
import os

from . import jsonfile

__all__ = ["BUILD_COMMAND", "MODELS_DIR", "READY_MODEL_FILE", "READY_PROVENANCE_FILE", "ReadyModelMissing",
           "file_sha256", "ready_model_path", "ready_provenance", "ready_provenance_path"]

#: The folder of the shipped model inside the package.
MODELS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "models")
#: File names of the model and of its provenance record in MODELS_DIR.
READY_MODEL_FILE = "ready.safetensors"
READY_PROVENANCE_FILE = "ready.json"
#: The command (run from the repository root) that builds both.
BUILD_COMMAND = "bash scripts/ready_model.sh"


class ReadyModelMissing(FileNotFoundError):
    """The package holds no ready model (a checkout where it was not built)."""


def _shipped(name: str, what: str) -> str:
    path = os.path.join(MODELS_DIR, name)
    if not os.path.isfile(path):
        raise ReadyModelMissing(
            f"the ready model's {what} {path} is missing: this copy of gdpnet was packed or checked out "
            f"without it; build it from the repository root with '{BUILD_COMMAND}' (it trains one, "
            "which takes minutes), or give a model file")
    return path


def ready_model_path() -> str:
    """The path of the shipped model, ``gdpnet/models/ready.safetensors``.

    Raises ReadyModelMissing (a FileNotFoundError) naming the command that builds it when
    the file is not there."""
    return _shipped(READY_MODEL_FILE, "file")


def ready_provenance_path() -> str:
    """The path of the shipped model's provenance record, ``gdpnet/models/ready.json``
    (ReadyModelMissing when it is not there)."""
    return _shipped(READY_PROVENANCE_FILE, "provenance record")


def ready_provenance() -> dict:
    """The provenance record of the shipped model as a dict (see docs/ready-model.md);
    ValueError when it is not valid JSON."""
    path = ready_provenance_path()
    record = jsonfile.read_json(path, "valid JSON")
    if not isinstance(record, dict):
        raise ValueError(f"{path}: expected a JSON object, found {type(record).__name__}")
    return record


def file_sha256(path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
