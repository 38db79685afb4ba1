"""The synthetic talking-head corpus (docs/spec.md §5), written in VOCASET's file format.

Every sentence is spoken by espeak-ng (``gdpnet.synthesize``); its phoneme events drive
the articulation track (``gdpnet.articulation_track``) and the mouth rig built on the
speaker's own template (``gdpnet.MouthRig``), so sound and motion share one clock.
Speakers differ in voice (variant, pitch, rate), identity shape (a smooth deformation
of the template) and speaking style (articulation gains, timing). Each sentence is
delivered as a recording would be (gdpnet.delivery): silence before and after, pauses
between phrases with the mouth at rest, breaths, room tone, vocal-tract length,
microphone and room. Deterministic from the seed. Files written (read back by ``gdpnet.vocaset.VocaSet``):

    data_verts.npy            (frames, N, 3) float32 (VOCASET's is float64; both are read)
    templates.pkl             subject -> (N, 3)
    raw_audio_fixed.pkl       subject -> sentence -> {'audio', 'sample_rate'}
    subj_seq_to_idx.pkl       subject -> sentence -> frame -> row of data_verts
    corpus.json               split, lip vertices, mouth loop, speakers, texts, the delivery
                              settings and each sentence's delivery and phoneme timing

Writing over an earlier corpus: every file is first written complete under a temporary
name (gdpnet.atomic); then corpus.json becomes a marker ``{"incomplete": true, ...}``,
the files are renamed into place and corpus.json is written last. A run stopped at any
instant (even SIGKILL) leaves the earlier corpus, the complete new one, or (stopped among
the renames) the marker, which readers refuse (it has no split); running synth again
completes it and removes the temporary files a killed run left.
"""
from __future__ import annotations

import json
import os
import pickle
from typing import Callable, Optional, Sequence

import numpy as np

from . import atomic, delivery, vocaset

# Words chosen so that the generated sentences cover every English phoneme (including
# /ʒ/ in "measure", /ð/ in "the", /θ/ in "thin", /ŋ/ in "song", /ɔɪ/ in "boy").
_SUBJECTS = ["the boy", "my mother", "a young child", "the old judge", "our neighbour", "the shy zebra",
             "a thin fisherman", "the choir", "your father", "the pilot", "a vivid poet", "the quiet monk"]
_VERBS = ["wanted", "measured", "bought", "pushed", "found", "showed", "juggled", "watched", "carried",
          "thought about", "loved", "borrowed", "painted", "hid", "fixed"]
_OBJECTS = ["the huge blue map", "a bag of rich oranges", "the leather shoes", "a cup of warm milk",
            "the broken vase", "three yellow pears", "the treasure chest", "a dozen eggs", "the pleasure boat",
            "an awful cough", "the noisy toy", "a fine violin", "the thick rope", "the wide window"]
_PLACES = ["near the harbour", "at the zoo", "in the garage", "under the bridge", "before lunch",
           "during the song", "by the church", "on Thursday morning", "after the vision test",
           "beside the mountain path", "in the vast jungle", "with much joy"]

_ENDINGS = ["while it was raining", "and then laughed loudly", "before going back home",
            "because of the cold weather", "without saying a single word", "as the sun went down",
            "and everybody cheered", "although nobody knew why"]

#: espeak-ng variants, one per speaker (cycled beyond 12): the voices of an espeak-ng-only corpus.
_VARIANTS = ["m1", "f1", "m2", "f2", "m3", "f3", "m4", "f4", "m5", "f5", "m6", "m7"]

#: The synthesisers a corpus speaks with by default (gdpnet.voices).
ENGINES = ("espeak-ng", "festival", "flite")

#: The corpus's voices, one per speaker (cycled beyond 12), as (engine, voice; espeak-ng's
#: voice is its variant). With the default 12 speakers the 8 training speakers are 3
#: espeak-ng, 2 festival (the HTS voice slt, the diphone voice kal) and 3 flite voices (awb,
#: slt, rms); validation espeak-ng f2 and festival ked; test espeak-ng m3 and flite kal16.
#: Engines left out of ``engines`` drop their voices from the cycle.
VOICES = [("espeak-ng", "m1"), ("festival", "cmu_us_slt_arctic_hts"), ("flite", "awb"), ("espeak-ng", "f1"),
          ("festival", "kal_diphone"), ("flite", "slt"), ("espeak-ng", "m2"), ("flite", "rms"),
          ("espeak-ng", "f2"), ("festival", "ked_diphone"), ("espeak-ng", "m3"), ("flite", "kal16")]


