"""``python3 -m gdpnet bench``: speed and memory figures of the native core.

Each figure is measured in a fresh child process so that its peak memory (the
process's high-water mark of resident memory, VmHWM) belongs to that figure alone.
Times are medians over --repeats runs after a warm-up; the retargeting solve (seconds
per call) is the median of 3 to 5 runs.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from . import frontends

#: The input of the measured models: the paper's (DeepSpeech windows).
FRONT_END = frontends.DEEPSPEECH


def _features(frames: int, seed: int = 0, rng: np.random.Generator | None = None) -> np.ndarray:
    """(frames, window, dim) standard normal windows of FRONT_END's shape."""
    rng = np.random.default_rng(seed) if rng is None else rng
    return rng.normal(0, 1, (frames, FRONT_END.window, FRONT_END.dim)).astype(np.float32)


def _peak_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _synthetic(frames: int, n: int, seed: int = 0):
    """Random but well-formed data of the paper's sizes (DeepSpeech windows, S=8, latent 64)."""
    rng = np.random.default_rng(seed)
    template = rng.normal(0, 0.1, (1, n, 3)).astype(np.float32)
    vertices = template + rng.normal(0, 1e-3, (frames, n, 3)).astype(np.float32)
    starts = np.zeros(frames, np.uint8)
    starts[::200] = 1
    return {
        "features": _features(frames, rng=rng),
        "vertices": vertices,
        "templates": template,
        "template_index": np.zeros(frames, np.int32),
        "identity": (np.arange(frames) // 200 % 8).astype(np.int32),
        "sequence_start": starts,
        "rhat": rng.normal(0, 1, (frames, 64)).astype(np.float32),
    }


def _trainer(data, n: int, threads: int, epochs: int = 1):
    from .training import make_configs
    from ._native import Trainer

    mc, tc = make_configs("f", num_vertices=n, epochs=epochs, threads=threads)
    t = Trainer(mc, tc, [f"id{i}" for i in range(8)])
    t.initialize(data)
    return t


def _child_infer(args) -> list[dict]:
    from .bake import mean_style

    n, frames = args.vertices, args.frames
    data = _synthetic(256, n)
    model = _trainer(data, n, args.threads).model()
    del data
    feats = _features(frames, seed=1)
    template = np.zeros((n, 3), np.float32)
    style = mean_style(model)
    model.predict(feats, template, style=style, threads=args.threads)  # warm-up
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        model.predict(feats, template, style=style, threads=args.threads)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    coeff_times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        model.predict_coefficients(feats, style=style, threads=args.threads)
        coeff_times.append(time.perf_counter() - t0)
    peak_600 = _peak_mib()
    # Ten minutes of audio at 60 fps through the coefficients path (what the basis bake
    # uses): no per-frame vertex buffer is formed, so memory stays small.
    long_feats = _features(36000, seed=3)
    t0 = time.perf_counter()
    long_coeffs = model.predict_coefficients(long_feats, style=style, threads=args.threads)
    long_s = time.perf_counter() - t0
    assert long_coeffs.shape == (36000, model.config.num_coeffs)
    return [
        {"name": "infer_coeffs_36000_frames_s", "value": round(long_s, 3), "unit": "s",
         "note": "10 min at 60 fps, coefficients only"},
        {"name": "infer_frames_per_s", "value": round(frames / med, 1), "unit": "frames/s",
         "frames": frames, "vertices": n},
        {"name": "infer_coeffs_frames_per_s", "value": round(frames / float(np.median(coeff_times)), 1),
         "unit": "frames/s", "frames": frames},
        {"name": "infer_peak_mib", "value": round(peak_600, 1), "unit": "MiB",
         "note": "process peak after the 600-frame benchmark"},
        {"name": "infer_coeffs_36000_peak_mib", "value": round(_peak_mib(), 1), "unit": "MiB",
         "note": "process peak after also predicting 36,000 frames of coefficients"},
    ]


def _child_train(args) -> list[dict]:
    n = args.vertices
    frames = 2048
    data = _synthetic(frames, n)
    t0 = time.perf_counter()
    trainer = _trainer(data, n, args.threads)
    init_s = time.perf_counter() - t0
    rng = np.random.default_rng(2)
    trainer.step(data, rng.integers(0, frames, 64))  # warm-up
    times = []
    for _ in range(args.repeats):
        idx = rng.integers(0, frames, 64)
        t0 = time.perf_counter()
        trainer.step(data, idx)
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    trainer.run(data)  # one whole epoch (32 steps) through the public training loop
    epoch_s = time.perf_counter() - t0
    step_ms = float(np.median(times)) * 1e3
    data_mib = sum(a.nbytes for a in data.values()) / 2**20
    return [
        {"name": "train_step_ms", "value": round(step_ms, 2), "unit": "ms", "variant": "f",
         "frames_per_step": 128, "vertices": n},
        {"name": "train_epoch_vocaset_est_s", "value": round(step_ms * 1280 / 1e3, 1), "unit": "s",
         "note": "1,280 steps of the measured median"},
        {"name": "train_run_epoch_s", "value": round(epoch_s, 3), "unit": "s", "steps": frames // 64},
        {"name": "train_init_s", "value": round(init_s, 3), "unit": "s", "frames": frames,
         "note": "feature statistics + PCA of the displacements + weight init"},
        {"name": "train_peak_mib", "value": round(_peak_mib(), 1), "unit": "MiB",
         "data_mib": round(data_mib, 1)},
    ]


def _child_vocaset_epoch(args) -> list[dict]:
    """One real epoch over a VOCASET-sized training set (82,000 frames x 5,023 vertices,
    4.9 GB of float32 vertices held in memory), PCA initialisation included."""
    n, frames = args.vertices, 82000
    rng = np.random.default_rng(4)
    template = rng.normal(0, 0.1, (1, n, 3)).astype(np.float32)
    vertices = np.empty((frames, n, 3), np.float32)
    motion = rng.normal(0, 1e-3, (64, n, 3)).astype(np.float32)  # 64 motion shapes, cycled
    for f0 in range(0, frames, 64):
        f1 = min(frames, f0 + 64)
        np.add(template, motion[: f1 - f0], out=vertices[f0:f1])
    starts = np.zeros(frames, np.uint8)
    starts[::300] = 1
    data = {
        "features": _features(frames, rng=rng),
        "vertices": vertices, "templates": template,
        "template_index": np.zeros(frames, np.int32),
        "identity": (np.arange(frames) // 300 % 8).astype(np.int32),
        "sequence_start": starts,
        "rhat": rng.normal(0, 1, (frames, 64)).astype(np.float32),
    }
    t0 = time.perf_counter()
    trainer = _trainer(data, n, args.threads)
    init_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    trainer.run(data)
    epoch_s = time.perf_counter() - t0
    return [
        {"name": "train_vocaset_init_s", "value": round(init_s, 2), "unit": "s", "frames": frames},
        {"name": "train_vocaset_epoch_s", "value": round(epoch_s, 2), "unit": "s",
         "steps": trainer.steps_per_epoch(frames)},
        {"name": "train_vocaset_peak_mib", "value": round(_peak_mib(), 1), "unit": "MiB",
         "data_mib": round(sum(a.nbytes for a in data.values()) / 2**20, 1)},
    ]


#: ARKit's 52 blendshapes with a plausible effect on the mouth measures (fractions of the
#: mouth width at weight 1, in the order of _native.MEASURE_NAMES: lip_gap, mouth_width,
#: protrusion, jaw_drop, upper_lip_raise, lower_lip_drop, corner_height,
#: corner_asymmetry, mouth_shift). Keys not listed (eyes, brows) do not move the mouth.
#: Many are correlated (funnel / pucker, the smile / stretch / dimple pairs, jawOpen /
#: lowerDown) and most come in left-right pairs, as on a real character.
_ARKIT_MOUTH = {
    "jawOpen": (0.30, -0.03, 0.0, 0.32, 0.0, 0.30, -0.05, 0, 0),
    "jawForward": (0.0, 0.0, 0.04, 0.02, 0.0, -0.01, 0.0, 0, 0),
    "jawLeft": (0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01, 0.08),
    "jawRight": (0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, -0.01, -0.08),
    "mouthClose": (-0.06, 0.0, 0.0, 0.0, -0.02, -0.04, 0.0, 0, 0),
    "mouthFunnel": (0.08, -0.15, 0.10, 0.0, 0.04, 0.04, 0.0, 0, 0),
    "mouthPucker": (0.0, -0.22, 0.12, 0.0, 0.0, 0.0, 0.01, 0, 0),
    "mouthLeft": (0.0, -0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.03, 0.12),
    "mouthRight": (0.0, -0.01, 0.0, 0.0, 0.0, 0.0, 0.0, -0.03, -0.12),
    "mouthSmileLeft": (0.01, 0.06, -0.01, 0.0, 0.01, 0.0, 0.05, 0.10, 0.03),
    "mouthSmileRight": (0.01, 0.06, -0.01, 0.0, 0.01, 0.0, 0.05, -0.10, -0.03),
    "mouthFrownLeft": (0.0, 0.01, 0.0, 0.0, 0.0, 0.01, -0.04, -0.08, 0.005),
    "mouthFrownRight": (0.0, 0.01, 0.0, 0.0, 0.0, 0.01, -0.04, 0.08, -0.005),
    "mouthDimpleLeft": (0.0, 0.03, -0.01, 0.0, 0.0, 0.0, 0.01, 0.02, 0.015),
    "mouthDimpleRight": (0.0, 0.03, -0.01, 0.0, 0.0, 0.0, 0.01, -0.02, -0.015),
    "mouthStretchLeft": (0.01, 0.07, -0.01, 0.0, 0.0, 0.01, -0.01, -0.02, 0.03),
    "mouthStretchRight": (0.01, 0.07, -0.01, 0.0, 0.0, 0.01, -0.01, 0.02, -0.03),
    "mouthRollLower": (-0.02, 0.0, -0.03, 0.0, 0.0, -0.02, 0.0, 0, 0),
    "mouthRollUpper": (-0.02, 0.0, -0.02, 0.0, -0.02, 0.0, 0.0, 0, 0),
    "mouthShrugLower": (-0.03, 0.0, 0.02, 0.0, 0.0, -0.03, 0.0, 0, 0),
    "mouthShrugUpper": (0.02, 0.0, 0.01, 0.0, 0.02, 0.0, 0.0, 0, 0),
    "mouthPressLeft": (-0.01, 0.01, 0.0, 0.0, -0.005, -0.005, 0.0, 0.005, 0.005),
    "mouthPressRight": (-0.01, 0.01, 0.0, 0.0, -0.005, -0.005, 0.0, -0.005, -0.005),
    "mouthLowerDownLeft": (0.04, 0.0, 0.0, 0.0, 0.0, 0.04, 0.0, 0.005, 0.0),
    "mouthLowerDownRight": (0.04, 0.0, 0.0, 0.0, 0.0, 0.04, 0.0, -0.005, 0.0),
    "mouthUpperUpLeft": (0.04, 0.0, 0.0, 0.0, 0.04, 0.0, 0.0, 0.01, 0.0),
    "mouthUpperUpRight": (0.04, 0.0, 0.0, 0.0, 0.04, 0.0, 0.0, -0.01, 0.0),
    "cheekPuff": (0.0, 0.02, 0.01, 0.0, 0.0, 0.0, 0.0, 0, 0),
    "tongueOut": (0.01, 0.0, 0.0, 0.01, 0.0, 0.01, 0.0, 0, 0),
    "noseSneerLeft": (0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.003, 0.0),
    "noseSneerRight": (0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, -0.003, 0.0),
    "cheekSquintLeft": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.005, 0.005, 0.0),
    "cheekSquintRight": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.005, -0.005, 0.0),
}
_ARKIT_KEYS = 52


def _retarget_problem(frames: int, seed: int = 0):
    """ARKit-like effects (9, 52) and speech-like targets (frames, 9): smooth weights of the
    mouth keys (a few hertz at 60 fps, often at rest, sometimes saturated) through the
    effects, plus a smooth part no key reproduces (another head's motion)."""
    rng = np.random.default_rng(seed)
    mouth = np.array(list(_ARKIT_MOUTH.values()), np.float64).T  # (9, keys that move the mouth)
    mouth = mouth * (1 + 0.1 * rng.standard_normal(mouth.shape))  # no two characters alike
    effects = np.zeros((mouth.shape[0], _ARKIT_KEYS))
    effects[:, :mouth.shape[1]] = mouth

    def smooth(n_cols, sigma):  # Gaussian-filtered noise along time, unit spread
        x = rng.standard_normal((frames + 8 * sigma, n_cols))
        t = np.arange(-4 * sigma, 4 * sigma + 1)
        kernel = np.exp(-0.5 * (t / sigma) ** 2)
        y = np.stack([np.convolve(x[:, j], kernel, "valid") for j in range(n_cols)], 1)[:frames]
        return y / y.std(0)

    active = rng.random(mouth.shape[1]) < 0.7
    weights = np.clip(0.35 * smooth(mouth.shape[1], 4) - 0.1, 0, 1) * active
    targets = weights @ mouth.T + 0.01 * smooth(mouth.shape[0], 10)
    return effects, targets.astype(np.float32)


def _child_retarget(args) -> list[dict]:
    """Ten minutes at 60 fps retargeted onto 52 ARKit-like keys (the default solver settings)."""
    from ._native import MEASURE_NAMES, solve_weights

    frames = 36000
    effects, targets = _retarget_problem(frames)
    times, result = [], None
    for _ in range(max(3, min(args.repeats, 5))):
        t0 = time.perf_counter()
        result = solve_weights(effects, targets)
        times.append(time.perf_counter() - t0)
    return [
        {"name": "retarget_solve", "value": round(float(np.median(times)), 3), "unit": "s", "frames": frames,
         "keys": effects.shape[1], "active_keys": int((np.abs(effects).sum(0) > 0).sum()),
         "measures": len(MEASURE_NAMES), "sweeps": result["sweeps"], "coarse_sweeps": result["coarse_sweeps"],
         "converged": result["converged"], "runs": len(times),
         "note": "median solve_weights time, default settings, ARKit-like effects, speech-like targets"},
    ]


def _portable_site(args) -> str | None:
    """The folder of the portable module to compare with, or None."""
    if args.no_portable:
        return None
    if args.portable:
        return args.portable
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    site = os.path.join(repo, "build", "portable", "site")
    return site if os.path.isdir(os.path.join(site, "gdpnet")) else None


def _run_child(args, part, pythonpath, cwd=None) -> list[dict]:
    cmd = [sys.executable, "-m", "gdpnet", "bench", "--only", part, "--repeats", str(args.repeats),
           "--frames", str(args.frames), "--vertices", str(args.vertices),
           "--threads", str(args.threads)]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (pythonpath, env.get("PYTHONPATH", "")) if p)
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    if out.returncode != 0:
        raise RuntimeError(f"bench --only {part} failed (exit {out.returncode}):\n{out.stderr}")
    return [json.loads(line) for line in out.stdout.splitlines() if line.strip()]


