"""Builds the ready model the package ships and checks a rebuild against it.

    python3 scripts/ready_model.py [OUT_DIR]            (bash scripts/ready_model.sh runs this)
    python3 scripts/ready_model.py --check [REF_DIR]

A build runs the project's own commands, each in its own process, on the built-in demo
head (gdpnet.demo_head(), generated in code) and its synthetic espeak-ng voices:

    1. gdpnet synth   the corpus (12 speakers x 20 sentences, seed 0, no cross-language set)
    2. gdpnet train   variant (f): MGCN geometry latents, then 20 epochs, seed 0, 2 threads
    3. gdpnet eval    the test split, with the template + mean displacement baseline

in a temporary folder, then writes OUT_DIR/ready.safetensors (default gdpnet/models/) and
OUT_DIR/ready.json, its provenance: the commands and settings, the git revision, the
model's sha256, the tool versions, the times and the test figures (docs/ready-model.md).
Seeds and the thread count are fixed, so a rebuild on the same machine gives the same
model file, byte for byte.

--check rebuilds with the settings REF_DIR/ready.json records into a temporary folder and
compares the model with REF_DIR/ready.safetensors: bytes, then each tensor and the
metadata. Exit status 0 when the bytes are identical, 1 when they differ, 2 for refused
input (a missing reference, a bad option).
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import shutil
import struct
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from gdpnet import atomic, ready  # noqa: E402  (this checkout's package, built by scripts/build.sh)

PROVENANCE_FORMAT = "gdpnet-ready-model-provenance"
PROVENANCE_VERSION = 1
#: The shipped model's settings. The thread count is fixed (not the machine's core count), so
#: that no result can depend on how many cores the building machine has.
SETTINGS = {
    "variant": "f", "subjects": 12, "sentences": 20, "corpus_seed": 0, "cross_language": False,
    "epochs": 20, "seed": 0, "threads": 2, "lip_weight": 10.0,
}
#: Settings a trial run may change (the shipped model uses SETTINGS).
TRIAL_OPTIONS = ("subjects", "sentences", "epochs")
#: Debian packages whose versions shape the corpus or the build.
PACKAGES = ("libespeak-ng1", "espeak-ng-data", "festival", "festlex-cmu", "festlex-poslex", "festvox-kallpc16k",
            "festvox-kdlpc16k", "festvox-us-slt-hts", "flite", "libsndfile1", "libopenmesh-dev", "libeigen3-dev")


def say(text: str) -> None:
    print(f"ready_model: {text}", file=sys.stderr, flush=True)


# --- the build ----------------------------------------------------------------------------

def commands(settings: dict, work: str) -> list[tuple[str, list[str]]]:
    """(step, argv) of the build, in order; paths inside ``work``."""
    py = [sys.executable, "-m", "gdpnet"]
    corpus, model = os.path.join(work, "corpus"), os.path.join(work, "ready.safetensors")
    synth = py + ["synth", "--demo-head", "--out", corpus, "--subjects", str(settings["subjects"]),
                  "--sentences", str(settings["sentences"]), "--seed", str(settings["corpus_seed"])]
    if not settings["cross_language"]:
        synth.append("--no-cross-language")
    train = py + ["train", "--data", corpus, "--out", model, "--variant", settings["variant"],
                  "--epochs", str(settings["epochs"]), "--seed", str(settings["seed"]),
                  "--threads", str(settings["threads"]), "--mgcn", os.path.join(work, "mgcn.safetensors"),
                  "--report", os.path.join(work, "train.json")]
    if settings.get("lip_weight", 1.0) != 1.0:
        train += ["--lip-weight", str(settings["lip_weight"])]
    evaluate = py + ["eval", "--model", model, "--data", corpus, "--split", "test", "--baseline", "--json"]
    real = py + ["eval-real", "--model", model, "--clips", "all", "--json"]
    return [("synth", synth), ("train", train), ("eval", evaluate), ("eval-real", real)]


def _shown(argv: list[str], work: str) -> str:
    """A command line as the provenance records it: python3, WORK for the temporary folder."""
    out = ["python3" if a == sys.executable else a.replace(work, "$WORK") for a in argv]
    return " ".join(shlex.quote(a) if "$WORK" not in a else a for a in out)


def step_environment(settings: dict) -> dict:
    """The environment every step runs in: the thread count fixed, this checkout's package."""
    return {"OMP_NUM_THREADS": str(settings["threads"]), "PYTHONPATH": ROOT, "PYTHONHASHSEED": "0"}