def corpus_voices(engines: Sequence[str] = ENGINES, language: str = "en") -> list:
    """The (engine, voice) cycle of a corpus speaking ``language`` with ``engines`` (festival
    and flite speak English only); espeak-ng alone gives its 12 variants. ValueError for an
    unknown engine; SpeechUnavailable for an engine this machine lacks."""
    from . import voices

    engines = tuple(dict.fromkeys(engines))
    for e in engines:
        if e not in ENGINES:
            raise ValueError(f"unknown speech engine '{e}' (known: {', '.join(ENGINES)})")
        if e != "espeak-ng" and not voices.available(e):
            raise SpeechUnavailable(f"{e} is not installed: install it with 'bash scripts/setup.sh', or leave it "
                                    f"out ('--engines espeak-ng')")
    if language != "en":
        engines = tuple(e for e in engines if e == "espeak-ng")
    if not engines:
        raise ValueError(f"no engine speaks '{language}': festival and flite speak English only; add espeak-ng")
    if engines == ("espeak-ng",):
        return [("espeak-ng", v) for v in _VARIANTS]
    return [v for v in VOICES if v[0] in engines]


def _voice_label(engine: str, voice: str) -> str:
    """A speaker name's voice part: the espeak-ng variant, else engine and voice ("festival-kal")."""
    if engine == "espeak-ng":
        return voice
    return f"{engine}-{voice.replace('cmu_us_', '').replace('_arctic_hts', '-hts').replace('_diphone', '')}"

#: Cross-language test set: sentences per language, spoken by the test speakers' identities
#: (their espeak-ng variant on that language's voice). The model never hears these languages
#: in training.
CROSS_LANGUAGES = {
    "de": ["Guten Morgen, wir fahren heute mit dem Zug nach Berlin.",
           "Die kleine Katze schläft gern auf dem warmen Sofa.",
           "Mein Bruder kauft frisches Brot beim Bäcker um die Ecke.",
           "Im Sommer schwimmen wir oft im großen blauen See."],
    "fr": ["Le petit garçon mange une pomme rouge dans le jardin.",
           "Nous partons demain matin pour visiter la vieille ville.",
           "Ma grand-mère prépare une soupe chaude tous les dimanches.",
           "Le musicien joue du piano pendant toute la soirée."],
    "es": ["Mi madre compra pan fresco cada mañana en el mercado.",
           "Los niños juegan al fútbol en el parque después de clase.",
           "El viejo pescador vuelve al puerto con su barca azul.",
           "Mañana vamos a visitar a nuestros abuelos en el pueblo."],
}

_PARTS = (_SUBJECTS, _VERBS, _OBJECTS, _PLACES, _ENDINGS)

#: The template mesh written beside the corpus files (when faces are given).
TEMPLATE_MESH = "template.ply"

#: Sentence length range (seconds), as VOCASET's: longer or shorter readings are re-read faster or slower.
MIN_SECONDS, MAX_SECONDS = 3.0, 5.0


class SpeechUnavailable(RuntimeError):
    """This build of the native module has no speech synthesiser (the portable module)."""


def synthesize(text: str, **voice) -> dict:
    """gdpnet.synthesize; SpeechUnavailable when the build has no speech synthesiser."""
    from . import _native as nat

    try:
        return nat.synthesize(text, **voice)
    except RuntimeError as exc:
        if "no speech synthesiser" in str(exc):
            raise SpeechUnavailable(str(exc)) from exc
        raise


def make_sentence(rng: np.random.Generator, pick: Optional[list] = None) -> str:
    """A random sentence from the word lists, or the one whose parts are ``pick`` (indices)."""
    words = [part[i] if pick else rng.choice(part) for part, i in zip(_PARTS, pick or [0] * len(_PARTS))]
    s = " ".join(words) + "."
    return s[0].upper() + s[1:]


