"""Training and evaluation on a VOCASET-format folder (VOCASET itself or gdpnet.synth's corpus).

    python3 -m gdpnet train --data DIR --out MODEL.safetensors --variant a..f [--epochs 50]
    python3 -m gdpnet eval --model MODEL --data DIR --split val|test [--json] [--noise]

Features: a front end of gdpnet.frontends. The native log-mel windows are computed from
``raw_audio_fixed.pkl`` at the corpus's frame rate (``--features native``, the default);
VOCASET's own DeepSpeech windows are read from ``processed_audio_deepspeech.pkl``
(``--features deepspeech``).

Metrics (docs/spec.md §7): mean vertex error = mean over frames and vertices of the
Euclidean distance, in mm; LVE = per frame the maximum over lip vertices of the squared
distance, averaged over frames (mm^2, and its square root in mm). Lip vertices: FLAME's
``lips`` mask when ``--lips`` names FLAME_masks.json, else the corpus's rig lip region.

Noise column (``--noise``): the error with features computed from degraded audio, averaged
over three degradations of every sentence: Gaussian white noise at 10 dB SNR, natural noise
(another speaker's sentence of the same split, looped, at 10 dB SNR) and impulse outliers
(8 per second at 0.8 of full scale). Seeds are fixed, so evaluations repeat exactly.

Reference ("template + mean displacement"): every frame predicted as its speaker's
template plus the training frames' mean displacement (``eval --baseline``, the ablation).
"""
from __future__ import annotations

import json
import os
import time
from typing import Callable, Dict, Optional, Sequence

import numpy as np

from . import _native as nat
from . import atomic, augment, bake, console, frontends, geometry, jsonfile, training, vocaset
from .bake import MEAN_STYLE, resolve_style

#: Degradations of the noise column, in order.
NOISES = ("gaussian", "natural", "outliers")
#: Degraded renderings per training sentence for noise augmentation (gdpnet.augment).
AUGMENT_COPIES = 1


def corpus_fps(ds: vocaset.VocaSet) -> float:
    """The corpus's frame rate (corpus.json's; VOCASET's 60 fps otherwise)."""
    return float(ds.corpus.get("fps", 60.0)) if ds.corpus else 60.0


def native_features(fps: float) -> Callable[[np.ndarray, int], np.ndarray]:
    """``(samples, rate) -> native windows at fps``."""
    return frontends.NATIVE.features_fn(fps)


def model_front_end(model) -> frontends.FrontEnd:
    """The front end of a model; ValueError for a feature type no front end has."""
    fe = frontends.for_model(model)
    if fe is None:
        raise ValueError(f"the model's feature type '{model.feature_type}' is not a known front end "
                         f"(known: {', '.join(frontends.FRONT_ENDS)})")
    return fe


def feature_source(ds: vocaset.VocaSet, front_end) -> dict:
    """How ``ds`` gives ``front_end``'s windows, as keyword arguments of
    VocaSet.sentence_features / build_split: computed from the raw audio at the corpus's
    frame rate, or read from the front end's file of precomputed windows."""
    fe = frontends.get(front_end)
    fps = corpus_fps(ds)
    fn = fe.features_fn(fps)
    if fn is not None:
        return {"features_fn": fn}
    if fe.corpus_file is None:
        raise ValueError(f"the '{fe.name}' front end neither computes features from audio nor reads "
                         "them from a corpus file")
    if fe.fps is not None and fe.fps != fps:
        raise ValueError(f"{ds.root}: the corpus is at {fps:g} fps but {fe.corpus_file} holds "
                         f"'{fe.name}' windows at {fe.fps:g} fps")
    return {"features_fn": None, "windows_file": fe.corpus_file}


def load_split(ds: vocaset.VocaSet, split: str, features=None, cache_dir: Optional[str] = None):
    """(data dict, info) of one split with a front end's features (name, alias or
    FrontEnd; default: gdpnet.frontends.DEFAULT)."""
    fe = frontends.get(frontends.DEFAULT if features is None else features)
    data, info = ds.build_split(split, **feature_source(ds, fe), cache_dir=cache_dir, return_info=True)
    if data["features"].shape[2] != fe.dim:
        raise ValueError(f"{ds.root}: the {split} split's windows have {data['features'].shape[2]} features "
                         f"per row, the '{fe.name}' front end {fe.dim}")
    return data, info