def _module_row() -> dict:
    from . import _native

    return {"name": "build", "value": _native.build_info["target"], "unit": "",
            **{k: v for k, v in _native.build_info.items() if k != "target"},
            "module": _native.__file__}


def add_arguments(b) -> None:
    b.add_argument("--json", action="store_true", help="JSON lines instead of a table")
    b.add_argument("--repeats", type=int, default=30, help="timed repetitions (median reported)")
    b.add_argument("--frames", type=int, default=600, help="frames per inference call")
    b.add_argument("--vertices", type=int, default=5023, help="mesh size N")
    b.add_argument("--threads", type=int, default=0, help="threads (0 = all cores)")
    b.add_argument("--vocaset-epoch", action="store_true",
                   help="also time one real epoch on a VOCASET-sized set (needs about 6 GB RAM, ~1 min)")
    b.add_argument("--portable", metavar="DIR",
                   help="also time inference with the portable module unpacked in DIR (a folder "
                        "holding gdpnet/ and gdpnet.libs/; default build/portable/site when it "
                        "exists), interleaved with this build's runs")
    b.add_argument("--no-portable", action="store_true", help="skip the portable module's runs")
    b.add_argument("--rounds", type=int, default=3,
                   help="interleaved rounds of the inference figures when comparing builds")
    b.add_argument("--only", choices=["infer", "train", "vocaset", "retarget"], help=argparse.SUPPRESS)