def _sentence_pool(rng, count: int, exclude: set, cover: bool = False) -> list[str]:
    """``count`` distinct sentences not in ``exclude``. With ``cover``, the first ones go
    through every entry of every word list (in a seeded order), so that 15 or more
    sentences use every word and thus every English phoneme."""
    out, seen = [], set(exclude)
    perms = [rng.permutation(len(part)) for part in _PARTS]
    rounds = max(len(part) for part in _PARTS) if cover else 0
    for k in range(count * 50):
        if len(out) == count:
            break
        s = make_sentence(rng, [int(pm[k % len(pm)]) for pm in perms] if k < rounds else None)
        if s not in seen:
            seen.add(s)
            out.append(s)
    if len(out) < count:
        raise ValueError(f"could not generate {count} distinct sentences")
    return out


def speak(text: str, path: str, phonemes_path: Optional[str] = None, **voice) -> dict:
    """Synthesises ``text`` (espeak-ng, ``voice`` as gdpnet.synthesize takes) into a 16-bit
    mono WAV at ``path``; with ``phonemes_path``, also writes the phoneme timing there
    (JSON, gdpnet.phonemes.write_phonemes). Returns {'seconds', 'sample_rate', 'phonemes'}."""
    import wave

    from . import phonemes

    if phonemes_path is not None:
        folder = os.path.dirname(os.path.abspath(phonemes_path))
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"{phonemes_path}: folder {folder} does not exist")
        if os.path.abspath(phonemes_path) == os.path.abspath(path):
            raise ValueError(f"the phoneme file and the WAV file are the same file ({path})")
    utt = synthesize(text, **voice)
    x = np.clip(np.asarray(utt["samples"], np.float64), -1.0, 1.0)
    if x.size == 0:
        raise ValueError(f"espeak-ng produced no audio for {text!r}")
    with atomic.open_atomic(path, "wb") as f, wave.open(f, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(utt["sample_rate"]))
        w.writeframes((np.round(x * 32767)).astype("<i2").tobytes())
    if phonemes_path is not None:
        phonemes.write_phonemes(phonemes_path, utt, text=text)
    return {"seconds": x.size / utt["sample_rate"], "sample_rate": int(utt["sample_rate"]),
            "phonemes": len(utt["phonemes"])}


def _identity_shape(template: np.ndarray, rng: np.random.Generator, mouth_centre: np.ndarray) -> np.ndarray:
    """A smooth deformation: anisotropic scale plus a few Gaussian bumps (3-5 mm), kept
    small at the mouth so the rig's loop stays open."""
    v = template.astype(np.float64)
    centre = v.mean(0)
    scale = 1.0 + rng.uniform(-0.04, 0.04, 3)
    out = centre + (v - centre) * scale
    extent = np.ptp(v, 0).max()
    for _ in range(5):
        c = v[rng.integers(len(v))]
        width = rng.uniform(0.15, 0.3) * extent
        amp = rng.uniform(0.003, 0.005) * rng.choice([-1, 1])
        normal_dir = (c - centre) / (np.linalg.norm(c - centre) + 1e-9)
        w = np.exp(-np.sum((v - c) ** 2, 1) / (2 * width ** 2))
        w *= 1 - np.exp(-np.sum((v - mouth_centre) ** 2, 1) / (2 * (0.03 * extent / 0.23) ** 2))
        out += amp * w[:, None] * normal_dir[None, :]
    return out.astype(np.float32)


def speak_with(text: str, voice: dict) -> dict:
    """``text`` spoken by a corpus voice: {'engine': 'espeak-ng', 'language', 'variant',
    'rate_wpm', 'pitch'} (gdpnet.synthesize) or {'engine': 'festival' | 'flite', 'voice',
    'rate', 'pitch'} (gdpnet.voices.synthesize: rate and pitch as factors)."""
    engine = voice.get("engine", "espeak-ng")
    if engine == "espeak-ng":
        return synthesize(text, **{k: v for k, v in voice.items() if k != "engine"})
    from . import voices

    return voices.synthesize(text, engine, voice["voice"], rate=voice["rate"], pitch=voice["pitch"])


def _at_rate(voice: dict, factor: float) -> dict:
    """``voice`` speaking ``factor`` times faster."""
    if voice.get("engine", "espeak-ng") == "espeak-ng":
        return dict(voice, rate_wpm=int(np.clip(np.ceil(voice["rate_wpm"] * factor), 80, 450)))
    return dict(voice, rate=round(float(np.clip(voice["rate"] * factor, 0.5, 2.0)), 4))