def lip_vertices(ds: vocaset.VocaSet, lips_path: Optional[str] = None) -> np.ndarray:
    """FLAME's lips mask (from FLAME_masks.json / .pkl) or the corpus's rig lip region."""
    if lips_path:
        if lips_path.endswith(".json"):
            masks = jsonfile.read_json(lips_path, "a JSON file of masks")
        else:
            masks = vocaset.safe_load_pickle(lips_path)
        if not isinstance(masks, dict) or "lips" not in masks:
            raise ValueError(f"{lips_path}: no 'lips' mask (expected an object of vertex index lists)")
        try:
            lips = np.unique(np.asarray(masks["lips"], np.int64))
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{lips_path}: the 'lips' mask is not a list of vertex indices ({exc})") from None
    elif ds.corpus and ds.corpus.get("lip_vertices"):
        lips = np.asarray(ds.corpus["lip_vertices"], np.int64)
    else:
        raise ValueError(f"{ds.root}: no lip vertices known: pass --lips FLAME_masks.json")
    if lips.size == 0 or lips.min() < 0 or lips.max() >= ds.num_vertices:
        where = lips_path or os.path.join(ds.root, "corpus.json")
        raise ValueError(f"{where}: lip vertex indices do not fit a mesh of {ds.num_vertices} vertices")
    return lips


def augmentation_progress(done: int, total: int) -> None:
    """The commands' progress line of the noise augmentation."""
    console.progress(f"train: noise augmentation {done}/{total} renderings", end=done == total)


def add_augmentation(ds: vocaset.VocaSet, train: dict, info: dict, features, probability: float,
                     seed: int = 0, copies: int = 1,
                     progress: Optional[Callable[[int, int], None]] = None) -> float:
    """Adds ``features_augmented`` (gdpnet.augment; ``copies`` degraded renderings per
    sentence) to ``train``; returns the seconds spent.
    Nothing is added when ``probability`` is 0 or the front end ``features`` cannot
    compute windows from the degraded audio. The caller sets the trainer's probability."""
    fe = frontends.get(features)
    if probability <= 0 or not fe.noise_augmentation:
        return 0.0
    t0 = time.perf_counter()
    train["features_augmented"] = augment.augmented_features(
        ds, info["sequences"], fe.features_fn(corpus_fps(ds)), augment.AugmentConfig(seed=seed, copies=copies),
        progress)
    return time.perf_counter() - t0


def _errors(pred: np.ndarray, gt: np.ndarray, lips: np.ndarray) -> tuple[float, float]:
    d = np.linalg.norm(pred - gt, axis=2)  # (F, N) metres
    return float(d.mean()), float((d[:, lips] ** 2).max(1).mean())


def evaluate(model, ds: vocaset.VocaSet, split: str, *, features=None, style=MEAN_STYLE,
             lips: Optional[np.ndarray] = None, noise: bool = False,
             progress: Optional[Callable[[int, int], None]] = None) -> dict:
    """Per-speaker and mean errors of ``model`` on a split (see the module docstring).
    ``features``: the front end (name, alias or FrontEnd; default: the model's).
    ``style``: as gdpnet.bake.resolve_style takes it; the default, the mean of the training
    identities, because an unseen speaker matches none of them (on the synthetic corpus's
    validation speakers it gave 0.056 mm where identity 0 gave 0.070)."""
    if model.num_vertices != ds.num_vertices:
        raise ValueError(f"the model has {model.num_vertices} vertices, the data {ds.num_vertices}")
    if lips is None:
        lips = lip_vertices(ds)
    fe = model_front_end(model) if features is None else frontends.get(features)
    source = feature_source(ds, fe)
    fn = source["features_fn"]
    style_name, style = str(style), resolve_style(model, style)
    if noise and not fe.computes_from_audio:
        raise ValueError(f"the noise column needs features computed from audio; the '{fe.name}' "
                         "front end cannot compute them")
    pairs = ds.available(split)
    if not pairs:
        raise ValueError(f"{ds.root}: no sentences in split '{split}'")
    sums: Dict[str, dict] = {}
    for k, (subj, sent) in enumerate(pairs):
        gt = ds.sentence_vertices(subj, sent)
        tmpl = ds.templates[subj]
        feats = ds.sentence_features(subj, sent, **source)
        f = min(len(gt), len(feats))
        pred = model.predict(feats[:f], tmpl, style=style)
        mve, lve = _errors(pred, gt[:f], lips)
        row = {"mve": mve, "lve": lve}
        if noise:
            audio = np.asarray(ds.raw_audio[subj][sent]["audio"], np.float32)
            rate = int(ds.raw_audio[subj][sent]["sample_rate"])
            other_subj, other_sent = natural_noise_source(pairs, k)
            other = np.asarray(ds.raw_audio[other_subj][other_sent]["audio"], np.float32)
            if len(pairs) == 1:
                other = other[::-1].copy()  # a single sentence: its reversal is the babble
            degraded = {
                "gaussian": nat.add_white_noise(audio, 10.0, seed=k),
                "natural": nat.mix_noise(audio, np.resize(other, len(audio)), 10.0),
                "outliers": nat.add_impulses(audio, rate, 8.0, 0.8, seed=k),
            }
            for name, x in degraded.items():
                fx = fn(x, rate)
                g = min(f, len(fx))
                row[f"mve_{name}"] = _errors(model.predict(fx[:g], tmpl, style=style), gt[:g], lips)[0]
        accumulate(sums, subj, row, f)
        if progress:
            progress(k + 1, len(pairs))
    return dict(summarise(sums), split=split, style=style_name, lip_vertices=int(len(lips)), sentences=len(pairs))