def run_steps(settings: dict, work: str) -> tuple[dict, dict, dict]:
    """Runs the commands in ``work``; returns (seconds per step, train report, eval results: the
    synthetic test split's, and the real-speech check's under 'real')."""
    env = dict(os.environ, **step_environment(settings))
    env.pop("GDPNET_DEBUG", None)
    times, results = {}, {}
    for name, argv in commands(settings, work):
        say(f"{name}: {_shown(argv, work)}")
        t0 = time.perf_counter()
        piped = name in ("eval", "eval-real")
        proc = subprocess.run(argv, env=env, cwd=ROOT, stdout=subprocess.PIPE if piped else None)
        times[name] = round(time.perf_counter() - t0, 2)
        if proc.returncode != 0:
            raise RuntimeError(f"the {name} step failed (exit {proc.returncode}): {_shown(argv, work)}")
        if piped:
            results[name] = json.loads(proc.stdout.decode().strip().splitlines()[-1])
    with open(os.path.join(work, "train.json")) as f:
        report = json.load(f)
    return times, report, dict(results["eval"], real=results["eval-real"])


# --- provenance ---------------------------------------------------------------------------

def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", "-C", ROOT, *args], check=True, capture_output=True,
                              text=True).stdout.rstrip("\n")
    except (OSError, subprocess.CalledProcessError):
        return ""


def source_revision() -> dict:
    """The git revision of the tree and the files that differ from it (the model folder aside)."""
    rev = _git("rev-parse", "HEAD").strip()
    status = _git("status", "--porcelain", "--", ".", ":(exclude)gdpnet/models")
    changed = [line[3:] for line in status.splitlines() if line.strip()]
    return {"git_revision": rev or None, "dirty": bool(changed), "changed_files": changed[:50]}


def _package_version(name: str):
    try:
        out = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", name], capture_output=True, text=True)
    except OSError:
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def espeak_version() -> dict:
    """espeak-ng's version: the module's own report where it gives one, else Debian's package."""
    from gdpnet import _native as nat

    for key in ("espeak_version", "espeak_ng_version"):
        value = getattr(nat, key, None)
        if callable(value):
            value = value()
        if value:
            return {"version": str(value), "source": f"gdpnet._native.{key}"}
    info = dict(getattr(nat, "build_info", {}) or {})
    if info.get("espeak"):
        return {"version": str(info["espeak"]), "source": "gdpnet._native.build_info"}
    version = _package_version("libespeak-ng1")
    if version:
        return {"version": version, "source": "dpkg libespeak-ng1 (the module does not report it)"}
    try:
        out = subprocess.run(["espeak-ng", "--version"], capture_output=True, text=True).stdout.strip()
    except OSError:
        out = ""
    return {"version": out or None, "source": "espeak-ng --version" if out else "unknown"}


def _cpu() -> dict:
    """The CPU's name and the instruction sets that change floating-point results."""
    fields = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    flags = set(fields.get("flags", "").split())
    return {"model": fields.get("model name") or platform.processor(), "avx2": "avx2" in flags,
            "fma": "fma" in flags, "avx512f": "avx512f" in flags}


def tool_versions() -> dict:
    import numpy

    import gdpnet

    return {
        "gdpnet": gdpnet.__version__, "model_format": int(gdpnet.MODEL_FORMAT_VERSION),
        "native_build": dict(getattr(gdpnet._native, "build_info", {}) or {}),
        "python": platform.python_version(), "numpy": numpy.__version__,
        "espeak_ng": espeak_version(),
        "packages": {p: _package_version(p) for p in PACKAGES},
        "glibc": "-".join(platform.libc_ver()), "system": platform.platform(), "cpu": _cpu(),
    }


def demo_head_record() -> dict:
    """The demo head the corpus is built on: sizes and a digest of its vertices and faces."""
    import hashlib

    import numpy as np

    import gdpnet

    head = gdpnet.demo_head()
    h = hashlib.sha256()
    for key in ("vertices", "faces", "mouth_loop"):
        h.update(np.ascontiguousarray(head[key]).tobytes())
    return {"source": "gdpnet.demo_head() (generated in code)", "vertices": int(len(head["vertices"])),
            "faces": int(len(head["faces"])), "sha256": h.hexdigest()}


