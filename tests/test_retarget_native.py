"""The retargeting core through gdpnet._native: mouth landmarks and measures on the demo
head, the shape-key weight solver (optimality, bounds, callbacks, refused input) and the
whole chain: rig channels as a character's keys, a track's measures as targets."""
import numpy as np
import pytest

import gdpnet
from gdpnet import _native

JAW, ROUND, PROTRUDE, SPREAD, CLOSE, TUCK = range(6)


@pytest.fixture(scope="module")
def head():
    return gdpnet.demo_head()


@pytest.fixture(scope="module")
def rig(head):
    return gdpnet.MouthRig(head["vertices"], head["mouth_loop"])


@pytest.fixture(scope="module")
def landmarks(head):
    return _native.mouth_landmarks(head["vertices"], head["mouth_loop"])


def channel_displacements(rig, head, values):
    """Displacements (F, N, 3) of the rig for articulation rows (F, 6)."""
    track = np.asarray(values, np.float32).reshape(-1, 6)
    return rig.animate(track, len(head["vertices"])) - head["vertices"][None]


def unit(c):
    a = np.zeros(6, np.float32)
    a[c] = 1
    return a


def test_measure_names():
    assert _native.MEASURE_NAMES == ["lip_gap", "mouth_width", "protrusion", "jaw_drop", "upper_lip_raise",
                                     "lower_lip_drop", "corner_height", "corner_asymmetry", "mouth_shift"]


def test_landmarks_of_the_demo_head(head, landmarks):
    v = head["vertices"]
    loop = np.asarray(head["mouth_loop"])
    assert landmarks.width == pytest.approx(np.ptp(v[loop, 0]), rel=1e-6)
    assert landmarks.centre.shape == (3,)
    for name in ("upper", "lower", "left_corner", "right_corner", "chin"):
        idx = getattr(landmarks, name)
        assert idx.dtype == np.int32 and len(idx) > 0, name
    for name in ("upper", "lower", "left", "right", "chin"):
        w = getattr(landmarks, name + "_weights")
        assert np.all(w > 0) and w.sum() == pytest.approx(1.0), name
    assert v[landmarks.upper, 1].min() > v[landmarks.lower, 1].max()
    assert v[landmarks.left_corner, 0].min() > v[landmarks.right_corner, 0].max()
    assert np.all(v[landmarks.chin, 1] < landmarks.centre[1] - 0.29 * landmarks.width)
    assert not set(landmarks.chin) & set(head["mouth_loop"])
    assert "MouthLandmarks" in repr(landmarks)


def test_measures_follow_the_rig(rig, head, landmarks):
    d = channel_displacements(rig, head, [unit(c) for c in (JAW, SPREAD, ROUND, PROTRUDE, CLOSE)])
    m = _native.measure_displacements(landmarks, d)
    assert m.dtype == np.float32 and m.shape == (5, len(_native.MEASURE_NAMES))
    names = {n: i for i, n in enumerate(_native.MEASURE_NAMES)}
    jaw, spread, rnd, protrude, close = m
    assert jaw[names["lip_gap"]] == pytest.approx(0.015 / landmarks.width, rel=0.1)  # the rig opens 15 mm
    assert jaw[names["jaw_drop"]] > 0.1 and jaw[names["lower_lip_drop"]] > 0.1
    assert spread[names["mouth_width"]] > 0.1 and rnd[names["mouth_width"]] < -0.2
    assert protrude[names["protrusion"]] > 0.1
    assert close[names["lip_gap"]] < 0
    # one field (N, 3) gives one row
    one = _native.measure_displacements(landmarks, d[0])
    assert one.shape == (1, m.shape[1]) and np.array_equal(one[0], m[0])
    # float64 and non-contiguous input is converted
    np.testing.assert_allclose(_native.measure_displacements(landmarks, np.asfortranarray(d[1].astype(np.float64))),
                               m[1:2], rtol=1e-6, atol=1e-7)


def test_measures_are_linear(rig, head, landmarks):
    d = channel_displacements(rig, head, [unit(JAW), unit(SPREAD), unit(TUCK)])
    w = np.array([0.3, -1.2, 0.8], np.float32)
    blend = np.tensordot(w, d, axes=1)
    m = _native.measure_displacements(landmarks, d)
    np.testing.assert_allclose(_native.measure_displacements(landmarks, blend)[0], w @ m, atol=1e-6)


