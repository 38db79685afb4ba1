"""Planning a Blender bake without Blender (docs/spec.md §6).

This module holds everything of a bake that does not need ``bpy``: reading and
validating the inputs, predicting the coefficients, resampling them to the scene's
frame rate and laying out the data the add-on writes (``addon/gdpnet_blender`` is the
thin ``bpy`` layer on top). It is tested with plain pytest (tests/test_bake.py).

Time. Model frame ``i`` is at ``i / model_fps`` seconds after the start of the audio;
scene frame ``start_frame + j`` is at ``j / scene_fps`` (``scene_fps`` = the scene's
``fps / fps_base``). A clip of ``F`` model frames lasts ``F / model_fps`` seconds and
becomes ``J = round(F / model_fps * scene_fps)`` scene frames (at least 1). Coefficients
are resampled by linear interpolation in time, holding the first and last values at
the edges. Because the network's last layer is linear (vertices = template + bias +
basis @ c), interpolating the coefficients gives exactly the linear interpolation of
the predicted vertices: at the model's own rate the bake reproduces the prediction.

Basis mode. One shape key per column k of the basis holds ``template + basis[:, k] * s_k``,
one "offset" key holds ``template + bias`` (always at value 1) and the F-curve of column
k holds ``c_tk / s_k``. The scale ``s_k`` is the largest ``|c_tk|`` of the clip, so every
key value lies in [-1, 1] (Blender clamps shape key values to their slider range, at most
[-10, 10]); the sliders are set to [-1, 1].

Per-frame mode. One shape key per scene frame holding that frame's vertices, keyed to 1 on
its frame and 0 on the frames either side (linear interpolation).
"""
from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence, Union

import numpy as np

from ._native import Cancelled, FormatError, Model
from . import deepspeech, frontends, ready

__all__ = [
    "AUDIO_EXTENSIONS", "FEATURE_EXTENSIONS", "MODES", "KEY_PREFIX", "BakeError", "BakePlan",
    "FeatureInput", "default_model_path", "load_model", "load_features", "check_template", "resolve_style",
    "scene_frame_count", "resample", "plan_bake", "keyframe_co", "parse_fps", "BLENDER_FRAME_LIMIT",
    "MEAN_STYLE", "mean_style", "display_name", "check_path_text", "output_name", "OUTPUT_NAME_BYTES",
]

AUDIO_EXTENSIONS = (".wav", ".flac", ".ogg", ".oga")
FEATURE_EXTENSIONS = (".npy", ".pkl")
MODES = ("per-frame", "basis")
KEY_PREFIX = "gdpnet:"
BLENDER_FRAME_LIMIT = 1048574  # MAXFRAME of Blender 3.x/4.x
PER_FRAME_LIMIT_BYTES = 2 << 30  # per-frame mode: refuse more shape key data than this

Progress = Optional[Callable[[int, int], None]]
Cancel = Optional[Callable[[], bool]]


class BakeError(ValueError):
    """An input the bake refuses; the message is meant for the user as it is."""


# --- inputs -----------------------------------------------------------------------------

def _name(path: str) -> str:
    return os.path.basename(os.fspath(path))


def display_name(path) -> str:
    """A file name for messages: the path's last part with control characters (newlines,
    NUL, ...) and bytes that are not UTF-8 written as escapes (\\n, \\x00, \\xff)."""
    name = os.path.basename(os.fsdecode(path)) or os.fsdecode(path)
    out = []
    for ch in name:
        o = ord(ch)
        if 0xDC80 <= o <= 0xDCFF:  # a byte that is not UTF-8 (os.fsdecode's surrogateescape)
            out.append(f"\\x{o - 0xDC00:02x}")
        elif ch in "\n\r\t":
            out.append(repr(ch)[1:-1])
        elif o < 0x20 or o == 0x7F or 0xD800 <= o <= 0xDFFF:
            out.append(f"\\x{o:02x}" if o < 0x100 else f"\\u{o:04x}")
        else:
            out.append(ch)
    return "".join(out)


