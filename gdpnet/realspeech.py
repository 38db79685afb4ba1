"""How a model articulates on real speech: ``python3 -m gdpnet eval-real`` (docs/real-speech.md).

Models are trained on synthetic espeak-ng speech (docs/spec.md §5) and used on human
recordings. This check predicts the clips of ``data/real/`` (gdpnet.realclips) with a
model, measures the lip gap of every predicted frame with the template's mouth rig
(``MouthRig.lip_gap``: upper minus lower lip height, metres; reported in mm) and reads the
gap against the clip's forced alignment (gdpnet.alignment):

- **tokens**: every bilabial phone (ARPAbet M, B, P: the lips must close) and every open
  vowel (AA, AE, AO, AW, AY: the jaw drops) of the alignment is one token, scored by the
  mean lip gap over the middle half of its span (the gap track taken as linear between
  frames, frame k at k / fps);
- **AUC**: P(an open-vowel token's gap > a bilabial token's gap), ties counting 1/2 (the
  Mann-Whitney statistic over all pairs): 1 when every open vowel is more open than every
  bilabial, 0.5 when the gap does not tell them apart;
- **contrast_mm**: mean open-vowel token gap - mean bilabial token gap;
- **silence_offset_mm**: mean |gap - rest gap| over the frames inside silences (the
  aligner's silence and noise segments, touching ones merged, the clip's leading and
  trailing silence included), leaving out EDGE_MARGIN_S at each edge next to speech (where
  the mouth returns to rest or leaves it); the rest gap is the template's own lip gap;
- **espeak**: the same transcript rendered by espeak-ng (``gdpnet.synthesize``'s default
  voice: speech of the kind the synthetic corpus is made of), predicted the same way, its tokens taken from
  espeak-ng's phoneme events (ESPEAK_CLASSES, espeak_tokens); ``contrast_ratio`` = real
  contrast / espeak contrast: how much of its synthetic-speech articulation the model
  keeps on a human voice. The espeak figures also score the rig driven by the rendering's
  articulation track (``target``: what the synthetic corpus pairs with that speech).

``lead_s`` (``--lead``) moves every token's span that much earlier, on both voices. The
default is LEAD_S = 0.05 s: the synthetic corpus's articulation leads the sound by 0.05 s
(``articulation.Coarticulation.anticipation_s``), and so does a model trained on it, and
human lips also take their shape before the sound they make. Scored as aligned (0), short
espeak-ng phones are missed even on the rig's own target (docs/real-speech.md).

Pooled figures put the tokens (and silence frames) of all clips chosen together: AUC and
contrast over all tokens, the silence offset over all silence frames, the ratio = pooled
real contrast / pooled espeak contrast.

The metric functions (span_means, auc, contrast, silence_mask, silence_offset,
arpabet_tokens, espeak_tokens) are pure: arrays and lists in, numbers out.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import _native as nat
from . import alignment, bake, console, phonemes, realclips, synth

__all__ = ["LEAD_S", "ARPABET_CLASSES", "ESPEAK_CLASSES", "EDGE_MARGIN_S", "ESPEAK_CLOSURE_S", "Token", "ClipTrack",
           "span_means", "auc", "contrast", "silence_mask", "silence_offset", "arpabet_tokens",
           "espeak_class", "espeak_tokens", "predict_gaps", "evaluate_clip", "evaluate", "clip_row", "pooled",
           "format_table", "plot_clip", "add_arguments", "run"]

#: How much earlier than the aligned sound a token's span is scored (see the module docstring).
LEAD_S = 0.05

#: ARPAbet phones of each token class (pocketsphinx's US English phone set, no stress marks).
ARPABET_CLASSES = {"bilabial": ("M", "B", "P"), "open": ("AA", "AE", "AO", "AW", "AY")}

#: espeak-ng phoneme names of each class, length and stress marks removed
#: (phonemes.split_segments): /m b p/ are bilabial; the open and open-mid vowels and the
#: diphthongs that start open are open, as their ARPAbet counterparts: a, æ (AE), ɑ (AA),
#: ɒ (the British "lot" vowel, AA in US English), ɔ (AO), aɪ, aɪə (AY), aʊ, aʊə (AW), and the
#: rhotic ɑɹ, ɔɹ of espeak-ng's US voices. ʌ and ɐ (ARPAbet AH) and ɔɪ (OY) are in neither.
ESPEAK_CLASSES = {"bilabial": ("m", "b", "p"),
                  "open": ("a", "æ", "ɑ", "ɒ", "ɔ", "aɪ", "aɪə", "aʊ", "aʊə", "ɑɹ", "ɔɹ")}

#: Silence frames this close to speech (seconds) are left out of the silence offset.
EDGE_MARGIN_S = 0.1

#: The silent closure of an espeak-ng /p b/, which it puts at the end of the phoneme before
#: the stop's event (gdpnet.phonemes); espeak_tokens gives it back to the stop.
ESPEAK_CLOSURE_S = 0.04

#: Length of espeak-ng's last phoneme when the clip ends later (gdpnet.phonemes' rule).
LAST_PHONEME_S = phonemes.LAST_PHONEME_S

_CLASS_NAMES = ("bilabial", "open")
# Silences that touch (closer than this, seconds) are one silence.
_TOUCH_S = 1e-3


@dataclass(frozen=True)
class Token:
    """One phone of a class: its label, class ("bilabial" or "open") and span (seconds)."""
    label: str
    cls: str
    start: float
    end: float


# --- the metrics (pure) -------------------------------------------------------------------

def _integral(gap: np.ndarray, fps: float, t: np.ndarray) -> np.ndarray:
    """The integral from 0 to t of the gap track (linear between frames at k / fps, held
    beyond the first and the last frame)."""
    g = np.asarray(gap, np.float64)
    dt = 1.0 / fps
    t = np.asarray(t, np.float64)
    if g.size == 1:
        return g[0] * t
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * dt)])  # at frame times
    last = (g.size - 1) * dt
    tc = np.clip(t, 0.0, last)
    k = np.minimum(np.floor(tc * fps).astype(np.int64), g.size - 2)
    u = tc * fps - k
    inside = cum[k] + dt * (g[k] * u + (g[k + 1] - g[k]) * u * u / 2.0)
    return inside + g[0] * np.minimum(t, 0.0) + g[-1] * np.maximum(t - last, 0.0)


def span_means(gap, fps: float, spans) -> np.ndarray:
    """(T,) the mean of the gap track (F,) over the middle half of each span (T, 2)
    [start, end] (seconds): [start + L/4, end - L/4], L = end - start. The track is linear
    between its frames (frame k at k / fps) and held beyond its ends; a span of length 0
    gives the track's value at its time."""
    g = np.asarray(gap, np.float64).reshape(-1)
    s = np.asarray(spans, np.float64).reshape(-1, 2)
    if g.size == 0:
        raise ValueError("the gap track has no frames")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if s.size == 0:
        return np.zeros(0)
    if np.any(s[:, 1] < s[:, 0]):
        raise ValueError("a span ends before it starts")
    q = 0.25 * (s[:, 1] - s[:, 0])
    a, b = s[:, 0] + q, s[:, 1] - q
    point = np.interp(a, np.arange(g.size) / fps, g)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (_integral(g, fps, b) - _integral(g, fps, a)) / (b - a)
    return np.where(b - a > 1e-12, mean, point)