def _speech_seconds(utt: dict) -> float:
    """An utterance's speech: its length (before the vocal-tract scaling) without the silences
    and pauses its delivery added."""
    d = utt["delivery"]
    return len(utt["samples"]) / utt["sample_rate"] * d["formant_scale"] - d["lead_s"] - d["trail_s"] - sum(d["pauses_s"])


def _speak_sentence(text: str, voice: dict, seed: Sequence[int], how: delivery.Delivery,
                    cache: Optional[dict] = None) -> dict:
    """One sentence read by ``voice`` and delivered as ``how`` says (gdpnet.delivery, drawn
    from numpy's generator seeded with ``seed``); its speech (without the added silences)
    kept 3-5 s as VOCASET's sentences: a sentence read faster or slower than that is read
    again at the rate that fits. ``cache``: phrase -> utterance already spoken by ``voice``."""
    cache = cache or {}

    def spoken(phrase):  # at the voice's own rate: the batch's utterance where there is one
        return cache[phrase] if phrase in cache else speak_with(phrase, voice)

    utt = delivery.render(text, spoken, np.random.default_rng(list(seed)), how)
    dur = _speech_seconds(utt)
    if not MIN_SECONDS <= dur <= MAX_SECONDS and text.count(" ") >= 6:
        target = min(max(dur, MIN_SECONDS + 0.2), MAX_SECONDS - 0.2)
        faster = _at_rate(voice, dur / target)
        utt = delivery.render(text, lambda phrase: speak_with(phrase, faster), np.random.default_rng(list(seed)), how)
    return utt


def _spoken_phrases(plan: list, how: delivery.Delivery, seed: Sequence[int]) -> dict:
    """{plan index: {phrase: utterance}} for the plan's festival and flite voices, each voice's
    phrases spoken in one batch (gdpnet.voices.synthesize_many: festival loads a voice once
    per batch, not once per phrase); espeak-ng speaks each phrase when it is needed."""
    from . import voices

    wanted: dict = {}
    for i, (_, _, text, voice, _, _) in enumerate(plan):
        if voice.get("engine", "espeak-ng") != "espeak-ng":
            key = json.dumps(voice, sort_keys=True)
            for phrase in delivery.phrases(text, np.random.default_rng([*seed, i]), how):
                wanted.setdefault(key, {}).setdefault(phrase, []).append(i)
    out: dict = {}
    for key, phrases in wanted.items():
        voice = json.loads(key)
        texts = list(phrases)
        utts = voices.synthesize_many(texts, voice["engine"], voice["voice"], rate=voice["rate"],
                                      pitch=voice["pitch"], workers=2)
        for phrase, utt in zip(texts, utts):
            for i in phrases[phrase]:
                out.setdefault(i, {})[phrase] = utt
    return out


