"""The paper's ablation (Table 1) and per-speaker comparison (Table 2) on a VOCASET-format folder.

    python3 -m gdpnet ablation --data DIR --out REPORT_DIR [--variants abcdef] [--epochs 50]
                               [--seeds 0,1,2] [--lips FLAME_masks.json]

Every variant is trained on the training split with the same data, geometry latents and
seeds, validated each epoch on the validation split, then evaluated on the validation and
test speakers (clean and with the noise column, see gdpnet.experiment), and on
``DIR/cross_language`` when it exists (trained on English voices, tested on others).
The reference "template plus mean displacement" (the training frames' mean displacement
added to each speaker's template) is evaluated alongside.

Written to REPORT_DIR: table1.md/json (validation and test error, training time per
variant), table2.md/json (per-speaker validation and test error, mean, noise column,
cross-language row), curves.png (training and validation loss per epoch), heatmap.png
(per-vertex mean test error of the last variant on the mesh, front view), runs.json
(every run's history and figures), and the trained models under models/.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import replace
from typing import Callable, Dict, List, Optional

import numpy as np

from . import _native as nat
from . import atomic, console, frontends, geometry, training, vocaset
from . import experiment as ex
from .experiment import evaluate_baseline, mean_displacement_baseline  # noqa: F401  (ablation's names)

#: The ablation's front end: features computed from the corpus's audio.
FRONT_END = frontends.NATIVE

COMPONENTS = {  # variant -> (HSIC, Huber, dense, attention), the paper's Table 1 columns
    "a": (False, False, False, False), "b": (True, False, False, False), "c": (False, True, False, False),
    "d": (True, False, True, False), "e": (True, False, False, True), "f": (True, False, True, True),
}


_say = console.say


def per_vertex_error(model, ds: vocaset.VocaSet, split: str, style=ex.MEAN_STYLE) -> np.ndarray:
    """Mean Euclidean error per vertex (mm) over a split's frames."""
    source = ex.feature_source(ds, ex.model_front_end(model))
    acc, frames = np.zeros(ds.num_vertices), 0
    style = ex.resolve_style(model, style)
    for subj, sent in ds.available(split):
        gt = ds.sentence_vertices(subj, sent)
        feats = ds.sentence_features(subj, sent, **source)
        f = min(len(gt), len(feats))
        pred = model.predict(feats[:f], ds.templates[subj], style=style)
        acc += np.linalg.norm(pred - gt[:f], axis=2).sum(0)
        frames += f
    return 1e3 * acc / frames


def base_spec(args) -> training.TrainSpec:
    """What every run of the ablation shares: the arguments but variant and seed."""
    return training.TrainSpec(epochs=args.epochs, threads=args.threads, learning_rate=args.learning_rate or None,
                              lambda1=args.lambda1, feature_type=FRONT_END.name, augment_probability=args.augment,
                              augment_copies=args.augment_copies, absolute_eps=args.absolute_eps)


def variant_spec(base: training.TrainSpec, variant: str, seed: int, constraint: Optional[str]) -> training.TrainSpec:
    """The run of ``variant`` with ``seed``. ``constraint`` replaces the normalised HSIC of
    the HSIC variants (b, d, e, f) only: the variants without HSIC keep theirs, so that the
    table still compares the components."""
    hsic = training.variant_constraint(variant) in training.HSIC_CONSTRAINTS
    return replace(base, variant=variant, seed=seed, constraint=constraint if hsic else None)


def train_variant(train_spec: training.TrainSpec, ds: vocaset.VocaSet, train: dict, val: Optional[dict],
                  progress: Optional[Callable[[dict], None]] = None) -> training.TrainResult:
    """Trains one run on the shared arrays (features, augmented windows and latents
    already in ``train``)."""
    return training.run_training(train_spec, train, ds.train_subjects, validation=val, fps=ex.corpus_fps(ds),
                                 progress=progress)