def auc(open_scores, bilabial_scores) -> Optional[float]:
    """P(open > bilabial) over all pairs, ties 1/2 (Mann-Whitney U / (n_open n_bilabial));
    None when either list is empty."""
    o = np.asarray(open_scores, np.float64).reshape(-1)
    c = np.asarray(bilabial_scores, np.float64).reshape(-1)
    if o.size == 0 or c.size == 0:
        return None
    diff = o[:, None] - c[None, :]
    return float(((diff > 0).sum() + 0.5 * (diff == 0).sum()) / diff.size)


def contrast(open_scores, bilabial_scores) -> Optional[float]:
    """mean(open) - mean(bilabial); None when either list is empty."""
    o = np.asarray(open_scores, np.float64).reshape(-1)
    c = np.asarray(bilabial_scores, np.float64).reshape(-1)
    if o.size == 0 or c.size == 0:
        return None
    return float(o.mean() - c.mean())


def silence_mask(num_frames: int, fps: float, silences, duration_s: float,
                 margin_s: float = EDGE_MARGIN_S) -> np.ndarray:
    """(F,) bool: the frames (k / fps) inside a silence, ``margin_s`` away from speech.

    ``silences``: [start, end] spans (seconds) or (label, start, end) tuples. Touching
    silences are merged; an edge at the clip's start (0) or end (``duration_s``) is not next
    to speech and keeps its frames, every other edge loses ``margin_s``; silences shorter
    than ``margin_s`` are skipped."""
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if margin_s < 0:
        raise ValueError(f"margin_s must be >= 0, got {margin_s}")
    spans = sorted((float(s[-2]), float(s[-1])) for s in silences)
    merged: List[List[float]] = []
    for a, b in spans:
        if b < a:
            raise ValueError(f"a silence ends ({b}) before it starts ({a})")
        if merged and a <= merged[-1][1] + _TOUCH_S:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    t = np.arange(int(num_frames)) / float(fps)
    mask = np.zeros(int(num_frames), bool)
    for a, b in merged:
        if b - a < margin_s:
            continue
        lo = a if a <= _TOUCH_S else a + margin_s
        hi = b if b >= duration_s - _TOUCH_S else b - margin_s
        if hi > lo:
            mask |= (t >= lo) & (t <= hi if hi >= duration_s - _TOUCH_S else t < hi)
    return mask


