"""Mesh I/O from Python: order-preserving round trips and clear errors."""
import os

import numpy as np
import pytest

import gdpnet
from conftest import ROOT

FLAME = os.path.join(os.path.dirname(ROOT), "shared", "data", "flame", "FLAME_sample.ply")


def grid():
    xs, ys = np.meshgrid(np.arange(4, dtype=np.float32), np.arange(3, dtype=np.float32))
    v = np.stack([xs.ravel() * 0.1, ys.ravel() * 0.1, np.sin(xs.ravel()) * 1e-3], 1).astype(np.float32)
    f = []
    for r in range(2):
        for c in range(3):
            a = r * 4 + c
            f += [[a, a + 1, a + 5], [a, a + 5, a + 4]]
    return v, np.asarray(f, np.int32)


@pytest.mark.parametrize("ext", [".ply", ".obj"])
def test_round_trip_keeps_order(tmp_path, ext):
    v, f = grid()
    path = str(tmp_path / ("m" + ext))
    gdpnet.write_mesh(path, v, f)
    v2, f2 = gdpnet.read_mesh(path)
    assert np.array_equal(v, v2) and np.array_equal(f, f2)


def test_flame_sample():
    if not os.path.exists(FLAME):
        pytest.skip(f"FLAME sample not found at {FLAME}: skipping")
    v, f = gdpnet.read_mesh(FLAME)
    assert v.shape == (5023, 3) and f.shape == (9976, 3)


def test_obj_sequence(tmp_path):
    v, f = grid()
    frames = np.stack([v, v + 0.01, v + 0.02])
    paths = gdpnet.write_obj_sequence(str(tmp_path / "seq"), "frame", frames, f)
    assert len(paths) == 3
    v1, _ = gdpnet.read_mesh(paths[1])
    assert np.array_equal(v1, frames[1])


def test_errors(tmp_path):
    with pytest.raises(gdpnet.FormatError, match="file not found"):
        gdpnet.read_mesh(str(tmp_path / "none.ply"))
    (tmp_path / "junk.ply").write_bytes(b"\x00\x01garbage")
    with pytest.raises(gdpnet.FormatError, match="junk.ply"):
        gdpnet.read_mesh(str(tmp_path / "junk.ply"))
    with pytest.raises(ValueError, match="faces has shape"):
        gdpnet.write_mesh(str(tmp_path / "x.ply"), np.zeros((3, 3)), np.zeros((1, 4)))


def test_demo_head(tmp_path):
    h = gdpnet.demo_head()
    v, f = h["vertices"], h["faces"]
    assert 4500 <= len(v) <= 5500 and f.max() < len(v)
    loop = np.asarray(h["mouth_loop"])
    assert len(loop) >= 16
    assert v[loop, 2].mean() > v[:, 2].mean()  # the mouth is on the front of the head
    path = str(tmp_path / "head.ply")
    gdpnet.write_mesh(path, v, f)
    v2, f2 = gdpnet.read_mesh(path)
    assert np.array_equal(v, v2) and np.array_equal(f, f2)