def check_path_text(path, what: str) -> str:
    """The path as str; BakeError for a name no file can have (a NUL byte) or one that is
    not UTF-8 (Blender and the native readers take UTF-8 paths: rename such a file)."""
    text = os.fsdecode(path)
    if "\0" in text:
        raise BakeError(f"{what} '{display_name(text)}': the path holds a NUL byte")
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise BakeError(f"{what} '{display_name(text)}': the file name is not valid UTF-8 "
                        f"(rename the file)") from None
    return text


#: Longest output name (UTF-8 bytes, before its extension): room for ".blend" and a
#: counter within the 255 bytes a file name may have.
OUTPUT_NAME_BYTES = 200
_UNSAFE_NAME_CHARS = set('/\\<>:"|?*')


def _safe_stem(stem: str) -> str:
    out = []
    for ch in stem:
        o = ord(ch)
        unsafe = ch in _UNSAFE_NAME_CHARS or o < 0x20 or o == 0x7F or 0xD800 <= o <= 0xDFFF
        out.append("_" if unsafe else ch)
    s = "".join(out).strip(" ")
    s = "_" + s[1:] if s.startswith(".") else s  # no hidden files, no "." or ".."
    if len(s.encode("utf-8")) > OUTPUT_NAME_BYTES:
        digest = hashlib.sha1(stem.encode("utf-8", "surrogateescape")).hexdigest()[:8]
        b = s.encode("utf-8")[:OUTPUT_NAME_BYTES - 9].decode("utf-8", "ignore")
        s = f"{b}~{digest}"
    return s or "clip"


def output_name(path, used: set) -> str:
    """The output name (no extension) of a batch clip read from ``path``: the file name
    without its extension, where every character that is a path separator, a control
    character (NUL, newline, ...), a byte that is not UTF-8 or one of <>:"|?* becomes "_",
    a leading "." becomes "_", and a name longer than OUTPUT_NAME_BYTES is cut and ends in
    "~" and 8 hex digits of its hash. The name is never "", "." or "..", holds no
    separator, so <out>/<name>.blend lies in the output folder. A name already in ``used``
    (compared case-insensitively: the output folder may be on a case-insensitive file
    system) gets "_<extension>", then "_2", "_3", ...; the name returned is added to ``used``."""
    base = os.path.basename(os.fsdecode(path))
    stem, ext = os.path.splitext(base)
    stem = _safe_stem(stem)
    candidates = [stem]
    if ext.lstrip("."):
        candidates.append(f"{stem}_{_safe_stem(ext.lstrip('.'))}")
    for name in candidates:
        if name.casefold() not in used:
            break
    else:
        k = 2
        while f"{candidates[-1]}_{k}".casefold() in used:
            k += 1
        name = f"{candidates[-1]}_{k}"
    used.add(name.casefold())
    return name


def _existing_file(path, what: str) -> str:
    if path is None or os.fspath(path) == "":
        raise BakeError(f"no {what} given")
    path = check_path_text(os.fspath(path), what)
    if not os.path.exists(path):
        raise BakeError(f"{what} {path} does not exist")
    if not os.path.isfile(path):
        raise BakeError(f"{what} {path} is not a file")
    return path


def default_model_path() -> str:
    """The shipped ready model (gdpnet.ready_model_path); BakeError naming the command that
    builds it when this copy of the package has none."""
    try:
        return ready.ready_model_path()
    except ready.ReadyModelMissing as exc:
        raise BakeError(f"no model file given, and {exc}") from None


def load_model(path) -> Model:
    """Loads a model file; None loads the shipped ready model (gdpnet.ready_model_path).
    A missing or damaged file raises BakeError naming it."""
    if path is None:
        path = default_model_path()
    path = _existing_file(path, "model file")
    try:
        return Model.load(path)
    except FormatError as exc:
        why = str(exc) or f"{path}: not a valid GDPnet model file"
        if path not in why:
            why = f"{path}: {why}"
        raise BakeError(f"cannot use the model file {why}") from exc


