"""Speech front ends: what turns speech into a model's input windows, in one registry.

A model file names its front end in ``ModelConfig.feature_type``. Every place that
computes, reads or checks feature windows (the bake, the predict and train commands,
corpus loading, noise augmentation) asks this registry instead of comparing names or
feature counts itself:

    FRONT_ENDS               the registered front ends, name -> FrontEnd, in registration order
    get(name_or_alias)       the front end of a feature type or a command-line alias (ValueError otherwise)
    find(name_or_alias)      the same, or None
    for_type(feature_type)   the front end a model's feature type belongs to, or None
    for_model(model)         for_type(model.feature_type)
    for_dim(dim)             the front end whose windows have ``dim`` features per row, or None:
                             the one place where a feature count identifies a front end
    aliases()                the command-line names, for argparse choices
    register(front_end)      adds a front end; a new one is one call of this

Two are registered: ``NATIVE`` (alias "native"), the log-mel windows the C++ core
computes from audio at any frame rate (docs/spec.md §5), and ``DEEPSPEECH`` (alias
"deepspeech"), VOCA's DeepSpeech windows, which cannot be computed here: they are read
from VOCA's ``processed_audio_deepspeech.pkl`` or from ``.npy`` files (gdpnet.deepspeech).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional

import numpy as np

from . import _native as nat
from . import deepspeech, vocaset

__all__ = ["FrontEnd", "FRONT_ENDS", "NATIVE", "DEEPSPEECH", "DEFAULT", "register", "unregister", "get",
           "find", "for_type", "for_model", "for_dim", "aliases"]

#: (samples, sample_rate, fps) -> (F, window, dim) float32 windows, one per output frame.
SamplesFn = Callable[[np.ndarray, int, float], np.ndarray]
#: (audio file, fps) -> (F, window, dim) float32 windows.
FileFn = Callable[[str, float], np.ndarray]
#: (samples, sample_rate) -> windows at a fixed frame rate: what VocaSet.build_split takes.
FeaturesFn = Callable[[np.ndarray, int], np.ndarray]


@dataclass(frozen=True)
class FrontEnd:
    """One kind of model input.

    name          the feature type written in a model file (ModelConfig.feature_type)
    alias         the name on the command line (``train --features``)
    dim           features per window row (ModelConfig.feature_dim)
    window        rows per window (ModelConfig.window)
    fps           the frame rate its windows come at; None: any rate, computed at the rate asked
    from_samples  computes windows from audio samples, or None where this front end cannot
    from_file     computes windows from an audio file (WAV, FLAC, OGG), or None
    corpus_file   the file of a VOCASET-format folder holding its windows precomputed
                  (subject -> sentence -> windows), for a front end that cannot compute them
    family        True: every feature type that starts with ``name`` is this front end's
                  (versions of it); False: the name only
    description   what its windows are, for messages ("DeepSpeech windows")
    """
    name: str
    alias: str
    dim: int
    window: int = deepspeech.WINDOW
    fps: Optional[float] = None
    from_samples: Optional[SamplesFn] = None
    from_file: Optional[FileFn] = None
    corpus_file: Optional[str] = None
    family: bool = False
    description: str = ""

    @property
    def computes_from_audio(self) -> bool:
        """Windows can be computed here from audio (files and samples)."""
        return self.from_samples is not None

    @property
    def noise_augmentation(self) -> bool:
        """Noise augmentation applies: degraded audio can be turned into windows again."""
        return self.from_samples is not None

    def matches(self, feature_type: str) -> bool:
        """``feature_type`` (a model's) is this front end's."""
        return feature_type == self.name or (self.family and str(feature_type).startswith(self.name))

    def _no_audio(self) -> ValueError:
        return ValueError(f"the '{self.name}' front end cannot compute features from audio here")

    def from_audio(self, source, rate: Optional[int] = None, fps: float = 60.0) -> np.ndarray:
        """(F, window, dim) windows at ``fps`` of an audio file (a path) or of samples at
        ``rate`` Hz. ValueError when this front end cannot compute from audio."""
        if not self.computes_from_audio:
            raise self._no_audio()
        if isinstance(source, (str, os.PathLike)):
            if self.from_file is not None:
                return self.from_file(os.fspath(source), float(fps))
            samples, rate = nat.decode_audio(os.fspath(source))
            return self.from_samples(samples, int(rate), float(fps))
        if rate is None:
            raise ValueError("audio samples need their sample rate")
        return self.from_samples(source, int(rate), float(fps))

    def features_fn(self, fps: float) -> Optional[FeaturesFn]:
        """``(samples, rate) -> windows at fps``, as VocaSet takes it; None when this front
        end cannot compute from audio (its windows come from ``corpus_file``)."""
        if not self.computes_from_audio:
            return None
        compute, rate_out = self.from_samples, float(fps)
        return lambda samples, rate: compute(samples, int(rate), rate_out)

    def describe(self, dim: Optional[int] = None) -> str:
        """'name' (D features), for messages."""
        return f"'{self.name}' ({self.dim if dim is None else dim} features)"


def _native_samples(samples, rate: int, fps: float) -> np.ndarray:
    return nat.samples_features(np.asarray(samples, np.float32), int(rate), fps=fps)


def _native_file(path: str, fps: float) -> np.ndarray:
    return nat.audio_features(path, fps=fps)


#: The C++ core's log-mel windows (40 mel bands, 16 rows), computed from audio at any rate.
NATIVE = FrontEnd(name=nat.NATIVE_FEATURE_TYPE, alias="native", dim=40, from_samples=_native_samples,
                  from_file=_native_file, description="native log-mel windows")

#: VOCA's DeepSpeech windows (29 characters, 16 rows, 60 fps), precomputed elsewhere.
DEEPSPEECH = FrontEnd(name="deepspeech", alias="deepspeech", dim=deepspeech.NUM_CHARS, fps=deepspeech.OUTPUT_FPS,
                      corpus_file=vocaset.DEEPSPEECH_FILE, family=True, description="DeepSpeech windows")

FRONT_ENDS: Dict[str, FrontEnd] = {}

#: The front end the commands use when none is named.
DEFAULT = NATIVE


def register(front_end: FrontEnd) -> FrontEnd:
    """Adds ``front_end``; its name, alias and feature count must be new to the registry
    (a feature count names one front end, see for_dim)."""
    for other in FRONT_ENDS.values():
        if front_end.name in (other.name, other.alias) or front_end.alias in (other.name, other.alias):
            raise ValueError(f"front end '{front_end.name}' ({front_end.alias}): the name or alias is "
                             f"taken by '{other.name}' ({other.alias})")
        if front_end.dim == other.dim:
            raise ValueError(f"front end '{front_end.name}': {front_end.dim} features per row are "
                             f"'{other.name}''s already")
    FRONT_ENDS[front_end.name] = front_end
    return front_end


def unregister(name: str) -> None:
    """Removes a registered front end (by name or alias)."""
    FRONT_ENDS.pop(get(name).name)


def find(name_or_alias: str) -> Optional[FrontEnd]:
    """The front end with that name or alias, or None."""
    for fe in FRONT_ENDS.values():
        if name_or_alias in (fe.name, fe.alias):
            return fe
    return None


def get(name_or_alias) -> FrontEnd:
    """The front end with that name or alias (a FrontEnd is returned as it is);
    ValueError listing the known ones otherwise."""
    if isinstance(name_or_alias, FrontEnd):
        return name_or_alias
    fe = find(name_or_alias)
    if fe is None:
        known = ", ".join(f"{f.alias} ({f.name})" if f.alias != f.name else f.name for f in FRONT_ENDS.values())
        raise ValueError(f"unknown features '{name_or_alias}' (expected one of: {known})")
    return fe


def for_type(feature_type: str) -> Optional[FrontEnd]:
    """The front end a model's feature type belongs to (its name, or a version of a
    family's name), or None for a type no registered front end knows."""
    exact = [fe for fe in FRONT_ENDS.values() if fe.name == feature_type]
    if exact:
        return exact[0]
    return next((fe for fe in FRONT_ENDS.values() if fe.matches(feature_type)), None)


def for_model(model) -> Optional[FrontEnd]:
    """The front end of a Model (by its feature type), or None."""
    return for_type(model.feature_type)


def for_dim(dim: int) -> Optional[FrontEnd]:
    """The front end whose windows have ``dim`` features per row, or None."""
    return next((fe for fe in FRONT_ENDS.values() if fe.dim == dim), None)


def aliases() -> List[str]:
    """The command-line names of the registered front ends, in registration order."""
    return [fe.alias for fe in FRONT_ENDS.values()]


register(NATIVE)
register(DEEPSPEECH)