def test_scale_free(rig, head, landmarks):
    d = channel_displacements(rig, head, [unit(JAW) * 0.6 + unit(SPREAD) * 0.4])
    big = _native.mouth_landmarks(head["vertices"] * 100, head["mouth_loop"])  # centimetres
    np.testing.assert_allclose(_native.measure_displacements(big, d * 100),
                               _native.measure_displacements(landmarks, d), rtol=1e-4, atol=1e-6)


def test_landmarks_refuse_bad_input(head, landmarks):
    v, loop = head["vertices"], head["mouth_loop"]
    with pytest.raises(ValueError, match="at least 6"):
        _native.mouth_landmarks(v, loop[:5])
    with pytest.raises(ValueError, match="out of range"):
        _native.mouth_landmarks(v, list(loop[:-1]) + [len(v)])
    with pytest.raises(ValueError, match="out of range"):
        _native.mouth_landmarks(v, list(loop[:-1]) + [-3])
    with pytest.raises(ValueError, match="shape"):
        _native.mouth_landmarks(v[:, :2], loop)
    bad = v.copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        _native.mouth_landmarks(bad, loop)
    with pytest.raises(ValueError, match="chin"):
        _native.mouth_landmarks(v[loop], list(range(len(loop))))
    with pytest.raises(ValueError, match="shape"):
        _native.measure_displacements(landmarks, np.zeros((2, len(v), 2), np.float32))
    with pytest.raises(ValueError, match="out of range"):
        _native.measure_displacements(landmarks, np.zeros((1, 100, 3), np.float32))
    d = np.zeros((1, len(v), 3), np.float32)
    d[0, landmarks.chin[0], 1] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        _native.measure_displacements(landmarks, d)


def random_problem(rng, frames=60, measures=5, keys=9):
    base = rng.normal(0, 0.2, (measures, 3))
    effects = base @ np.abs(rng.normal(size=(3, keys))) / 3 + rng.normal(0, 0.02, (measures, keys))
    t = np.arange(frames)[:, None]
    truth = np.clip(0.65 * (1 + np.sin(0.1 * t * rng.uniform(0.5, 2, keys) + rng.uniform(0, 6, keys))) - 0.2, 0, None)
    targets = (truth @ effects.T + rng.normal(0, 0.005, (frames, measures))).astype(np.float32)
    return effects, targets


def gradient(effects, targets, w, smoothness, ridge, omega=None):
    omega = np.ones(effects.shape[0]) if omega is None else np.asarray(omega)
    r = w @ effects.T - targets
    g = 2 * (r * omega) @ effects + 2 * ridge * w
    dw = np.diff(w, axis=0)
    g[1:] += 2 * smoothness * dw
    g[:-1] -= 2 * smoothness * dw
    return g


def test_solver_is_optimal():
    effects, targets = random_problem(np.random.default_rng(0))
    out = _native.solve_weights(effects, targets, smoothness=0.05, ridge=1e-3, tolerance=1e-10, max_sweeps=5000)
    assert set(out) == {"weights", "sweeps", "coarse_sweeps", "objective", "converged"}
    w = out["weights"]
    assert w.dtype == np.float32 and w.shape == (60, 9)
    assert out["converged"] and w.min() >= 0 and w.max() <= 1
    g = gradient(effects, targets, w.astype(np.float64), 0.05, 1e-3)
    projected = np.where(w <= 0, np.minimum(g, 0), np.where(w >= 1, np.maximum(g, 0), g))
    assert np.abs(projected).max() < 1e-5 * np.abs(gradient(effects, targets, 0 * w, 0.05, 1e-3)).max()
    wd = w.astype(np.float64)
    objective = (((wd @ effects.T - targets) ** 2).sum() + 1e-3 * (wd ** 2).sum() +
                 0.05 * (np.diff(wd, axis=0) ** 2).sum())
    assert out["objective"] == pytest.approx(objective, rel=1e-9)