def _describe(feature_type: Optional[str], dim: int) -> str:
    return f"'{feature_type}' ({dim} features)" if feature_type else f"{dim} features of an unknown type"


@dataclass
class FeatureInput:
    """Windows (F, 16, D) float32 at the model's frame rate and where they came from."""
    windows: np.ndarray
    feature_type: Optional[str]   # None: a .npy whose type cannot be told from its shape
    source: str                   # the audio or feature file
    audio: Optional[str]          # the audio file (for a sound strip), if the input was audio


def _check_feature_type(model: Model, found: Optional[frontends.FrontEnd], dim: int, source: str) -> None:
    """Refuses windows of another front end than the model's, or of another width."""
    want, want_dim = model.feature_type, model.config.feature_dim
    want_fe = frontends.for_model(model)
    if (found is not None and want_fe is not None and found != want_fe) or dim != want_dim:
        raise BakeError(f"{_name(source)} holds {_describe(found.name if found else None, dim)} but the "
                        f"model expects {_describe(want, want_dim)}")


def load_features(model: Model, audio=None, features=None, subject: Optional[str] = None,
                  sentence: Optional[str] = None) -> FeatureInput:
    """Reads the speech input: an audio file (WAV/FLAC/OGG, native features computed at the
    model's frame rate) or a feature file (.npy windows (F, 16, D); VOCA's DeepSpeech
    ``.pkl``, where ``subject``/``sentence`` pick the clip and may be left out when the file
    holds exactly one). The feature type must be the model's; raises BakeError otherwise."""
    if (audio is None or audio == "") == (features is None or features == ""):
        raise BakeError("give either an audio file or a feature file (exactly one)")
    if audio:
        path = _existing_file(audio, "audio file")
        fe = frontends.for_model(model)
        if fe is None or not fe.computes_from_audio:
            raise BakeError(f"the model expects {_describe(model.feature_type, model.config.feature_dim)}, "
                            f"which cannot be computed from audio here; give a feature file (.npy, or "
                            f"VOCA's .pkl) instead of {_name(path)}")
        try:
            windows = fe.from_audio(path, fps=float(model.fps))
        except ValueError as exc:
            raise BakeError(str(exc)) from exc
        if windows.shape[0] == 0:
            raise BakeError(f"{_name(path)}: the audio is too short for one frame")
        return FeatureInput(windows, fe.name, path, path)

    path = _existing_file(features, "feature file")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".pkl":
        try:
            data = deepspeech.load_windows_pkl(path) if subject is None else None
            if subject is None:
                clips = [(s, q) for s, sd in data.items() for q in sd]
                if len(clips) != 1:
                    raise BakeError(f"{_name(path)} holds {len(clips)} clips; choose one with a subject "
                                    f"and a sentence (subjects: {', '.join(sorted(map(str, data))[:8])})")
                (subject, sentence), = clips
                arr = data[subject][sentence]
            elif sentence is None:
                sd = deepspeech.load_windows_pkl(path, subject)
                if len(sd) != 1:
                    raise BakeError(f"{_name(path)}: subject '{subject}' has {len(sd)} sentences; choose one "
                                    f"({', '.join(sorted(map(str, sd))[:8])})")
                arr, = sd.values()
            else:
                arr = deepspeech.load_windows_pkl(path, subject, sentence)
        except BakeError:
            raise
        except ValueError as exc:
            raise BakeError(str(exc)) from exc
        _check_feature_type(model, frontends.DEEPSPEECH, arr.shape[2], path)
        return FeatureInput(arr, frontends.DEEPSPEECH.name, path, None)
    if ext != ".npy":
        hint = " (an audio file? give it as audio)" if ext in AUDIO_EXTENSIONS else ""
        raise BakeError(f"{_name(path)}: feature files are .npy or .pkl{hint}")
    try:
        raw = np.load(path, allow_pickle=False, mmap_mode="r")
    except Exception as exc:  # numpy raises several types for damaged files
        raise BakeError(f"{_name(path)}: not a readable .npy array ({exc})") from exc
    dim = raw.shape[2] if raw.ndim == 3 else -1
    found = frontends.for_dim(dim)
    if raw.ndim != 3 or raw.shape[1] != model.config.window:
        raise BakeError(f"{_name(path)}: windows have shape {tuple(raw.shape)}, expected "
                        f"(F, {model.config.window}, {model.config.feature_dim})")
    _check_feature_type(model, found, dim, path)
    try:
        arr = deepspeech.check_windows(raw, _name(path), feature_dim=dim)
    except ValueError as exc:
        raise BakeError(str(exc)) from exc
    return FeatureInput(arr, found.name if found else model.feature_type, path, None)