def natural_noise_source(pairs: Sequence[tuple], k: int) -> tuple:
    """The sentence whose speech is the natural noise of sentence ``k``: the next one in
    the split read by another speaker, else the next one (a one-speaker split)."""
    subject = pairs[k][0]
    for step in range(1, len(pairs)):
        cand = pairs[(k + step) % len(pairs)]
        if cand[0] != subject:
            return cand
    return pairs[(k + 1) % len(pairs)]


def accumulate(sums: Dict[str, dict], subject: str, row: Dict[str, float], frames: int) -> None:
    """Adds one sentence's per-frame means (``row``: mve, lve, mve_<noise>) to its
    speaker's frame-weighted sums."""
    acc = sums.setdefault(subject, {key: 0.0 for key in row} | {"frames": 0})
    for key, value in row.items():
        acc[key] += value * frames
    acc["frames"] += frames


def summarise(sums: Dict[str, dict]) -> dict:
    """{'speakers': per-speaker figures in mm, 'mean': their mean over speakers}."""
    speakers = {}
    for subj, acc in sums.items():
        n = acc["frames"]
        s = {"frames": n, "mve_mm": 1e3 * acc["mve"] / n, "lve_mm2": 1e6 * acc["lve"] / n}
        s["lve_mm"] = float(np.sqrt(s["lve_mm2"]))
        noises = [name for name in NOISES if f"mve_{name}" in acc]
        for name in noises:
            s[f"mve_{name}_mm"] = 1e3 * acc[f"mve_{name}"] / n
        if noises:
            s["noise_mm"] = float(np.mean([s[f"mve_{name}_mm"] for name in noises]))
        speakers[subj] = s
    mean = {key: float(np.mean([s[key] for s in speakers.values()]))
            for key in next(iter(speakers.values())) if key != "frames"}
    return {"speakers": speakers, "mean": mean}


def mean_displacement_baseline(ds: vocaset.VocaSet) -> np.ndarray:
    """Mean over the training split's frames of (vertices - the speaker's template): (N, 3)."""
    acc, frames = np.zeros((ds.num_vertices, 3), np.float64), 0
    for subj, sent in ds.available("train"):
        v = ds.sentence_vertices(subj, sent)
        acc += (np.asarray(v, np.float64) - ds.templates[subj]).sum(0)
        frames += len(v)
    if frames == 0:
        raise ValueError(f"{ds.root}: the training split has no frames")
    return (acc / frames).astype(np.float32)


def evaluate_baseline(ds: vocaset.VocaSet, split: str, mean_disp: np.ndarray, lips: np.ndarray) -> dict:
    """The reference: every frame predicted as its speaker's template + ``mean_disp``."""
    sums: Dict[str, dict] = {}
    for subj, sent in ds.available(split):
        gt = ds.sentence_vertices(subj, sent)
        mve, lve = _errors(np.broadcast_to(ds.templates[subj] + mean_disp, gt.shape), gt, lips)
        accumulate(sums, subj, {"mve": mve, "lve": lve}, len(gt))
    return summarise(sums)


# --- the train command ------------------------------------------------------------------