def silence_offset(gap, rest_gap: float, mask) -> Optional[float]:
    """mean |gap - rest_gap| over the frames of ``mask``; None when it holds none."""
    g = np.asarray(gap, np.float64).reshape(-1)
    m = np.asarray(mask, bool).reshape(-1)
    if m.shape != g.shape:
        raise ValueError(f"the mask has {m.size} frames, the gap track {g.size}")
    if not m.any():
        return None
    return float(np.abs(g[m] - rest_gap).mean())


def arpabet_tokens(phones, classes: Dict[str, Sequence[str]] = ARPABET_CLASSES) -> List[Token]:
    """The tokens of an alignment's phones ((phone, start, end, ...) tuples; stress digits
    ignored): every phone in one of ``classes``."""
    of = {p: c for c, ps in classes.items() for p in ps}
    out = []
    for p in phones:
        label = str(p[0]).upper().rstrip("012")
        if label in of:
            out.append(Token(label, of[label], float(p[1]), float(p[2])))
    return out


def espeak_class(ipa: str, classes: Dict[str, Sequence[str]] = ESPEAK_CLASSES) -> Optional[str]:
    """The class of an espeak-ng phoneme name (marks removed), or None."""
    name = "".join(phonemes.split_segments(ipa))
    for c, names in classes.items():
        if name in names:
            return c
    return None