def _corpus_voices(work: str) -> list:
    try:
        with open(os.path.join(work, "corpus", "corpus.json"), encoding="utf-8") as f:
            corpus = json.load(f)
    except (OSError, ValueError):
        return []
    return [{"name": s["name"], "role": s["role"], "voice": s["voice"]} for s in corpus.get("speakers", [])]


def _training_summary(report: dict) -> dict:
    history = report.get("history") or []
    keep = ("epoch", "loss", "position", "velocity", "constraint", "val_loss", "val_position", "val_velocity",
            "seconds")
    geo = report.get("geometry") or {}
    return {
        "frames": report.get("frames"), "epochs": report.get("epochs"), "completed": report.get("completed"),
        "constraint": report.get("constraint"), "augment_probability": report.get("augment_probability"),
        "augment_copies": report.get("augment_copies"), "adam_eps_effective": report.get("adam_eps_effective"),
        "mgcn_epochs": geo.get("mgcn_epochs"), "mgcn_frames": geo.get("mgcn_frames"),
        "history": [{k: e[k] for k in keep if k in e} for e in history],
    }


def provenance(settings: dict, work: str, model_path: str, times: dict, report: dict, result: dict,
               total_s: float) -> dict:
    """The ready.json record of one build."""
    geo = report.get("geometry") or {}
    return {
        "format": PROVENANCE_FORMAT, "version": PROVENANCE_VERSION,
        "model": {"file": ready.READY_MODEL_FILE, "sha256": ready.file_sha256(model_path),
                  "bytes": os.path.getsize(model_path)},
        "built_by": "bash scripts/ready_model.sh",
        "built_at": datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat(),
        "settings": dict(settings), "shipped_settings": settings == SETTINGS,
        "environment": {k: ("<repository root>" if k == "PYTHONPATH" else v)
                        for k, v in step_environment(settings).items()},
        "commands": [_shown(argv, work) for _, argv in commands(settings, work)],
        "commands_run": "in order, from the repository root, in the environment above; $WORK is a temporary folder",
        "source": source_revision(),
        "data": {"head": demo_head_record(), "speech": "espeak-ng, festival and flite voices synthesised by gdpnet synth, each sentence "
                           "delivered with silences, pauses, breaths and room (gdpnet/delivery.py)",
                 "voices": _corpus_voices(work),
                 "flame_data": "none: no FLAME or VOCASET file is read by the build"},
        "tools": tool_versions(),
        "times_s": {"synth": times.get("synth"), "train_command": times.get("train"),
                    "training_loop": report.get("train_s"), "geometry_latents": round(geo.get("seconds", 0.0), 2),
                    "noise_augmentation": report.get("augment_s"), "eval": times.get("eval"),
                    "eval_real": times.get("eval-real"),
                    "total": round(total_s, 2)},
        "training": _training_summary(report),
        "test": {"split": result.get("split"), "sentences": result.get("sentences"), "style": result.get("style"),
                 "lip_vertices": result.get("lip_vertices"), "mean": result.get("mean"),
                 "speakers": result.get("speakers"),
                 "baseline": (result.get("baseline") or {}).get("mean")},
        "real_speech": _real_summary(result.get("real") or {}),
    }


def _real_summary(real: dict) -> dict:
    """The eval-real figures ready.json keeps: pooled per role and overall, per clip."""
    return {"command": "python3 -m gdpnet eval-real --clips all --json", "lead_s": real.get("lead_s"),
            "rest_gap_mm": real.get("rest_gap_mm"), "pooled": real.get("pooled"), "pooled_by_role": real.get("pooled_by_role"),
            "clips": real.get("clips")}


