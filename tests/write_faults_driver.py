"""Kills a writer process (SIGKILL) at many points of a write and reports what is on disk.

    python3 tests/write_faults_driver.py KIND DIR [--points N] [--seed S]

prints one JSON line (tests/test_write_faults.py reads it):

    {"kind", "points", "write_s",            KIND, kill points tried, one write's duration
     "outcomes": {"old", "new", "absent", "torn", "mixed"},   the target after each kill
     "stale_after_kill",                      kills that left a temporary file behind
     "stale_after_rewrite",                   temporary files left after the next write
     "errors": [...]}                         what went wrong, in words (empty: none)

For each point the driver puts the previous version of the output in place (or none, for
every third point), forks a child that writes the new version, waits for the child to
say it starts writing, sleeps a delay and kills it. The delays are spread evenly over
1.25 times one write's duration (measured first), each moved by a random fraction of its
slot (numpy's generator seeded with S), so kills land everywhere in the write and some
after it. The target must then be absent (only where there was no previous version),
byte-identical to the previous version, or byte-identical to the new one: anything else
is "torn". The driver then writes the output again, as a re-run would, and counts the
temporary files still there.

KIND is one of: model (gdpnet Model.save, native), checkpoint (Trainer.save_checkpoint,
native), npy (gdpnet.atomic.save_npy: predict and features), json (gdpnet.atomic.write_json:
reports, corpus.json), text (gdpnet.phonemes.write_phonemes), mesh (gdpnet.write_mesh, .obj,
native), objseq (gdpnet.write_obj_sequence: each frame old, new or absent, none torn),
corpus (gdpnet.synth.generate: see ``corpus_points``).
"""
import argparse
import json
import os
import shutil
import signal
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")  # the children are forked: no thread pools
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import gdpnet  # noqa: E402
from gdpnet import atomic  # noqa: E402


# --- the outputs: (write(path, version), the files the output is made of) ---------------

def _trainers():
    from conftest import small_configs, toy_data

    data = toy_data(frames_per_seq=20, sequences=2, n=2000, d=6)
    out = []
    for seed in (1, 2):
        mc, tc = small_configs("a", n=2000, d=6, epochs=1, pairs_per_batch=8, seed=seed, threads=1)
        t = gdpnet.Trainer(mc, tc, ["alice", "bob"])
        t.initialize(data)
        out.append(t)
    return out


def single_file_writer(kind):
    """(write(path, version 0 or 1), file name) of a one-file output."""
    if kind in ("model", "checkpoint"):
        trainers = _trainers()
        models = [t.model() for t in trainers]
        if kind == "model":
            return (lambda p, v: models[v].save(p)), "m.safetensors"
        return (lambda p, v: trainers[v].save_checkpoint(p)), "ck.safetensors"
    if kind == "npy":
        arrays = [np.zeros((30, 5023, 3), np.float32),
                  np.arange(30 * 5023 * 3, dtype=np.float32).reshape(30, 5023, 3)]
        return (lambda p, v: atomic.save_npy(p, arrays[v])), "v.npy"
    if kind == "json":
        docs = [{"version": v, "rows": [{"i": i, "x": i * 0.5 + v} for i in range(3000)]} for v in (0, 1)]
        return (lambda p, v: atomic.write_json(p, docs[v], indent=1)), "corpus.json"
    if kind == "text":
        from gdpnet import phonemes

        utts = [{"text": f"take {v}", "seconds": 30.0,
                 "phonemes": [["a" if (i + v) % 2 else "b", i * 0.001, False] for i in range(3000)]} for v in (0, 1)]
        return (lambda p, v: phonemes.write_phonemes(p, utts[v])), "take.json"
    if kind == "mesh":
        rng = np.random.default_rng(0)
        verts = [rng.normal(0, 1, (15000, 3)).astype(np.float32) for _ in (0, 1)]
        faces = np.arange(15000, dtype=np.int32).reshape(5000, 3)
        return (lambda p, v: gdpnet.write_mesh(p, verts[v], faces)), "head.obj"
    raise SystemExit(f"unknown kind {kind}")