def add_train_arguments(t) -> None:
    t.add_argument("--data", required=True, help="VOCASET-format folder (VOCASET or gdpnet synth output)")
    t.add_argument("--out", required=True, help="model file to write (.safetensors)")
    t.add_argument("--variant", default="f", choices=list("abcdef"))
    t.add_argument("--constraint", choices=["none", "huber", "hsic", "nhsic"],
                   help="override the variant's geometry constraint")
    t.add_argument("--epochs", type=int, default=50)
    t.add_argument("--lambda1", type=float, help="weight of the geometry constraint (default: the paper's 0.1)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--threads", type=int, default=0, help="0 = all cores")
    t.add_argument("--learning-rate", type=float, default=0.0, help="0 = the paper's 1e-4")
    t.add_argument("--features", default=frontends.DEFAULT.alias, choices=frontends.aliases(),
                   help=f"speech front end (gdpnet.frontends; default {frontends.DEFAULT.alias})")
    t.add_argument("--cache", help="folder for a float32 cache of the split's vertices")
    t.add_argument("--checkpoint", help="write a resumable checkpoint here during training")
    t.add_argument("--resume", help="resume from this checkpoint")
    t.add_argument("--no-validation", action="store_true")
    t.add_argument("--mesh", help="mesh with the data's topology for the MGCN (default: DIR/template.ply)")
    t.add_argument("--mgcn", help="MGCN file: reused when it exists, else the trained one is saved there")
    t.add_argument("--mgcn-epochs", type=int, default=geometry.MGCN_EPOCHS,
                   help=f"MGCN training epochs (default {geometry.MGCN_EPOCHS})")
    t.add_argument("--report", help="write a JSON summary (history, times) here")
    t.add_argument("--absolute-eps", action="store_true",
                   help="Adam's eps absolute (1e-8, as docs/spec.md §4 writes it) instead of relative to the "
                        "data's scale")
    t.add_argument("--augment", type=float, default=0.5,
                   help="probability that a training pair sees a noisy copy of its audio (gdpnet.augment; "
                        "default 0.5, 0 = off)")
    t.add_argument("--lip-weight", type=float, default=1.0,
                   help="weight of the lip vertices' errors in the position and velocity losses (default 1: "
                        "every vertex alike, as the paper; the ready model uses 10, docs/evaluation.md)")
    t.add_argument("--lips", help="FLAME_masks.json (or .pkl) whose 'lips' mask --lip-weight applies to "
                                  "(default: the corpus's rig lip region)")
    t.add_argument("--augment-copies", type=int, default=AUGMENT_COPIES,
                   help=f"degraded renderings of every training sentence (default {AUGMENT_COPIES}; each "
                        "costs about 5 s and 210 MB at VOCASET size)")


def spec_from_args(args, front_end: frontends.FrontEnd, ds: Optional[vocaset.VocaSet] = None) -> training.TrainSpec:
    """The TrainSpec of the train command's arguments (``ds``: the data whose lip vertices
    --lip-weight applies to)."""
    options = {}
    weight = float(getattr(args, "lip_weight", 1.0))
    if not (np.isfinite(weight) and 0 < weight <= 1000):
        raise ValueError(f"--lip-weight must be in (0, 1000], got {weight}")
    if weight != 1.0 and not args.resume:
        if ds is None:
            raise ValueError("--lip-weight needs the data's lip vertices")
        options = dict(lip_weight=weight, lip_vertices=[int(i) for i in lip_vertices(ds, args.lips)])
    return training.TrainSpec(train_options=options,
        variant=args.variant, epochs=args.epochs, seed=args.seed, threads=args.threads,
        learning_rate=args.learning_rate or None, lambda1=args.lambda1, constraint=args.constraint,
        feature_type=front_end.name, augment_probability=args.augment, augment_copies=args.augment_copies,
        absolute_eps=args.absolute_eps, checkpoint=args.checkpoint, resume=args.resume)


def epoch_progress(epochs: int) -> Callable[[dict], None]:
    """The train command's progress line: epoch, step, loss, validation loss, seconds."""
    width = len(str(epochs))

    def progress(p):
        line = (f"train: epoch {p['epoch'] + 1:>{width}}/{p['epochs']} step {p['step']}/{p['steps_per_epoch']} "
                f"loss {p['loss']:.3e}")
        if p.get("val_loss") is not None and p["val_loss"] >= 0:
            line += f" val {p['val_loss']:.3e}"
        console.progress(line + f" {p['seconds']:.0f} s", end=bool(p.get("epoch_end")))

    return progress