def check_template(model: Model, template) -> np.ndarray:
    """(N, 3) float32 rest shape; refuses a vertex count other than the model's."""
    t = np.asarray(template, dtype=np.float32)
    if t.ndim != 2 or t.shape[1] != 3:
        raise BakeError(f"the template must be (N, 3) vertex positions, got shape {t.shape}")
    if t.shape[0] != model.num_vertices:
        raise BakeError(f"the mesh has {t.shape[0]} vertices but the model expects {model.num_vertices} "
                        f"(the mesh must have the model's topology: same vertex count and order)")
    if not np.isfinite(t).all():
        raise BakeError("the mesh has non-finite vertex positions")
    return np.ascontiguousarray(t)


Style = Union[None, int, str, dict, Sequence[float], np.ndarray]

#: Equal weights over a model's identities: the neutral style for a face none of them is.
MEAN_STYLE = "mean"


def mean_style(model: Model) -> np.ndarray:
    """(S,) equal weights over the model's identities."""
    names = list(model.identity_names)
    return np.full(len(names), 1.0 / len(names), np.float32)


def resolve_style(model: Model, style: Style) -> np.ndarray:
    """Style weights (S,) summing to 1 for: None or "mean" (equal weights: the neutral
    choice for a face none of the identities is; "mean" names an identity instead when one
    has that name), an index, a name, a mix written "name=w, name=w", a dict name ->
    weight, or S weights."""
    names = list(model.identity_names)
    if style is None or (isinstance(style, str) and style.strip() == MEAN_STYLE and MEAN_STYLE not in names):
        style = mean_style(model)
    if isinstance(style, str) and "=" in style:
        mix = {}
        for part in style.split(","):
            if not part.strip():
                continue
            name, sep, w = part.rpartition("=")
            try:
                mix[name.strip()] = float(w)
            except ValueError:
                raise BakeError(f"style mix '{style}': '{part.strip()}' is not name=weight") from None
        style = mix
    if isinstance(style, dict):
        w = np.zeros(len(names), np.float32)
        for name, value in style.items():
            if name not in names:
                raise BakeError(f"style '{name}' is not one of the model's identities ({', '.join(names)})")
            w[names.index(name)] = float(value)
        style = w
    if isinstance(style, str) and style.strip().lstrip("-").isdigit() and style not in names:
        style = int(style)
    try:
        return np.asarray(model.style(style), np.float32)
    except (ValueError, TypeError) as exc:
        raise BakeError(f"style {style!r}: {exc} (identities: {', '.join(names)})") from exc


def parse_fps(value) -> tuple[int, float]:
    """A frame rate ("25", "29.97", "30000/1001", 23.976) as Blender's (fps, fps_base)."""
    text = str(value).strip()
    try:
        if "/" in text:
            num, den = text.split("/", 1)
            rate = float(num) / float(den)
        else:
            rate = float(text)
    except (ValueError, ZeroDivisionError):
        raise BakeError(f"frame rate '{value}' is not a number or a fraction like 30000/1001") from None
    if not math.isfinite(rate) or not 1.0 <= rate <= 32767.0:
        raise BakeError(f"frame rate {value} is out of range (1 .. 32767)")
    fps = max(1, int(round(rate)))
    return fps, fps / rate


# --- time -------------------------------------------------------------------------------