def _write_corpus(out_dir: str, plan: list, templates: dict, loop: list, fps: float, info: dict,
                  progress: Optional[Callable[[int, int], None]] = None, done: int = 0, total: int = 0,
                  how: delivery.Delivery = delivery.DRY, seed: Sequence[int] = (0,),
                  template: Optional[np.ndarray] = None, faces: Optional[np.ndarray] = None) -> dict:
    """Speaks and animates every (name, key, text, voice, gains, offset) of ``plan`` and
    writes VOCASET's file set plus corpus.json (``info`` completed with frames, lips, texts)
    and, with ``faces``, the template mesh ``template``/``faces`` as TEMPLATE_MESH.
    Sentence i's delivery is drawn from numpy's generator seeded with (*seed, i).
    Every file is first written under a temporary name; the old corpus is replaced only
    once all are complete (``_commit_corpus``)."""
    from . import _native as nat
    from . import voices

    os.makedirs(out_dir, exist_ok=True)
    # First pass: audio and tracks (frame counts), then data_verts.npy written frame by frame.
    rendered, frames_total, deliveries = [], 0, {}
    spoken = _spoken_phrases(plan, how, seed)
    for i, (name, key, text, voice, gains, offset) in enumerate(plan):
        utt = _speak_sentence(text, voice, (*seed, i), how, spoken.get(i))
        deliveries.setdefault(name, {})[key] = dict(utt.pop("delivery"),
                                                    phonemes=[[p[0], p[1]] for p in utt["phonemes"]])
        dur = len(utt["samples"]) / utt["sample_rate"]
        track = nat.articulation_track(utt["phonemes"], dur, fps, gains=list(gains), timing_offset_s=offset,
                                       stops_at_release=voices.stops_at_release(voice.get("engine", "espeak-ng")))
        rendered.append((name, key, text, utt, track))
        frames_total += len(track)
        done += 1
        if progress:
            progress(done, total)
    n = len(next(iter(templates.values())))
    with atomic.FileSet() as files:
        audio, index, texts, rigs, row = {}, {}, {}, {}, 0
        with files.part(os.path.join(out_dir, "data_verts.npy")) as tmp, open(tmp, "xb") as f:
            np.lib.format.write_array_header_1_0(
                f, {"descr": "<f4", "fortran_order": False, "shape": (frames_total, n, 3)})
            for name, key, text, utt, track in rendered:
                if name not in rigs:
                    rigs[name] = nat.MouthRig(templates[name], loop)
                moved = np.ascontiguousarray(rigs[name].animate(track, n), "<f4").reshape(len(track), n, 3)
                f.write(moved.tobytes())
                index.setdefault(name, {})[key] = {k: row + k for k in range(len(track))}
                audio.setdefault(name, {})[key] = {"audio": utt["samples"], "sample_rate": utt["sample_rate"]}
                texts.setdefault(name, {})[key] = text
                row += len(track)
                done += 1
                if progress:
                    progress(done, total)
        for fname, obj in (("templates.pkl", templates), ("raw_audio_fixed.pkl", audio),
                           ("subj_seq_to_idx.pkl", index)):
            with files.part(os.path.join(out_dir, fname)) as tmp, open(tmp, "xb") as f:
                pickle.dump(obj, f, protocol=2)
        if faces is not None:
            with files.part(os.path.join(out_dir, TEMPLATE_MESH)) as tmp:
                nat.write_mesh(tmp, template, np.ascontiguousarray(faces, np.int32))
        first = next(iter(rigs.values()))
        info = dict(info, num_vertices=n, frames=int(frames_total),
                    lip_vertices=sorted(set(int(i) for i in first.lip_region)), mouth_loop=loop, texts=texts,
                    delivery=delivery.describe(how), deliveries=deliveries)
        _commit_corpus(out_dir, files, info)
    return info


#: What corpus.json holds while a corpus's files are being replaced (``_commit_corpus``):
#: no "split", so readers refuse the folder until a run of synth completes it.
INCOMPLETE = {"format": "gdpnet-synthetic-corpus", "incomplete": True,
              "note": "synth was stopped while replacing this corpus's files: run synth again"}


def _commit_corpus(out_dir: str, files: "atomic.FileSet", info: dict) -> None:
    """Puts a corpus's complete new files in place: corpus.json becomes ``INCOMPLETE``,
    the files are renamed over the old ones, and corpus.json (``info``) is written last.
    At every instant the folder holds the previous corpus, or a corpus.json saying it is
    incomplete, or the complete new corpus (docs/reliability.md)."""
    cpath = os.path.join(out_dir, "corpus.json")
    atomic.write_json(cpath, INCOMPLETE, indent=1)
    files.commit()
    atomic.write_json(cpath, info, indent=1, ensure_ascii=False)