def espeak_tokens(events, duration_s: float, closure_s: float = ESPEAK_CLOSURE_S,
                  classes: Dict[str, Sequence[str]] = ESPEAK_CLASSES) -> List[Token]:
    """The tokens of espeak-ng's phoneme events ((ipa, start_s, ...) tuples or
    {'phoneme', 'start'} dicts, in time order), with spans as a forced aligner marks them:
    phoneme i sounds from its event to the next one (the last to the clip's end, at most
    LAST_PHONEME_S); a /p b/ event marks the stop's release, so its span starts
    ``closure_s`` earlier (the closure) and the phoneme before it ends there."""
    ev = [(str(p["phoneme"]), float(p["start"])) if isinstance(p, dict) else (str(p[0]), float(p[1]))
          for p in events]
    n = len(ev)
    starts = [s for _, s in ev]
    ends = [starts[i + 1] if i + 1 < n else min(float(duration_s), starts[i] + LAST_PHONEME_S) for i in range(n)]
    stop = ["".join(phonemes.split_segments(ipa)) in ("p", "b") for ipa, _ in ev]
    for i in range(n):
        if stop[i]:
            shifted = max(starts[i] - closure_s, starts[i - 1] if i else 0.0, 0.0)
            if i:
                ends[i - 1] = min(ends[i - 1], shifted)
            starts[i] = shifted
    out = []
    for i, (ipa, _) in enumerate(ev):
        c = espeak_class(ipa, classes)
        if c is not None and ends[i] > starts[i]:
            out.append(Token(ipa, c, starts[i], ends[i]))
    return out


# --- one clip -----------------------------------------------------------------------------

@dataclass
class ClipTrack:
    """What one clip gave: its gap track (mm), its tokens and their scores (mm), its
    silence frames, and the figures. ``espeak`` holds the same for the espeak-ng rendering
    (no silences), or None; an espeak track's ``target`` holds the mouth rig driven by the
    articulation track of that rendering (what the synthetic corpus pairs with it)."""
    id: str
    role: str
    fps: float
    duration_s: float
    gap_mm: np.ndarray
    rest_mm: float
    tokens: List[Token]
    scores_mm: np.ndarray
    silence: np.ndarray
    phones: list = field(default_factory=list)
    silences: list = field(default_factory=list)
    espeak: Optional["ClipTrack"] = None
    target: Optional["ClipTrack"] = None

    def scores(self, cls: str) -> np.ndarray:
        return np.asarray([s for t, s in zip(self.tokens, self.scores_mm) if t.cls == cls], np.float64)

    def silence_deviation_mm(self) -> np.ndarray:
        """|gap - rest| (mm) of the silence frames."""
        return np.abs(self.gap_mm[self.silence] - self.rest_mm)

    def figures(self) -> dict:
        o, c = self.scores("open"), self.scores("bilabial")
        return {"auc": auc(o, c), "contrast_mm": contrast(o, c),
                "open_mean_mm": float(o.mean()) if o.size else None,
                "bilabial_mean_mm": float(c.mean()) if c.size else None,
                "tokens": {"bilabial": int(c.size), "open": int(o.size)}}


def predict_gaps(model, template: np.ndarray, rig, audio: str, seal=None, loop=None) -> np.ndarray:
    """(F,) lip gap (metres) of every frame the model predicts for an audio file, at the
    model's frame rate (gdpnet.bake.plan_bake with the mean style, as a bake); ``seal``:
    the clip's phoneme timing for the lip seal (gdpnet.lipseal), with the mouth ``loop``."""
    plan = bake.plan_bake(model, template, audio=audio, scene_fps=float(model.fps), mode="basis",
                          seal=seal, mouth_loop=loop)
    gaps = np.empty(plan.num_frames)
    step = 256
    for j0 in range(0, plan.num_frames, step):
        verts = plan.frame_vertices(j0, min(j0 + step, plan.num_frames))
        gaps[j0:j0 + len(verts)] = [rig.lip_gap(v) for v in verts]
    return gaps


def _track(cid: str, role: str, fps: float, duration: float, gap_m: np.ndarray, rest_m: float,
           tokens: List[Token], silences: list, phones: list, lead_s: float) -> ClipTrack:
    gap_mm = 1e3 * np.asarray(gap_m, np.float64)
    spans = np.asarray([(t.start - lead_s, t.end - lead_s) for t in tokens], np.float64).reshape(-1, 2)
    scores = span_means(gap_mm, fps, spans)
    mask = silence_mask(len(gap_mm), fps, silences, duration) if silences else np.zeros(len(gap_mm), bool)
    return ClipTrack(cid, role, fps, duration, gap_mm, 1e3 * rest_m, tokens, scores, mask, phones, silences)