def scene_frame_count(model_frames: int, model_fps: float, scene_fps: float) -> int:
    """Scene frames for ``model_frames`` at ``model_fps``: round(duration * scene_fps), >= 1."""
    if model_frames <= 0:
        return 0
    return max(1, int(math.floor(model_frames / float(model_fps) * float(scene_fps) + 0.5)))


def resample(values, model_fps: float, scene_fps: float, frames: Optional[int] = None) -> np.ndarray:
    """Linear resampling in time of (F, ...) values at ``model_fps`` to ``frames`` values at
    ``scene_fps`` (default: scene_frame_count), holding the edge values. float32 out."""
    v = np.asarray(values)
    f = v.shape[0]
    if frames is None:
        frames = scene_frame_count(f, model_fps, scene_fps)
    if f == 0 or frames == 0:
        return np.zeros((frames,) + v.shape[1:], np.float32)
    x = np.arange(frames, dtype=np.float64) * (float(model_fps) / float(scene_fps))
    i0 = np.clip(np.floor(x).astype(np.int64), 0, f - 1)
    i1 = np.minimum(i0 + 1, f - 1)
    w = np.clip(x - i0, 0.0, 1.0).reshape((-1,) + (1,) * (v.ndim - 1))
    if model_fps == scene_fps:
        return np.ascontiguousarray(v[i0], dtype=np.float32)
    out = v[i0].astype(np.float64) * (1.0 - w) + v[i1].astype(np.float64) * w
    return out.astype(np.float32)


def keyframe_co(frames, values) -> np.ndarray:
    """Interleaved (frame, value) float32 pairs, the layout of keyframe_points' 'co'."""
    co = np.empty((len(frames), 2), np.float32)
    co[:, 0] = frames
    co[:, 1] = values
    return co.reshape(-1)


# --- the plan ---------------------------------------------------------------------------

@dataclass
class BakePlan:
    """What one bake writes; vertex arrays in the template's coordinates (metres).

    coefficients  (J, K) c of each scene frame
    template      (N, 3) rest shape
    basis         (3N, K), bias (3N,): vertices_j = template + bias + basis @ c_j
    """
    mode: str
    start_frame: int
    scene_fps: float
    model_fps: float
    model_frames: int
    coefficients: np.ndarray
    template: np.ndarray
    basis: np.ndarray
    bias: np.ndarray
    style: np.ndarray
    model_path: str = ""
    source: str = ""
    audio: Optional[str] = None
    feature_type: str = ""
    identity_names: list = field(default_factory=list)
    extra_columns: list = field(default_factory=list)  # names of basis columns after the model's
    seal: Optional[dict] = None  # the lip seal's record (gdpnet.lipseal.apply), or None
    seal_weights: Optional[np.ndarray] = field(default=None, repr=False)  # (J,) its weight per frame
    _scales: Optional[np.ndarray] = field(default=None, repr=False, compare=False)

    @property
    def num_frames(self) -> int:
        return int(self.coefficients.shape[0])

    @property
    def num_vertices(self) -> int:
        return int(self.template.shape[0])

    @property
    def end_frame(self) -> int:
        """The last baked scene frame."""
        return self.start_frame + self.num_frames - 1

    @property
    def duration_s(self) -> float:
        return self.model_frames / self.model_fps

    def frames(self) -> np.ndarray:
        """(J,) scene frame numbers."""
        return self.start_frame + np.arange(self.num_frames, dtype=np.float64)

    def frame_vertices(self, j0: int = 0, j1: Optional[int] = None) -> np.ndarray:
        """(j1 - j0, N, 3) float32 vertices of scene frames j0 .. j1-1 (relative to the start)."""
        j1 = self.num_frames if j1 is None else j1
        disp = self.coefficients[j0:j1] @ self.basis.T  # (n, 3N)
        disp += self.bias
        return np.ascontiguousarray(disp.reshape(-1, self.num_vertices, 3) + self.template,
                                    dtype=np.float32)

    def scales(self) -> np.ndarray:
        """(K,) column scales s_k = max_j |c_jk| (1 where a column is unused)."""
        if self._scales is None:
            s = np.abs(self.coefficients).max(axis=0).astype(np.float64) if self.num_frames else \
                np.ones(self.basis.shape[1])
            s[~(s > 0)] = 1.0
            self._scales = s
        return self._scales.copy()

    def key_values(self) -> np.ndarray:
        """(J, K) float32 F-curve values c_jk / s_k, all in [-1, 1]."""
        v = self.coefficients.astype(np.float64) / self.scales()
        return np.clip(v, -1.0, 1.0).astype(np.float32)

    def offset_key(self) -> np.ndarray:
        """(N, 3) float32 absolute positions of the offset key: template + bias."""
        return (self.template + self.bias.reshape(-1, 3)).astype(np.float32)

    def column_keys(self) -> np.ndarray:
        """(K, N, 3) float32 absolute positions of the column keys: template + basis[:, k] * s_k."""
        cols = (self.basis.astype(np.float64) * self.scales()).T  # (K, 3N)
        out = cols.reshape(-1, self.num_vertices, 3) + self.template
        return np.ascontiguousarray(out, dtype=np.float32)

    def column_names(self) -> list:
        """The names of the basis columns (shape keys "gdpnet:<name>"): c00, c01, ... for the
        model's, then the extra columns (the lip seal's "seal")."""
        k = self.basis.shape[1] - len(self.extra_columns)
        return [f"c{i:02d}" for i in range(k)] + list(self.extra_columns)

    def summary(self) -> dict:
        """A JSON-friendly record of the bake (stored with it in Blender)."""
        return {
            "mode": self.mode, "start_frame": self.start_frame, "frames": self.num_frames,
            "scene_fps": self.scene_fps, "model_fps": self.model_fps, "model": self.model_path,
            "source": self.source, "audio": self.audio, "feature_type": self.feature_type,
            "style": {n: float(w) for n, w in zip(self.identity_names, self.style) if w != 0},
            **({"lip_seal": dict(self.seal)} if self.seal is not None else {}),
        }