def test_solver_matches_projected_gradient():
    rng = np.random.default_rng(1)
    effects, targets = random_problem(rng, frames=30, measures=4, keys=6)
    lam, mu = 0.05, 2e-3
    lipschitz = 2 * np.linalg.eigvalsh(effects.T @ effects).max() + 2 * mu + 8 * lam
    w = np.zeros((30, 6))
    for _ in range(30000):
        nxt = np.clip(w - gradient(effects, targets, w, lam, mu) / lipschitz, 0, 1)
        if np.abs(nxt - w).max() < 1e-13:
            break
        w = nxt
    out = _native.solve_weights(effects, targets, smoothness=lam, ridge=mu, tolerance=1e-11, max_sweeps=5000)
    np.testing.assert_allclose(out["weights"], w, atol=1e-5)


def test_solver_options_and_zero_keys():
    rng = np.random.default_rng(2)
    effects, targets = random_problem(rng)
    effects[:, 4] = 0
    out = _native.solve_weights(effects, targets, smoothness=0.0, ridge=1e-3, measure_weights=[1, 1, 0, 1, 1])
    assert np.all(out["weights"][:, 4] == 0)
    drop = _native.solve_weights(np.delete(effects, 2, 0), np.delete(targets, 2, 1), smoothness=0.0, ridge=1e-3)
    np.testing.assert_allclose(out["weights"], drop["weights"], atol=1e-5)
    # smoothness makes the weights smoother
    rough = _native.solve_weights(effects, targets, smoothness=0.0, ridge=1e-3)["weights"]
    smooth = _native.solve_weights(effects, targets, smoothness=1.0, ridge=1e-3)["weights"]
    assert np.abs(np.diff(smooth, axis=0)).sum() < 0.5 * np.abs(np.diff(rough, axis=0)).sum()


def test_solver_progress_and_cancel():
    rng = np.random.default_rng(3)
    effects, targets = random_problem(rng, frames=400)
    calls = []
    out = _native.solve_weights(effects, targets, tolerance=1e-9, progress=lambda d, t: calls.append((d, t)))
    assert calls and calls == [(i + 1, 200) for i in range(out["sweeps"])]
    with pytest.raises(gdpnet.Cancelled):
        _native.solve_weights(effects, targets, tolerance=1e-12, cancel=lambda: True)


def test_solver_refuses_bad_input():
    rng = np.random.default_rng(4)
    effects, targets = random_problem(rng)
    with pytest.raises(ValueError, match="measures per frame"):
        _native.solve_weights(effects, targets[:, :3])
    with pytest.raises(ValueError, match="ridge"):
        _native.solve_weights(effects, targets, ridge=0)
    with pytest.raises(ValueError, match="smoothness"):
        _native.solve_weights(effects, targets, smoothness=-1)
    with pytest.raises(ValueError, match="measure_weights"):
        _native.solve_weights(effects, targets, measure_weights=[1, 1])
    with pytest.raises(ValueError, match="max_sweeps"):
        _native.solve_weights(effects, targets, max_sweeps=0)
    with pytest.raises(ValueError, match="shape"):
        _native.solve_weights(effects[0], targets)
    bad = targets.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="frame 7"):
        _native.solve_weights(effects, bad)
    with pytest.raises(ValueError, match="at least one frame"):
        _native.solve_weights(effects, targets[:0])


def test_retargets_a_track_onto_rig_keys(rig, head, landmarks):
    """The product's chain: each 'shape key' (here a rig channel at 1) is measured on the
    character, the performance's measures are the targets, the solver finds the weights."""
    keys = [JAW, ROUND, PROTRUDE, CLOSE, TUCK]
    key_disp = channel_displacements(rig, head, [unit(c) for c in keys])
    effects = _native.measure_displacements(landmarks, key_disp).T.astype(np.float64)  # (M, K)
    t = np.arange(90)[:, None]
    truth = np.clip(0.5 + 0.5 * np.sin(0.15 * t + np.arange(len(keys))), 0, 1).astype(np.float32)
    performance = np.tensordot(truth, key_disp, axes=1)  # (F, N, 3): the keys blended
    targets = _native.measure_displacements(landmarks, performance)
    out = _native.solve_weights(effects, targets, smoothness=0.0, ridge=1e-9, tolerance=1e-9, max_sweeps=2000)
    np.testing.assert_allclose(out["weights"], truth, atol=2e-3)