def check_arguments(args) -> None:
    """Refuses arguments the figures cannot be measured with (ValueError naming them)."""
    for name in ("repeats", "frames", "vertices", "rounds"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name} must be at least 1, got {getattr(args, name)}")
    if args.threads < 0:
        raise ValueError(f"--threads must be 0 (all cores) or more, got {args.threads}")
    if args.portable and not os.path.isdir(os.path.join(args.portable, "gdpnet")):
        raise ValueError(f"--portable {args.portable}: no gdpnet/ folder of a portable module there")


def run(args) -> int:
    """Prints the figures; 1 when a measuring child process failed."""
    check_arguments(args)
    if args.only:
        child = {"infer": _child_infer, "train": _child_train, "vocaset": _child_vocaset_epoch,
                 "retarget": _child_retarget}
        rows = child[args.only](args)
        if args.only == "infer":
            rows.append(_module_row())
        for r in rows:
            print(json.dumps(r))
        return 0
    pkg_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    portable = _portable_site(args)
    rows = []
    try:
        if portable is None:
            infer = [_run_child(args, "infer", pkg_root)]
        else:
            # This build and the portable one, alternating, so that both see the same machine
            # (its speed drifts); each figure is then the median over the rounds.
            infer = []
            for _ in range(max(1, args.rounds)):
                infer.append(_run_child(args, "infer", pkg_root))
                # from a folder without a gdpnet/ of its own, so that only `portable` is seen
                infer.append(_run_child(args, "infer", os.path.abspath(portable), cwd=portable))
        rows += _merge_rounds(infer)
        for part in ("train", "retarget") + (("vocaset",) if args.vocaset_epoch else ()):
            rows += _run_child(args, part, pkg_root)
    except RuntimeError as exc:  # a child's failure, with its stderr
        print(f"gdpnet bench: failed: {exc}", file=sys.stderr)
        return 1
    for r in rows:
        if args.json:
            print(json.dumps(r), flush=True)
        else:
            build = f" [{r['build']}]" if "build" in r else ""
            print(f"{r['name'] + build:<44} {r['value']:>12} {r['unit']}")
    return 0


def _merge_rounds(runs: list[list[dict]]) -> list[dict]:
    """One row per (figure, build): the median value over the rounds, labelled with the
    build's target ("native" or the portable level) and instruction set."""
    groups: dict[tuple, list[dict]] = {}
    for rows in runs:
        build = next((r for r in rows if r["name"] == "build"), {"value": "unknown", "isa": "?"})
        label = build["value"] if build["value"] == "native" else f"portable {build['isa']}"
        for r in rows:
            if r["name"] == "build":
                continue
            groups.setdefault((r["name"], label), []).append(dict(r, build=label, isa=build["isa"],
                                                                   compiler=build.get("compiler")))
    out = []
    for rs in groups.values():
        r = dict(rs[0])
        r["value"] = round(float(np.median([x["value"] for x in rs])), 3)
        if len(rs) > 1:
            r["rounds"] = [x["value"] for x in rs]
        out.append(r)
    return out