def _espeak_track(model, template, rig, rest_m: float, clip: realclips.Clip, lead_s: float,
                  loop=None) -> ClipTrack:
    with tempfile.TemporaryDirectory(prefix="gdpnet-eval-real-") as tmp:
        wav, timing = os.path.join(tmp, "espeak.wav"), os.path.join(tmp, "espeak.json")
        try:
            synth.speak(clip.transcript, wav, phonemes_path=timing)
        except synth.SpeechUnavailable as exc:
            raise synth.SpeechUnavailable(f"{exc}; run eval-real with --no-espeak") from None
        utt = phonemes.read_phonemes(timing)
        gap = predict_gaps(model, template, rig, wav, seal=utt if loop is not None else None, loop=loop)
    fps = float(model.fps)
    tokens = espeak_tokens(utt["phonemes"], utt["seconds"])
    events = [(p["phoneme"], p["start"], p["stressed"]) for p in utt["phonemes"]]
    spans = [(ipa, s, events[i + 1][1] if i + 1 < len(events) else utt["seconds"])
             for i, (ipa, s, _) in enumerate(events)]  # (phoneme, start, end), as the alignment's phones
    track = _track(clip.id, clip.role, fps, utt["seconds"], gap, rest_m, tokens, [], spans, lead_s)
    motion = rig.animate(nat.articulation_track(events, utt["seconds"], fps), int(np.asarray(template).shape[0]))
    target = np.array([rig.lip_gap(v) for v in motion])
    track.target = _track(clip.id, clip.role, fps, utt["seconds"], target, rest_m, tokens, [], spans, lead_s)
    return track


def evaluate_clip(model, template: np.ndarray, rig, clip: realclips.Clip, align: alignment.Alignment,
                  espeak: bool = True, lead_s: float = LEAD_S, seal_loop=None) -> ClipTrack:
    """Predicts one clip (and its espeak-ng rendering) and scores it; ``lead_s`` moves every
    token's span that much earlier (0: the spans as aligned); ``seal_loop``: the template's
    mouth loop, to bake with the lip seal from the alignment (and from espeak-ng's timing)."""
    rest_m = rig.lip_gap(template)
    gap = predict_gaps(model, template, rig, clip.path, seal=align if seal_loop is not None else None,
                       loop=seal_loop)
    tokens = arpabet_tokens(align.phones)
    track = _track(clip.id, clip.role, float(model.fps), align.duration_s, gap, rest_m, tokens,
                   list(align.silences), list(align.phones), lead_s)
    if espeak:
        track.espeak = _espeak_track(model, template, rig, rest_m, clip, lead_s, loop=seal_loop)
    return track


def _ratio(real: Optional[float], synthetic: Optional[float]) -> Optional[float]:
    if real is None or synthetic is None or abs(synthetic) < 1e-12:
        return None
    return real / synthetic


def clip_row(t: ClipTrack) -> dict:
    """The JSON record of one clip."""
    f = t.figures()
    dev = t.silence_deviation_mm()
    row = {"id": t.id, "role": t.role, "seconds": round(t.duration_s, 3), "frames": int(len(t.gap_mm)), **f,
           "silence_offset_mm": float(dev.mean()) if dev.size else None, "silence_frames": int(dev.size),
           "gap_mm": {"min": float(t.gap_mm.min()), "median": float(np.median(t.gap_mm)),
                      "max": float(t.gap_mm.max())}}
    if t.espeak is not None:
        row["espeak"] = t.espeak.figures()
        row["espeak"]["target"] = {k: v for k, v in t.espeak.target.figures().items() if k != "tokens"}
        row["contrast_ratio"] = _ratio(f["contrast_mm"], row["espeak"]["contrast_mm"])
    return row