def build(out_dir: str, settings: dict, keep_work: bool = False) -> dict:
    """Builds the model into ``out_dir`` (ready.safetensors, ready.json); returns the record."""
    os.makedirs(out_dir, exist_ok=True)
    work = tempfile.mkdtemp(prefix="gdpnet-ready-")
    t0 = time.perf_counter()
    try:
        times, report, result = run_steps(settings, work)
        model = os.path.join(work, "ready.safetensors")
        record = provenance(settings, work, model, times, report, result, time.perf_counter() - t0)
        target = os.path.join(out_dir, ready.READY_MODEL_FILE)
        with atomic.open_atomic(target, "wb") as out, open(model, "rb") as src:
            shutil.copyfileobj(src, out)
        atomic.write_json(os.path.join(out_dir, ready.READY_PROVENANCE_FILE), record, indent=1, ensure_ascii=False)
    finally:
        if keep_work:
            say(f"work folder kept: {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    return record


# --- comparing two model files ------------------------------------------------------------

def read_safetensors(path: str) -> tuple[dict, dict]:
    """(metadata, {name: (N,) float32 array}) of a safetensors file (F32 tensors only)."""
    import numpy as np

    with open(path, "rb") as f:
        raw = f.read()
    if len(raw) < 8:
        raise ValueError(f"{path}: not a safetensors file (under 8 bytes)")
    (n,) = struct.unpack("<Q", raw[:8])
    if 8 + n > len(raw):
        raise ValueError(f"{path}: header length {n} runs past the end of the file")
    header = json.loads(raw[8:8 + n].decode("utf-8"))
    meta = header.pop("__metadata__", {}) or {}
    data = memoryview(raw)[8 + n:]
    tensors = {}
    for name, t in header.items():
        if t.get("dtype") != "F32":
            raise ValueError(f"{path}: tensor {name} is {t.get('dtype')}, expected F32")
        b, e = t["data_offsets"]
        tensors[name] = np.frombuffer(data[b:e], "<f4").reshape(t["shape"])
    return meta, tensors


def compare_models(built: str, reference: str) -> dict:
    """Bytes, tensors and metadata of two model files side by side."""
    import numpy as np

    out = {"built_sha256": ready.file_sha256(built), "reference_sha256": ready.file_sha256(reference)}
    out["identical_bytes"] = out["built_sha256"] == out["reference_sha256"]
    meta_a, ta = read_safetensors(built)
    meta_b, tb = read_safetensors(reference)
    out["metadata_differs"] = sorted(k for k in set(meta_a) | set(meta_b) if meta_a.get(k) != meta_b.get(k))
    out["tensors_only_in_built"] = sorted(set(ta) - set(tb))
    out["tensors_only_in_reference"] = sorted(set(tb) - set(ta))
    differing, worst = [], 0.0
    for name in sorted(set(ta) & set(tb)):
        a, b = ta[name], tb[name]
        if a.shape != b.shape:
            differing.append({"tensor": name, "shapes": [list(a.shape), list(b.shape)]})
        elif a.tobytes() != b.tobytes():
            d = float(np.max(np.abs(a.astype(np.float64) - b.astype(np.float64))))
            scale = float(np.max(np.abs(b))) or 1.0
            differing.append({"tensor": name, "max_abs_diff": d, "max_rel_diff": d / scale})
            worst = max(worst, d / scale)
    out["tensors"] = len(set(ta) & set(tb))
    out["tensors_differing"] = differing
    out["identical_tensors"] = not differing and not out["tensors_only_in_built"] and \
        not out["tensors_only_in_reference"]
    out["worst_relative_diff"] = worst
    return out


def _read_record(ref_dir: str) -> dict:
    path = os.path.join(ref_dir, ready.READY_PROVENANCE_FILE)
    if not os.path.isfile(path):
        return {}
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def check(ref_dir: str, keep_work: bool = False) -> int:
    """Rebuilds as REF_DIR/ready.json says and compares; prints the result. Exit status."""
    reference = os.path.join(ref_dir, ready.READY_MODEL_FILE)
    if not os.path.isfile(reference):
        say(f"error: no {reference} to compare with (build it with 'bash scripts/ready_model.sh')")
        return 2
    recorded = _read_record(ref_dir)
    settings = dict(SETTINGS, **(recorded.get("settings") or {}))
    if set(settings) != set(SETTINGS):
        say(f"error: {ref_dir}/ready.json has unknown settings: {sorted(set(settings) - set(SETTINGS))}")
        return 2
    rebuilt_dir = tempfile.mkdtemp(prefix="gdpnet-ready-check-")
    try:
        say(f"rebuilding with {json.dumps(settings)} into {rebuilt_dir}")
        record = build(rebuilt_dir, settings, keep_work)
        result = compare_models(os.path.join(rebuilt_dir, ready.READY_MODEL_FILE), reference)
    finally:
        shutil.rmtree(rebuilt_dir, ignore_errors=True)
    result["reference"] = reference
    result["recorded_sha256"] = (recorded.get("model") or {}).get("sha256")
    result["reference_matches_its_record"] = result["recorded_sha256"] == result["reference_sha256"]
    result["demo_head_same"] = ((recorded.get("data") or {}).get("head") or {}).get("sha256") == \
        record["data"]["head"]["sha256"]
    result["test_mean"] = {"rebuilt": record["test"]["mean"], "recorded": (recorded.get("test") or {}).get("mean")}
    result["cpu"] = {"rebuilt": record["tools"]["cpu"], "recorded": (recorded.get("tools") or {}).get("cpu")}
    result["time_s"] = record["times_s"]["total"]
    _print_check(result)
    return 0 if result["identical_bytes"] else 1


def _print_check(r: dict) -> None:
    print(f"check: bytes {'identical' if r['identical_bytes'] else 'DIFFER'} "
          f"(rebuilt {r['built_sha256'][:16]}, reference {r['reference_sha256'][:16]})")
    if r["identical_tensors"]:
        print(f"check: tensors: all {r['tensors']} identical")
    else:
        print(f"check: tensors: {len(r['tensors_differing'])} of {r['tensors']} differ "
              f"(largest relative difference {r['worst_relative_diff']:.3g}); only in the rebuild: "
              f"{r['tensors_only_in_built'] or 'none'}, only in the reference: {r['tensors_only_in_reference'] or 'none'}")
    print(f"check: metadata: {'identical' if not r['metadata_differs'] else 'differs in ' + ', '.join(r['metadata_differs'])}")
    if not r["reference_matches_its_record"]:
        print("check: note: the reference file's sha256 is not the one its ready.json records")
    if not r["demo_head_same"]:
        print("check: note: the demo head differs from the one the reference was built on")
    if not r["identical_bytes"] and r["cpu"]["rebuilt"] != r["cpu"]["recorded"]:
        print(f"check: note: built on another CPU ({r['cpu']['recorded']}, now {r['cpu']['rebuilt']}): "
              "floating-point results can differ between instruction sets (docs/ready-model.md)")
    print(json.dumps(r))


# --- the command line ---------------------------------------------------------------------

def _print_summary(record: dict, out_dir: str) -> None:
    m, b, t = record["test"]["mean"] or {}, record["test"]["baseline"] or {}, record["times_s"]
    print(f"{os.path.join(out_dir, ready.READY_MODEL_FILE)}: {record['model']['bytes']} bytes, "
          f"sha256 {record['model']['sha256']}")
    print(f"test split ({record['test']['sentences']} sentences): mean vertex error {m.get('mve_mm', float('nan')):.4f} mm, "
          f"LVE {m.get('lve_mm', float('nan')):.3f} mm; template + mean displacement "
          f"{b.get('mve_mm', float('nan')):.4f} mm, {b.get('lve_mm', float('nan')):.3f} mm")
    print(f"times: synth {t['synth']:.0f} s, train {t['train_command']:.0f} s (loop {t['training_loop']:.0f} s, "
          f"geometry latents {t['geometry_latents']:.0f} s), eval {t['eval']:.0f} s, total {t['total']:.0f} s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bash scripts/ready_model.sh", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", nargs="?", default=ready.MODELS_DIR,
                    help="output folder (default gdpnet/models); with --check the reference folder")
    ap.add_argument("--check", action="store_true",
                    help="rebuild into a temporary folder and compare with DIR's model (bytes, tensors)")
    ap.add_argument("--keep-work", action="store_true", help="keep the temporary corpus and reports")
    for key in TRIAL_OPTIONS:
        ap.add_argument(f"--{key}", type=int, help=f"trial runs only (the shipped model: {SETTINGS[key]})")
    args = ap.parse_args(argv)
    trial = {k: getattr(args, k) for k in TRIAL_OPTIONS if getattr(args, k) is not None}
    for key, value in trial.items():
        if value < 1:
            ap.error(f"--{key} must be at least 1, got {value}")
    if args.check:
        if trial:
            ap.error("--check rebuilds with the settings the reference's ready.json records; "
                     f"drop {', '.join('--' + k for k in trial)}")
        return check(os.path.abspath(args.dir), args.keep_work)
    out_dir = os.path.abspath(args.dir)
    settings = dict(SETTINGS, **trial)
    say(f"building into {out_dir} with {json.dumps(settings)}")
    record = build(out_dir, settings, args.keep_work)
    _print_summary(record, out_dir)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except RuntimeError as exc:
        say(f"error: {exc}")
        sys.exit(1)
    except KeyboardInterrupt:
        say("cancelled")
        sys.exit(130)