def _stale(folder, keep):
    return sorted(f for f in os.listdir(folder) if f not in keep)


def _state(path, refs):
    """"absent", "old" (version 0), "new" (version 1) or "torn"."""
    if not os.path.exists(path):
        return "absent"
    with open(path, "rb") as f:
        b = f.read()
    return {refs[0]: "old", refs[1]: "new"}.get(b, "torn")


def _fork_and_kill(work, delay):
    """Forks; the child runs ``work()`` (then waits to be killed), the parent kills it
    ``delay`` seconds after the child says it starts."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        os.close(r)
        try:
            os.write(w, b"1")
            work()
            while True:
                time.sleep(1)
        finally:
            os._exit(3)
    os.close(w)
    os.read(r, 1)
    os.close(r)
    if delay is None:  # the child kills itself: wait for it (at most a minute)
        end = time.monotonic() + 60
        while time.monotonic() < end:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
            time.sleep(0.005)
    elif delay > 0:
        time.sleep(delay)
    os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    return os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL and delay is not None


def _delays(rng, points, span):
    return [(i + rng.uniform()) / points * span for i in range(points)]


def single_file_points(kind, folder, points, rng):
    write, name = single_file_writer(kind)
    ref = os.path.join(folder, "ref")
    os.makedirs(ref)
    refs = []
    for v in (0, 1):
        write(os.path.join(ref, f"{v}_{name}"), v)
        with open(os.path.join(ref, f"{v}_{name}"), "rb") as f:
            refs.append(f.read())
    work = os.path.join(folder, "out")
    os.makedirs(work)
    target = os.path.join(work, name)
    t0 = time.perf_counter()
    for _ in range(3):
        write(target, 1)
    write_s = (time.perf_counter() - t0) / 3
    outcomes = dict(old=0, new=0, absent=0, torn=0, mixed=0)
    stale_kill = stale_rewrite = 0
    errors = []
    for i, delay in enumerate(_delays(rng, points, 1.25 * write_s)):
        had_previous = i % 3 != 2
        if had_previous:
            write(target, 0)
        elif os.path.exists(target):
            os.unlink(target)
        if not _fork_and_kill(lambda: write(target, 1), delay):
            errors.append(f"point {i}: the child was not killed")
        s = _state(target, refs)
        outcomes[s] += 1
        if s == "torn" or (s == "absent" and had_previous) or (s == "old" and not had_previous):
            errors.append(f"point {i} ({delay * 1e3:.2f} ms, previous {'present' if had_previous else 'absent'}): "
                          f"target is {s}")
        stale_kill += bool(_stale(work, {name}))
        write(target, 0)  # the next write, as a re-run makes it
        left = _stale(work, {name})
        stale_rewrite += len(left)
        if left:
            errors.append(f"point {i}: temporary files left after the next write: {left}")
            for f in left:
                os.unlink(os.path.join(work, f))
    return dict(write_s=write_s, outcomes=outcomes, stale_after_kill=stale_kill,
                stale_after_rewrite=stale_rewrite, errors=errors)


def objseq_points(folder, points, rng):
    """write_obj_sequence of 12 frames over the 12 frames of an earlier sequence: every
    frame file must be the earlier frame or the new one, whole."""
    rng_v = np.random.default_rng(1)
    faces = np.arange(1200, dtype=np.int32).reshape(400, 3)
    frames = [rng_v.normal(0, 1, (12, 1200, 3)).astype(np.float32) for _ in (0, 1)]
    seq = os.path.join(folder, "seq")

    def write(v, where=seq):
        return gdpnet.write_obj_sequence(where, "f", frames[v], faces)

    ref = os.path.join(folder, "ref")
    refs = {}
    for v in (0, 1):
        for p in write(v, os.path.join(ref, str(v))):
            with open(p, "rb") as f:
                refs.setdefault(os.path.basename(p), []).append(f.read())
    t0 = time.perf_counter()
    write(1)
    write_s = time.perf_counter() - t0
    names = set(refs)
    outcomes = dict(old=0, new=0, absent=0, torn=0, mixed=0)
    stale_kill = stale_rewrite = 0
    errors = []
    for i, delay in enumerate(_delays(rng, points, 1.25 * write_s)):
        write(0)
        _fork_and_kill(lambda: write(1), delay)
        states = set()
        for name, (old, new) in refs.items():
            with open(os.path.join(seq, name), "rb") as f:
                b = f.read()
            states.add("old" if b == old else "new" if b == new else "torn")
        if "torn" in states:
            errors.append(f"point {i}: a frame file is torn")
            outcomes["torn"] += 1
        else:
            outcomes["mixed" if len(states) == 2 else states.pop()] += 1
        stale_kill += bool(_stale(seq, names))
        write(0)
        left = _stale(seq, names)
        stale_rewrite += len(left)
        if left:
            errors.append(f"point {i}: temporary files left after the next write: {left}")
            for f in left:
                os.unlink(os.path.join(seq, f))
    return dict(write_s=write_s, outcomes=outcomes, stale_after_kill=stale_kill,
                stale_after_rewrite=stale_rewrite, errors=errors)


# --- the corpus -------------------------------------------------------------------------

CORPUS_FILES = ("data_verts.npy", "templates.pkl", "raw_audio_fixed.pkl", "subj_seq_to_idx.pkl", "template.ply",
                "corpus.json")


def _synth(out, seed):
    from gdpnet import synth

    head = gdpnet.demo_head()
    synth.generate(head["vertices"], head["mouth_loop"], out, subjects=3, sentences=1, seed=seed, fps=10.0,
                   cross_language=False, faces=head["faces"], how=synth.delivery.DRY, engines=["espeak-ng"])


def _read_all(folder):
    out = {}
    for f in CORPUS_FILES:
        p = os.path.join(folder, f)
        if os.path.exists(p):
            with open(p, "rb") as fh:
                out[f] = fh.read()
    return out


def _corpus_state(folder, old, new):
    """"old", "new", "absent", "incomplete" (the marker corpus.json, the other files
    each old or new) or "torn" with the reason."""
    now = _read_all(folder)
    cj = now.get("corpus.json")
    if cj is None:
        return ("absent", None) if not old and not now else ("torn", f"no corpus.json beside {sorted(now)}")
    for label, ref in (("old", old), ("new", new)):
        if ref and cj == ref["corpus.json"]:
            bad = [f for f in CORPUS_FILES if now.get(f) != ref[f]]
            return (label, None) if not bad else ("torn", f"corpus.json is the {label} one but {bad} are not")
    try:
        marker = json.loads(cj)
    except ValueError:
        return "torn", "corpus.json does not parse"
    if marker.get("incomplete") is not True:
        return "torn", "corpus.json is neither version nor the incomplete marker"
    bad = [f for f in CORPUS_FILES[:-1] if now.get(f) not in ((old or {}).get(f), new[f])]
    return ("incomplete", None) if not bad else ("torn", f"{bad} are neither version")


def _snapshot(folder, into):
    shutil.rmtree(into, ignore_errors=True)
    shutil.copytree(folder, into)


def _restore(snap, folder):
    shutil.rmtree(folder, ignore_errors=True)
    shutil.copytree(snap, folder)


def corpus_points(folder, points, rng):
    """Kills ``synth`` (gdpnet.synth.generate, 3 speakers, espeak-ng) writing over an
    earlier corpus (another seed). ``points`` kills at times spread over a whole run
    (every fourth one with no earlier corpus); then kills at each rename of the final
    commit: a run whose os.replace is wrapped stops at its first rename (every file
    written under its temporary name), saves the folder, and for each rename k forks a
    child that goes on with the commit and SIGKILLs itself just before or just after
    rename k, the folder put back between children. After every kill the folder must
    hold the earlier corpus, the new one, or the incomplete marker with every file whole;
    a run of synth over what the last kill left must give the new corpus with no
    temporary file left."""
    ref_old, ref_new, out, snap = (os.path.join(folder, n) for n in ("old", "new", "out", "snap"))
    _synth(ref_old, 1)
    t0 = time.perf_counter()
    _synth(ref_new, 2)
    write_s = time.perf_counter() - t0
    old, new = _read_all(ref_old), _read_all(ref_new)
    n_replace = 2 + sum(f != "corpus.json" for f in CORPUS_FILES)  # marker, files, corpus.json
    outcomes = dict(old=0, new=0, absent=0, torn=0, incomplete=0)
    result = dict(kills=0, stale=0)
    errors = []

    def check(label, had_previous):
        state, why = _corpus_state(out, old if had_previous else None, new)
        outcomes[state] += 1
        result["kills"] += 1
        if state == "torn":
            errors.append(f"{label}: {why}")
        if state == "incomplete":
            from gdpnet import vocaset
            try:
                vocaset.VocaSet(out).build_split("train")
                errors.append(f"{label}: the reader took the incomplete corpus")
            except ValueError:
                pass
        result["stale"] += bool(os.path.isdir(out) and _stale(out, set(CORPUS_FILES)))

    for i, delay in enumerate(_delays(rng, points, 1.1 * write_s)):
        shutil.rmtree(out, ignore_errors=True)
        had_previous = i % 4 != 3
        if had_previous:
            shutil.copytree(ref_old, out)
        _fork_and_kill(lambda: _synth(out, 2), delay)
        check(f"kill at {delay:.3f} s", had_previous)

    real_replace = os.replace
    calls = [0]

    def at_commit(a, b):
        if calls[0] == 0:  # the first rename of the commit: every file is complete
            _snapshot(out, snap)
            for k in range(n_replace):
                for before in (True, False):
                    _restore(snap, out)
                    pid = os.fork()
                    if pid == 0:
                        def dying(x, y, _k=k, _before=before, _n=[0]):
                            if _n[0] == _k and _before:
                                os.kill(os.getpid(), signal.SIGKILL)
                            real_replace(x, y)
                            if _n[0] == _k and not _before:
                                os.kill(os.getpid(), signal.SIGKILL)
                            _n[0] += 1
                        os.replace = dying
                        try:
                            dying(a, b)
                            return  # the child goes on with the commit, to its death
                        except BaseException:
                            os._exit(3)
                    _, status = os.waitpid(pid, 0)
                    if not (os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL):
                        errors.append(f"rename {k}: the child was not killed (status {status})")
                    check(f"kill {'before' if before else 'after'} rename {k}", True)
            _restore(snap, out)
        calls[0] += 1
        real_replace(a, b)

    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(ref_old, out)
    os.replace = at_commit
    try:
        _synth(out, 2)
    finally:
        os.replace = real_replace
    if _read_all(out) != new:
        errors.append("the run that went on after the rename kills did not give the new corpus")
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(ref_old, out)
    _fork_and_kill(lambda: _synth(out, 2), 0.9 * write_s)  # a last kill, then a re-run over it
    check("last kill", True)
    _synth(out, 2)
    left = _stale(out, set(CORPUS_FILES))
    if _read_all(out) != new:
        errors.append("a run of synth after a kill did not give the new corpus")
    if left:
        errors.append(f"temporary files left after the re-run: {left}")
    return dict(write_s=write_s, points=result["kills"], outcomes=outcomes, stale_after_kill=result["stale"],
                stale_after_rewrite=len(left), errors=errors)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind")
    ap.add_argument("dir")
    ap.add_argument("--points", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    os.makedirs(args.dir, exist_ok=True)
    if args.kind == "corpus":
        r = corpus_points(args.dir, args.points, rng)
    elif args.kind == "objseq":
        r = objseq_points(args.dir, args.points, rng)
    else:
        r = single_file_points(args.kind, args.dir, args.points, rng)
    r = dict({"kind": args.kind, "points": args.points}, **r)
    print(json.dumps(r), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