def _poll(cancel: Cancel) -> None:
    if cancel is not None and cancel():
        raise Cancelled("bake cancelled")


def plan_bake(model, template, *, audio=None, features=None, subject: Optional[str] = None,
              sentence: Optional[str] = None, style: Style = None, scene_fps: float = 24.0,
              start_frame: int = 1, mode: str = "basis", threads: int = 0,
              progress: Progress = None, cancel: Cancel = None,
              check_frames: Optional[Callable[[int, int], None]] = None, seal=None,
              transcript: Optional[str] = None, mouth_loop: Optional[Sequence[int]] = None,
              faces=None) -> BakePlan:
    """Validates every input, then predicts and resamples; nothing is written anywhere.

    model     a Model, the path of a model file, or None: the shipped ready model
              (gdpnet.ready_model_path)
    template  (N, 3) rest shape of the mesh (its vertex order must be the model's)
    style     as resolve_style takes it; None: the mean style (equal weights)
    progress  progress(done, total) in predicted model frames; cancel() -> True stops with
              gdpnet.Cancelled. Raises BakeError for any input the bake refuses.
    check_frames  check_frames(scene_frames, num_vertices), called once the input is read
              and before the prediction: where a caller's own size limit raises (BakeError)
    seal      the clip's phoneme timing, for the lip seal (gdpnet.lipseal): a phoneme or
              alignment file, an utterance, or (start, end) holds; None: no seal
    transcript  the clip's words instead of ``seal``: aligned to the audio with pocketsphinx
    mouth_loop, faces  where the seal finds the template's mouth: its loop indices, or the
              template's faces (default: the demo head's loop, for a model of its topology)
    """
    if mode not in MODES:
        raise BakeError(f"bake mode '{mode}' is not one of {', '.join(MODES)}")
    if not (isinstance(scene_fps, (int, float)) and math.isfinite(scene_fps) and scene_fps > 0):
        raise BakeError(f"scene frame rate {scene_fps!r} must be a positive number")
    if int(start_frame) != start_frame or abs(int(start_frame)) > BLENDER_FRAME_LIMIT:
        raise BakeError(f"start frame {start_frame!r} must be a whole number within "
                        f"+-{BLENDER_FRAME_LIMIT}")
    model_path = ""
    if model is None:
        model = default_model_path()
    if not isinstance(model, Model):
        model_path = os.fspath(model)
        model = load_model(model)
    tmpl = check_template(model, template)
    weights = resolve_style(model, style)
    inp = load_features(model, audio=audio, features=features, subject=subject, sentence=sentence)
    sealing = _seal_inputs(tmpl, seal, transcript, inp.audio, mouth_loop, faces)
    if check_frames is not None:
        check_frames(scene_frame_count(inp.windows.shape[0], model.fps, scene_fps), int(tmpl.shape[0]))
    _poll(cancel)
    coeffs = model.predict_coefficients(inp.windows, style=weights, threads=threads,
                                        progress=progress, cancel=cancel)
    _poll(cancel)  # the core polls from its calling thread's chunks only: poll here for sure
    frames = scene_frame_count(coeffs.shape[0], model.fps, scene_fps)
    if mode == "per-frame" and frames * tmpl.shape[0] * 12 > PER_FRAME_LIMIT_BYTES:
        raise BakeError(f"a per-frame bake of {frames} frames would store "
                        f"{frames * tmpl.shape[0] * 12 / 2**30:.1f} GiB of shape keys; use basis mode "
                        f"(exact too, about {model.config.num_coeffs + 1} keys)")
    if int(start_frame) + frames - 1 > BLENDER_FRAME_LIMIT:
        raise BakeError(f"the bake would end after Blender's last frame {BLENDER_FRAME_LIMIT}")
    plan = BakePlan(
        mode=mode, start_frame=int(start_frame), scene_fps=float(scene_fps), model_fps=float(model.fps),
        model_frames=int(coeffs.shape[0]), coefficients=resample(coeffs, model.fps, scene_fps, frames),
        template=tmpl, basis=model.basis, bias=model.bias, style=weights, model_path=model_path,
        source=inp.source, audio=inp.audio, feature_type=inp.feature_type or "",
        identity_names=list(model.identity_names))
    if sealing is None:
        return plan
    from . import lipseal

    return lipseal.apply(plan, *sealing)