def _fmt(values: List[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.3f}"
    return f"{np.mean(values):.3f} ± {np.std(values):.3f}"


def write_tables(out_dir: str, runs: List[dict], baseline: dict, variants: str) -> None:
    by_variant: Dict[str, List[dict]] = {}
    for r in runs:
        by_variant.setdefault(r["variant"], []).append(r)
    seeds = sorted({r["seed"] for r in runs})
    # Table 1
    t1 = []
    lines = ["| variant | HSIC | Huber | dense | attention | val error (mm) | test error (mm) | "
             "test LVE (mm) | training time (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for v in variants:
        rs = by_variant[v]
        row = {"variant": v, "components": dict(zip(("hsic", "huber", "dense", "attention"), COMPONENTS[v])),
               "constraint": rs[0]["constraint"], "seeds": [r["seed"] for r in rs],
               "val_mve_mm": [r["val"]["mean"]["mve_mm"] for r in rs],
               "test_mve_mm": [r["test"]["mean"]["mve_mm"] for r in rs],
               "test_lve_mm": [r["test"]["mean"]["lve_mm"] for r in rs],
               "train_s": [r["train_s"] for r in rs]}
        t1.append(row)
        marks = ["✓" if c else "" for c in COMPONENTS[v]]
        lines.append(f"| ({v}) | " + " | ".join(marks) + f" | {_fmt(row['val_mve_mm'])} | {_fmt(row['test_mve_mm'])} | "
                     f"{_fmt(row['test_lve_mm'])} | {_fmt(row['train_s'])} |")
    lines.append(f"| template + mean displacement | | | | | {baseline['val']['mean']['mve_mm']:.3f} | "
                 f"{baseline['test']['mean']['mve_mm']:.3f} | {baseline['test']['mean']['lve_mm']:.3f} | |")
    note = f"\nMean vertex error in mm; seeds {seeds} (mean ± std over seeds where several)."
    atomic.write_text(os.path.join(out_dir, "table1.md"),
                      "# Table 1: ablation\n\n" + "\n".join(lines) + "\n" + note + "\n")
    atomic.write_json(os.path.join(out_dir, "table1.json"), {"rows": t1, "baseline": baseline}, indent=1)
    # Table 2
    first = by_variant[variants[0]][0]
    val_spk, test_spk = list(first["val"]["speakers"]), list(first["test"]["speakers"])
    has_cross = "cross" in first
    head = (["variant"] + [f"val {s}" for s in val_spk] + ["val mean"] + [f"test {s}" for s in test_spk]
            + ["test mean", "test noise"] + (["cross-language"] if has_cross else []))
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    t2 = []
    for v in variants:
        rs = by_variant[v]
        cells = {}
        for s in val_spk:
            cells[f"val {s}"] = [r["val"]["speakers"][s]["mve_mm"] for r in rs]
        cells["val mean"] = [r["val"]["mean"]["mve_mm"] for r in rs]
        for s in test_spk:
            cells[f"test {s}"] = [r["test"]["speakers"][s]["mve_mm"] for r in rs]
        cells["test mean"] = [r["test"]["mean"]["mve_mm"] for r in rs]
        cells["test noise"] = [r["test"]["mean"].get("noise_mm", float("nan")) for r in rs]
        if has_cross:
            cells["cross-language"] = [r["cross"]["mean"]["mve_mm"] for r in rs]
        t2.append({"variant": v, **cells})
        lines.append(f"| ({v}) | " + " | ".join(_fmt(cells[h]) for h in head[1:]) + " |")
    atomic.write_text(os.path.join(out_dir, "table2.md"),
                      "# Table 2: per-speaker error (mm)\n\n" + "\n".join(lines) + "\n\nNoise column: mean of the "
                      "errors with Gaussian noise (10 dB SNR), natural noise (another speaker's sentence, 10 dB) and "
                      "impulse outliers (8/s at 0.8).\n")
    atomic.write_json(os.path.join(out_dir, "table2.json"), {"rows": t2}, indent=1)


def plot_curves(path: str, runs: List[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for r in runs:
        h = r["history"]
        ep = [e["epoch"] + 1 for e in h]
        label = f"({r['variant']}) seed {r['seed']}"
        axes[0].plot(ep, [e["loss"] for e in h], label=label)
        axes[1].plot(ep, [e["val_loss"] for e in h], label=label)
    for ax, title in zip(axes, ("training loss", "validation loss")):
        ax.set_yscale("log")
        ax.set_xlabel("epoch")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    with atomic.staged(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def plot_heatmap(path: str, vertices: np.ndarray, faces: np.ndarray, error_mm: np.ndarray, title: str) -> None:
    """Front view (x, y) of the faces that look towards the camera (+z), coloured by the
    per-vertex error, painter-sorted by depth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    v = np.asarray(vertices, np.float64)
    tri = v[faces]
    normal_z = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    keep = normal_z > 0
    order = np.argsort(tri[keep, :, 2].mean(1))
    polys = tri[keep][order][:, :, :2]
    colour = error_mm[faces[keep][order]].mean(1)
    fig, ax = plt.subplots(figsize=(5, 6))
    pc = PolyCollection(polys, array=colour, cmap="inferno", edgecolors="face", linewidths=0.2)
    pc.set_clim(0, max(np.percentile(error_mm, 99.5), 1e-6))
    ax.add_collection(pc)
    ax.set_xlim(polys[..., 0].min(), polys[..., 0].max())
    ax.set_ylim(polys[..., 1].min(), polys[..., 1].max())
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title, fontsize=9)
    fig.colorbar(pc, ax=ax, fraction=0.04, label="mean vertex error (mm)")
    fig.tight_layout()
    with atomic.staged(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def run(args) -> int:
    if args.evaluate_only:
        return reevaluate(args)
    variants = "".join(dict.fromkeys(args.variants))
    for v in variants:
        if v not in COMPONENTS:
            raise ValueError(f"unknown variant '{v}' (expected letters a-f)")
    try:
        seeds = [int(s) for s in str(args.seeds).split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"--seeds '{args.seeds}': expected comma-separated integers, e.g. 0,1,2") from None
    if not seeds:
        raise ValueError("--seeds: no seed given")
    os.makedirs(os.path.join(args.out, "models"), exist_ok=True)
    ds = vocaset.VocaSet(args.data)
    lips = ex.lip_vertices(ds, args.lips)
    base = base_spec(args)
    t0 = time.perf_counter()
    train, tinfo = ex.load_split(ds, "train", FRONT_END)
    val, _ = ex.load_split(ds, "val", FRONT_END)
    _say(f"ablation: data loaded in {time.perf_counter() - t0:.1f} s ({len(train['features'])} training frames)")
    aug_s = 0.0
    if base.augments:
        aug_s = ex.add_augmentation(ds, train, tinfo, FRONT_END, args.augment, seed=seeds[0],
                                    copies=args.augment_copies, progress=ex.augmentation_progress)
        _say(f"ablation: noise augmentation (p = {args.augment}, {args.augment_copies} copies) in {aug_s:.1f} s")
    geo = {}
    if any(COMPONENTS[v][0] or COMPONENTS[v][1] for v in variants):
        t1 = time.perf_counter()
        train["rhat"], geo = geometry.latents_for(ds, train, os.path.join(args.out, "mgcn.safetensors"),
                                                  seed=seeds[0], progress=_say, mesh=args.mesh,
                                                  threads=args.threads)
        geo["seconds"] = time.perf_counter() - t1
        _say(f"ablation: geometry latents in {geo['seconds']:.1f} s")
    mean_disp = mean_displacement_baseline(ds)
    baseline = {split: evaluate_baseline(ds, split, mean_disp, lips) for split in ("val", "test")}
    cross = _cross_set(args)
    runs = []
    for v in variants:
        for seed in seeds:
            def progress(p, v=v, seed=seed):
                if p.get("epoch_end"):
                    _say(f"ablation ({v}) seed {seed}: epoch {p['epoch'] + 1}/{p['epochs']} loss {p['loss']:.3e} "
                         f"val {p['val_loss']:.3e} {p['seconds']:.0f} s")

            result = train_variant(variant_spec(base, v, seed, args.constraint), ds, train, val, progress)
            model, secs = result.model, result.initialize_s + result.run_s
            cname, history = result.train_config.constraint.name, result.history
            path = os.path.join(args.out, "models", f"variant_{v}_seed{seed}.safetensors")
            model.save(path)
            geo_s = geo.get("seconds", 0.0) if (COMPONENTS[v][0] or COMPONENTS[v][1]) else 0.0
            r = {"variant": v, "seed": seed, "constraint": cname, "lambda1": args.lambda1,
                 "adam_eps_relative": not args.absolute_eps,
                 "train_s": secs + aug_s + geo_s, "gdpnet_train_s": secs, "history": history, "model": path}
            r.update(_evaluate_run(model, ds, cross, lips, args.noise))
            runs.append(r)
            _say(f"ablation ({v}) seed {seed}: val {r['val']['mean']['mve_mm']:.3f} mm, "
                 f"test {r['test']['mean']['mve_mm']:.3f} mm in {secs:.0f} s")
            atomic.write_json(os.path.join(args.out, "runs.json"),
                              {"runs": runs, "baseline": baseline, "geometry": geo}, indent=1)
    return _report(args, ds, runs, baseline)


def _evaluate_run(model, ds: vocaset.VocaSet, cross: Optional[vocaset.VocaSet], lips: np.ndarray,
                  noise: bool) -> dict:
    r = {"val": ex.evaluate(model, ds, "val", lips=lips, noise=noise),
         "test": ex.evaluate(model, ds, "test", lips=lips, noise=noise)}
    if cross is not None:
        r["cross"] = ex.evaluate(model, cross, "test", lips=lips)
    return r


def _cross_set(args) -> Optional[vocaset.VocaSet]:
    cross_dir = os.path.join(args.data, "cross_language")
    return vocaset.VocaSet(cross_dir) if os.path.isdir(cross_dir) else None


def reevaluate(args) -> int:
    """--evaluate-only: evaluates the models of an existing report again (after a change of
    the metrics) and rewrites its tables and figures; training histories and times are kept."""
    path = os.path.join(args.out, "runs.json")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no ablation report to evaluate again")
    with open(path) as f:
        saved = json.load(f)
    ds = vocaset.VocaSet(args.data)
    lips = ex.lip_vertices(ds, args.lips)
    cross = _cross_set(args)
    mean_disp = mean_displacement_baseline(ds)
    saved["baseline"] = {split: evaluate_baseline(ds, split, mean_disp, lips) for split in ("val", "test")}
    for r in saved["runs"]:
        r.update(_evaluate_run(nat.Model.load(r["model"]), ds, cross, lips, args.noise))
        _say(f"ablation ({r['variant']}) seed {r['seed']}: val {r['val']['mean']['mve_mm']:.3f} mm, "
             f"test {r['test']['mean']['mve_mm']:.3f} mm")
    atomic.write_json(path, saved, indent=1)
    return _report(args, ds, saved["runs"], saved["baseline"])


def _report(args, ds: vocaset.VocaSet, runs: List[dict], baseline: dict) -> int:
    variants = "".join(sorted({r["variant"] for r in runs}))
    write_tables(args.out, runs, baseline, variants)
    plot_curves(os.path.join(args.out, "curves.png"), runs)
    last = [r for r in runs if r["variant"] == variants[-1]][-1]  # the fullest variant, (f) when run
    err = per_vertex_error(nat.Model.load(last["model"]), ds, "test")
    tmpl = next(iter(ds.templates.values()))
    faces = _faces_for(ds, args)
    if faces is not None:
        plot_heatmap(os.path.join(args.out, "heatmap.png"), tmpl, faces, err,
                     f"variant ({last['variant']}): mean test error per vertex")
    print(open(os.path.join(args.out, "table1.md")).read())
    print(open(os.path.join(args.out, "table2.md")).read())
    print(f"ablation: report in {args.out}")
    return 0


def _faces_for(ds: vocaset.VocaSet, args) -> Optional[np.ndarray]:
    """The mesh's faces: --mesh, or the demo head's / FLAME sample's when the counts match."""
    if args.mesh:
        return nat.read_mesh(args.mesh)[1]
    beside = os.path.join(ds.root, "template.ply")  # written by gdpnet synth
    if os.path.isfile(beside):
        return nat.read_mesh(beside)[1]
    head = nat.demo_head()
    if len(head["vertices"]) == ds.num_vertices:
        return head["faces"]
    _say("ablation: no --mesh given for the heat map's faces; heatmap.png skipped")
    return None


def add_arguments(a) -> None:
    a.add_argument("--data", required=True, help="VOCASET-format folder")
    a.add_argument("--out", required=True, help="report folder")
    a.add_argument("--variants", default="abcdef")
    a.add_argument("--epochs", type=int, default=50)
    a.add_argument("--seeds", default="0", help="comma-separated seeds, e.g. 0,1,2")
    a.add_argument("--threads", type=int, default=0)
    a.add_argument("--learning-rate", type=float, default=0.0, help="0 = the paper's 1e-4")
    a.add_argument("--constraint", choices=["hsic", "nhsic", "huber"],
                   help="replace the normalised HSIC of variants b, d, e, f (e.g. hsic: the plain one)")
    a.add_argument("--lambda1", type=float, help="weight of the geometry constraint (default: the paper's 0.1)")
    a.add_argument("--lips", help="FLAME_masks.json: FLAME's lips mask for LVE")
    a.add_argument("--mesh", help="template mesh for the heat map's faces (default: demo head by vertex count)")
    a.add_argument("--no-noise", dest="noise", action="store_false", help="skip the noise column")
    a.add_argument("--evaluate-only", action="store_true",
                   help="evaluate the models of an existing report in --out again and rewrite its tables")
    a.add_argument("--absolute-eps", action="store_true",
                   help="Adam's eps absolute (1e-8, as docs/spec.md §4 writes it) instead of relative to the "
                        "data's scale (docs/design.md)")
    a.add_argument("--augment", type=float, default=0.5,
                   help="noise augmentation probability for every variant (gdpnet.augment; 0 = off)")
    a.add_argument("--augment-copies", type=int, default=ex.AUGMENT_COPIES,
                   help=f"degraded renderings of every training sentence (default {ex.AUGMENT_COPIES})")