def run_train(args) -> int:
    fe = frontends.get(args.features)
    ds = vocaset.VocaSet(args.data)
    t0 = time.perf_counter()
    train, tinfo = load_split(ds, "train", fe, args.cache)
    val = None
    if not args.no_validation and ds.split_sentences("val"):
        val, _ = load_split(ds, "val", fe, args.cache)
    load_s = time.perf_counter() - t0
    run_spec = spec_from_args(args, fe, ds)
    prepared = {"augment_s": 0.0, "geometry": {}}

    def prepare(tc: nat.TrainConfig) -> None:
        # A resumed run augments as its checkpoint says; a new one as asked.
        wanted = tc.augment_probability if args.resume else args.augment
        if wanted > 0 and not fe.noise_augmentation:
            console.say(f"train: noise augmentation needs features computed from audio; off for {fe.description}")
        elif wanted > 0:
            prepared["augment_s"] = add_augmentation(ds, train, tinfo, fe, wanted, seed=tc.seed,
                                                     copies=tc.augment_copies, progress=augmentation_progress)
        if tc.constraint != nat.Constraint.NONE:
            t_geo = time.perf_counter()
            train["rhat"], geo = geometry.latents_for(ds, train, args.mgcn, seed=tc.seed, mesh=args.mesh,
                                                      threads=args.threads, epochs=args.mgcn_epochs,
                                                      progress=console.say)
            geo["seconds"] = time.perf_counter() - t_geo
            prepared["geometry"] = geo

    result = training.run_training(run_spec, train, ds.train_subjects, validation=val, fps=corpus_fps(ds),
                                   prepare=prepare, progress=epoch_progress(args.epochs))
    result.model.save(args.out)
    tc, geo, augmented = result.train_config, prepared["geometry"], "features_augmented" in train
    summary = dict(model=args.out, variant=args.variant, constraint=tc.constraint.name, epochs=result.epochs,
                   completed=result.completed, frames=int(len(train["features"])), load_s=round(load_s, 2),
                   train_s=round(result.run_s, 2), augment_s=round(prepared["augment_s"], 2),
                   augment_probability=float(tc.augment_probability) if augmented else 0.0,
                   augment_copies=int(tc.augment_copies) if augmented else 0,
                   adam_eps_relative=bool(tc.adam_eps_relative), adam_eps_effective=result.effective_adam_eps,
                   geometry=geo, history=result.history)
    if args.report:
        atomic.write_json(args.report, summary, indent=1)
    print(f"{args.out}: variant {args.variant}, {result.epochs} epochs on {summary['frames']} frames "
          f"in {result.run_s:.1f} s (data {load_s:.1f} s"
          + (f", geometry latents {geo['seconds']:.1f} s" if geo else "") + ")")
    return 0


# --- the eval command -------------------------------------------------------------------

def add_eval_arguments(e) -> None:
    e.add_argument("--model", required=True)
    e.add_argument("--data", required=True)
    e.add_argument("--split", default="test", choices=["train", "val", "test"])
    e.add_argument("--style", default=MEAN_STYLE,
                   help="training identity (name or index) to condition on, or 'mean' (default: the mean "
                        "of the training identities)")
    e.add_argument("--lips", help="FLAME_masks.json or .pkl: use its 'lips' mask for LVE")
    e.add_argument("--noise", action="store_true", help="add the noise column (Gaussian, natural, outliers)")
    e.add_argument("--baseline", action="store_true",
                   help="also evaluate template + the training frames' mean displacement")
    e.add_argument("--json", action="store_true")


def run_eval(args) -> int:
    model = bake.load_model(args.model)
    ds = vocaset.VocaSet(args.data)
    fe = model_front_end(model)
    lips = lip_vertices(ds, args.lips)
    style = int(args.style) if args.style.isdigit() else args.style

    def progress(done, total):
        console.progress(f"eval: {done}/{total} sentences")

    res = evaluate(model, ds, args.split, features=fe, style=style, lips=lips, noise=args.noise,
                   progress=progress)
    console.end_line()
    res["model"] = args.model
    if args.baseline:
        res["baseline"] = evaluate_baseline(ds, args.split, mean_displacement_baseline(ds), lips)
    if args.json:
        print(json.dumps(res))
        return 0
    cols = ["mve_mm", "lve_mm"] + (["noise_mm"] if args.noise else [])
    print(f"{args.split} ({res['sentences']} sentences, style {res['style']}):")
    print("speaker".ljust(28) + "".join(c.rjust(10) for c in cols))
    for subj, s in list(res["speakers"].items()) + [("mean", res["mean"])]:
        print(subj.ljust(28) + "".join(f"{s[c]:10.3f}" for c in cols))
    if args.baseline:
        b = res["baseline"]["mean"]
        print("template + mean displacement".ljust(28) + f"{b['mve_mm']:10.3f}{b['lve_mm']:10.3f}")
    return 0