def _seal_inputs(template: np.ndarray, seal, transcript, audio, mouth_loop, faces):
    """(gdpnet.lipseal.seal_field of the template, SealTiming) of a bake with a lip seal, None
    without; BakeError for timing the seal cannot use or a template whose mouth it cannot find."""
    from . import _native as nat
    from . import lipseal

    if seal is None and transcript is None:
        return None
    if seal is not None and transcript is not None:
        raise BakeError("give the lip seal's phoneme timing or a transcript, not both")
    if isinstance(seal, str) and not seal.strip():
        raise BakeError("lip seal: no phoneme timing file given")
    try:
        if transcript is not None:
            if audio is None:
                raise BakeError("a transcript is aligned to the audio: give an audio file, not features")
            timing = lipseal.align_transcript(audio, transcript)
        else:
            timing = lipseal.timing(seal)
    except lipseal.SealError as exc:
        raise BakeError(f"lip seal: {exc}") from None
    n = int(template.shape[0])
    if mouth_loop is None and faces is not None:
        try:
            mouth_loop = nat.find_mouth_loop(template, np.asarray(faces, np.int32))
        except ValueError as exc:
            raise BakeError(f"lip seal: {exc}") from None
    if mouth_loop is None:
        demo = nat.demo_head()
        if len(demo["vertices"]) != n:
            raise BakeError(f"lip seal: the mesh's mouth is found from its faces (the model has {n} vertices, "
                            f"not the demo head's {len(demo['vertices'])})")
        mouth_loop = demo["mouth_loop"]
    try:  # the rig checks the loop (6+ indices within the mesh) before the prediction
        field = lipseal.seal_field(template, mouth_loop)
    except ValueError as exc:
        raise BakeError(f"lip seal: {exc}") from None
    return field, timing