def pooled(tracks: Sequence[ClipTrack]) -> dict:
    """The figures over all tokens and silence frames of ``tracks``."""
    o = np.concatenate([t.scores("open") for t in tracks] or [np.zeros(0)])
    c = np.concatenate([t.scores("bilabial") for t in tracks] or [np.zeros(0)])
    dev = np.concatenate([t.silence_deviation_mm() for t in tracks] or [np.zeros(0)])
    out = {"clips": len(tracks), "seconds": round(sum(t.duration_s for t in tracks), 3), "auc": auc(o, c),
           "contrast_mm": contrast(o, c), "open_mean_mm": float(o.mean()) if o.size else None,
           "bilabial_mean_mm": float(c.mean()) if c.size else None,
           "tokens": {"bilabial": int(c.size), "open": int(o.size)},
           "silence_offset_mm": float(dev.mean()) if dev.size else None, "silence_frames": int(dev.size)}
    if tracks and all(t.espeak is not None for t in tracks):
        es = pooled([t.espeak for t in tracks])
        keys = ("auc", "contrast_mm", "open_mean_mm", "bilabial_mean_mm")
        out["espeak"] = {k: es[k] for k in keys + ("tokens",)}
        target = pooled([t.espeak.target for t in tracks])
        out["espeak"]["target"] = {k: target[k] for k in keys}
        out["contrast_ratio"] = _ratio(out["contrast_mm"], es["contrast_mm"])
    return out


def evaluate(model, template: np.ndarray, loop: Sequence[int], clips: Sequence[realclips.Clip],
             alignments_dir: Optional[str] = None, espeak: bool = True,
             lead_s: float = LEAD_S, seal: bool = False) -> Tuple[List[ClipTrack], dict]:
    """Scores every clip; returns the tracks and the report (per clip, pooled over all of
    them, and pooled per role when the clips have several). ``seal``: bake with the lip seal
    from each clip's alignment (its espeak-ng rendering from espeak-ng's timing)."""
    if not (isinstance(lead_s, (int, float)) and math.isfinite(lead_s) and abs(lead_s) <= 0.5):
        raise ValueError(f"--lead {lead_s!r}: expected a number of seconds within +-0.5")
    rig = nat.MouthRig(np.asarray(template, np.float32), list(loop))
    tracks = []
    for k, clip in enumerate(clips):
        console.progress(f"eval-real: {clip.id} ({k + 1}/{len(clips)})")
        realclips.check_wav(clip.path)
        align = alignment.read_alignment(clip.alignment_path(alignments_dir))
        tracks.append(evaluate_clip(model, template, rig, clip, align, espeak=espeak, lead_s=lead_s,
                                    seal_loop=list(loop) if seal else None))
    console.end_line()
    report = {"rest_gap_mm": 1e3 * rig.lip_gap(np.asarray(template, np.float32)),
              "fps": float(model.fps), "lead_s": float(lead_s), "lip_seal": bool(seal),
              "clips": [clip_row(t) for t in tracks],
              "pooled": pooled(tracks)}
    roles = list(dict.fromkeys(t.role for t in tracks))
    if len(roles) > 1:
        report["pooled_by_role"] = {r: pooled([t for t in tracks if t.role == r]) for r in roles}
    return tracks, report


# --- the table and the plots ----------------------------------------------------------------

def _num(v, digits=2) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"