def generate(template: np.ndarray, mouth_loop, out_dir: str, *, subjects: int = 12, sentences: int = 40,
             seed: int = 0, fps: float = 60.0, language: str = "en", cross_language: bool = True,
             faces: Optional[np.ndarray] = None, how: delivery.Delivery = delivery.Delivery(),
             engines: Sequence[str] = ENGINES,
             progress: Optional[Callable[[int, int], None]] = None) -> dict:
    """Writes the corpus to ``out_dir`` and returns the corpus.json content.

    With ``cross_language``, ``out_dir/cross_language`` receives a second corpus in the
    same format: the test speakers (same identity shapes, variants and styles) reading
    ``CROSS_LANGUAGES`` sentences in German, French and Spanish, all in its "test" split;
    its corpus.json has "language": "cross" and a per-sentence "languages" map.

    With ``faces`` (the template's triangles), ``out_dir/template.ply`` holds the template
    mesh: the topology the geometry autoencoder (MGCN) and the heat maps need.

    ``how``: the delivery of every sentence (gdpnet.delivery: silence before and after,
    pauses, breaths, room tone, vocal-tract length, microphone, room); delivery.DRY reads
    each sentence as the synthesiser does, from its first sample to its last.

    ``engines``: the synthesisers the speakers' voices come from (``VOICES``,
    ``corpus_voices``); the cross-language test set is spoken by espeak-ng (the test
    speakers' espeak-ng variant) whatever their English voice."""
    if subjects < 3:
        raise ValueError("subjects must be at least 3 (train, validation, test)")
    if sentences < 1:
        raise ValueError("sentences must be at least 1")
    template = np.ascontiguousarray(template, np.float32)
    loop = [int(i) for i in mouth_loop]
    rng = np.random.default_rng(seed)
    n_val = n_test = max(1, subjects // 6)
    n_train = subjects - n_val - n_test
    cycle = corpus_voices(engines, language)
    names = [f"Synth_{i:02d}_{_voice_label(*cycle[i % len(cycle)])}" for i in range(subjects)]
    roles = ["train"] * n_train + ["val"] * n_val + ["test"] * n_test
    half = max(1, sentences // 2)
    train_texts = _sentence_pool(rng, sentences, set(), cover=True)
    held_texts = _sentence_pool(rng, sentences - half + 1, set(train_texts))  # disjoint from training
    mouth_centre = template[loop].mean(0)
    speakers, templates, plan, cross_plan = [], {}, [], []
    for si, name in enumerate(names):
        rate_wpm, pitch = int(rng.integers(145, 185)), int(rng.integers(30, 71))
        espeak = dict(language=language, variant=_VARIANTS[si % len(_VARIANTS)], rate_wpm=rate_wpm, pitch=pitch)
        engine, which = cycle[si % len(cycle)]
        if engine == "espeak-ng":
            voice = dict(espeak, variant=which)
        else:  # the same draws as factors: rate 0.88-1.12, pitch 0.8-1.2
            voice = dict(engine=engine, voice=which, rate=round(rate_wpm / 165.0, 4),
                         pitch=round(0.8 + 0.4 * (pitch - 30) / 40.0, 4))
        gains = np.clip(rng.normal(1.0, 0.12, 6), 0.7, 1.3).astype(np.float32)
        offset = float(rng.uniform(-0.015, 0.015))
        templates[name] = _identity_shape(template, rng, mouth_centre)
        speakers.append(dict(name=name, role=roles[si], voice=voice, gains=gains.tolist(), timing_offset_s=offset))
        if roles[si] == "train":
            ids, pool = list(range(1, sentences + 1)), train_texts
        else:  # VOCASET: validation and test subjects read sentences 21-40
            ids, pool = list(range(half + 1, sentences + 1)) or [1], held_texts
        for k, sid in enumerate(ids):
            plan.append((name, vocaset.sentence_key(sid), pool[k % len(pool)], voice, gains, offset))
        if roles[si] == "test":
            sid = 0
            for lang, lines in CROSS_LANGUAGES.items():
                for text in lines:
                    sid += 1
                    cross = dict(voice, language=lang) if engine == "espeak-ng" else dict(espeak, language=lang)
                    cross_plan.append((name, vocaset.sentence_key(sid), text, cross, gains, offset))
    split = {r: [s["name"] for s in speakers if s["role"] == r] for r in ("train", "val", "test")}
    total = 2 * (len(plan) + (len(cross_plan) if cross_language else 0))
    base = {"format": "gdpnet-synthetic-corpus", "version": 1, "seed": seed, "fps": fps}
    info = _write_corpus(out_dir, plan, templates, loop, fps,
                         dict(base, language=language, split=split, speakers=speakers), progress, 0, total,
                         how=how, seed=(seed, 0), template=template, faces=faces)
    if cross_language:
        test_names = split["test"]
        langs = {name: {key: voice["language"] for n2, key, _, voice, _, _ in cross_plan if n2 == name}
                 for name in test_names}
        _write_corpus(os.path.join(out_dir, "cross_language"), cross_plan,
                      {n: templates[n] for n in test_names}, loop, fps,
                      dict(base, language="cross", languages=langs,
                           split={"train": [], "val": [], "test": test_names},
                           speakers=[s for s in speakers if s["role"] == "test"]),
                      progress, 2 * len(plan), total, how=how, seed=(seed, 1))
    return info