def format_table(report: dict) -> str:
    """The report as a Markdown table: one row per clip, then the pooled rows. "espeak
    target": the contrast of the mouth rig driven by the articulation track of the espeak-ng
    rendering (the motion the synthetic corpus pairs with that speech, which the model was
    trained to reproduce)."""
    head = ("clip", "role", "s", "bilabial/open", "AUC", "contrast mm", "silence offset mm",
            "espeak contrast mm", "ratio", "espeak target mm")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def row(name, role, r):
        es = r.get("espeak") or {}
        return (f"| {name} | {role} | {r['seconds']:.2f} | {r['tokens']['bilabial']}/{r['tokens']['open']} | "
                f"{_num(r['auc'], 3)} | {_num(r['contrast_mm'])} | {_num(r['silence_offset_mm'])} | "
                f"{_num(es.get('contrast_mm'))} | {_num(r.get('contrast_ratio'))} | "
                f"{_num((es.get('target') or {}).get('contrast_mm'))} |")

    for r in report["clips"]:
        lines.append(row(r["id"], r["role"], r))
    for role, r in report.get("pooled_by_role", {}).items():
        lines.append(row(f"**pooled {role}**", role, r))
    roles = sorted({r["role"] for r in report["clips"]})
    lines.append(row("**pooled**", "+".join(roles), report["pooled"]))
    return "\n".join(lines)


_COLOURS = {"bilabial": "tab:blue", "open": "tab:orange"}


def plot_clip(path: str, track: ClipTrack, title: str = "") -> None:
    """One PNG: the lip gap over time (mm), the rest gap, the phone labels, the bilabial
    and open-vowel spans shaded with each token's score, silences hatched (the frames the
    silence offset counts drawn on the rest line)."""
    try:
        import matplotlib
    except ImportError:
        raise ValueError("--plots needs matplotlib (Debian: apt install python3-matplotlib; "
                         "PyPI: pip install matplotlib)") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(track.gap_mm)) / track.fps
    fig, ax = plt.subplots(figsize=(max(7.0, 1.9 * track.duration_s), 4.0))
    for _, a, b in track.silences:
        ax.axvspan(a, b, facecolor="0.93", edgecolor="0.65", hatch="//", lw=0, zorder=0)
    for tok, score in zip(track.tokens, track.scores_mm):
        ax.axvspan(tok.start, tok.end, color=_COLOURS[tok.cls], alpha=0.22, lw=0, zorder=1)
        q = 0.25 * (tok.end - tok.start)
        ax.plot([tok.start + q, tok.end - q], [score, score], color=_COLOURS[tok.cls], lw=3, zorder=3)
    ax.plot(t, track.gap_mm, color="k", lw=1.2, zorder=4, label="lip gap")
    ax.axhline(track.rest_mm, color="tab:green", ls="--", lw=1, zorder=2, label=f"rest gap {track.rest_mm:.2f} mm")
    ax.plot(t[track.silence], np.full(int(track.silence.sum()), track.rest_mm), "|", color="tab:green",
            ms=7, zorder=2, label="silence frames counted")
    strip = ax.get_xaxis_transform()  # x in seconds, y in axes fractions: a label strip above the plot
    for p in track.phones:
        if len(p) >= 3:
            ax.text(0.5 * (p[1] + p[2]), 1.01, str(p[0]), transform=strip, ha="center", va="bottom",
                    fontsize=6, rotation=90, color="0.2", clip_on=False)
            ax.plot([p[1], p[1]], [1.0, 1.04], transform=strip, color="0.6", lw=0.5, clip_on=False)
    ax.set_xlim(0, track.duration_s)
    ax.set_ylim(min(0.0, float(track.gap_mm.min())) - 0.3, max(float(track.gap_mm.max()), track.rest_mm) + 1.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("lip gap (mm)")
    ax.set_title(title or track.id, fontsize=9, pad=22)
    from matplotlib.patches import Patch

    handles, _ = ax.get_legend_handles_labels()
    handles += [Patch(color=_COLOURS["bilabial"], alpha=0.35, label="M B P (bar: score, middle half)"),
                Patch(color=_COLOURS["open"], alpha=0.35, label="AA AE AO AW AY"),
                Patch(facecolor="0.93", edgecolor="0.65", hatch="//", label="silence")]
    ax.legend(handles=handles, fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=6,
              frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- the eval-real command ------------------------------------------------------------------

def add_arguments(p) -> None:
    p.add_argument("--model", help="model file (.safetensors; default: the shipped ready model, "
                                   "gdpnet/models/ready.safetensors)")
    p.add_argument("--template", help="template mesh (PLY/OBJ) in the model's topology (default: the built-in "
                                      "demo head, the ready model's); its mouth loop is found from its boundary")
    p.add_argument("--clips", default="tuning",
                   help="tuning (default), reporting, all, or comma-separated clip ids of data/real/clips.json; "
                        "the reporting clips are held out for the reported figures")
    p.add_argument("--data", help="the clips' folder (default: the repository's data/real)")
    p.add_argument("--alignments", help="folder of the alignment files (default: DATA/alignments)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--plots", metavar="DIR", help="write one PNG per clip into DIR (needs matplotlib)")
    p.add_argument("--lead", type=float, default=LEAD_S, metavar="SECONDS",
                   help=f"score every token over its span moved this much earlier (default {LEAD_S}: the "
                        "synthetic corpus's anticipation; 0: as aligned; docs/real-speech.md)")
    p.add_argument("--seal", action="store_true",
                   help="bake with the lip seal (gdpnet.lipseal) from each clip's alignment, and each espeak-ng "
                        "rendering with espeak-ng's own timing: what a bake with the clip's transcript gives")
    p.add_argument("--no-espeak", action="store_true",
                   help="skip the espeak-ng rendering of each transcript (no espeak figures, no ratio)")


def _template(path: Optional[str]) -> Tuple[np.ndarray, list, str]:
    if not path:
        head = nat.demo_head()
        return np.asarray(head["vertices"], np.float32), list(head["mouth_loop"]), "demo head"
    try:
        verts, faces = nat.read_mesh(path)
        loop = nat.find_mouth_loop(verts, faces)
    except (ValueError, RuntimeError) as exc:
        raise ValueError(f"--template {path}: {exc}") from None
    return np.asarray(verts, np.float32), list(loop), path


def run(args) -> int:
    t0 = time.perf_counter()
    clips = realclips.select_clips(realclips.load_manifest(args.data), args.clips)
    if args.plots:
        if os.path.exists(args.plots) and not os.path.isdir(args.plots):
            raise NotADirectoryError(f"--plots {args.plots}: not a folder")
        parent = os.path.dirname(os.path.abspath(args.plots))
        if not os.path.isdir(parent):
            raise FileNotFoundError(f"--plots {args.plots}: folder {parent} does not exist")
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise ValueError("--plots needs matplotlib (Debian: apt install python3-matplotlib; "
                             "PyPI: pip install matplotlib)") from None
    model_path = args.model or bake.default_model_path()
    model = bake.load_model(model_path)
    template, loop, template_name = _template(args.template)
    tracks, report = evaluate(model, template, loop, clips, args.alignments, espeak=not args.no_espeak,
                              lead_s=args.lead, seal=args.seal)
    report = {"model": os.fspath(model_path), "template": template_name, "clips_chosen": args.clips, **report}
    if args.plots:
        os.makedirs(args.plots, exist_ok=True)
        for t, row in zip(tracks, report["clips"]):
            plot_clip(os.path.join(args.plots, f"{t.id}.png"), t,
                      f"{t.id} ({t.role}): AUC {_num(row['auc'], 3)}, contrast {_num(row['contrast_mm'])} mm, "
                      f"silence offset {_num(row['silence_offset_mm'])} mm")
    report["seconds"] = round(time.perf_counter() - t0, 2)
    if args.json:
        print(json.dumps(report))
    else:
        print(format_table(report))
        print(f"\nlip gap of the template at rest {report['rest_gap_mm']:.2f} mm; model {report['model']}, "
              f"template {template_name}")
    console.say(f"eval-real: {len(clips)} clips in {report['seconds']:.1f} s"
                + (f"; plots in {args.plots}" if args.plots else ""))
    return 0
