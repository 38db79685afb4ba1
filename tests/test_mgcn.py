"""Python API of the MGCN geometry autoencoder: hierarchy operators, train/encode/decode,
memory-mapped input read in place, files and errors."""
import numpy as np
import pytest

import gdpnet


def small_head():
    h = gdpnet.demo_head()
    return h["vertices"], h["faces"]


def frames_for(v, n, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.normal(0, 1, (n, 3))
    fields = np.stack([np.sin(10 * v[:, [0, 1, 2]]), np.cos(8 * v[:, [1, 2, 0]]),
                       (v[:, [2, 0, 1]] > 0).astype(np.float64)])  # (3, N, 3)
    return (1e-3 * np.einsum("fk,knc->fnc", a, fields)).astype(np.float32)


@pytest.fixture(scope="module")
def head():
    return small_head()


@pytest.fixture(scope="module")
def hierarchy(head):
    return gdpnet.MeshHierarchy(*head)


@pytest.fixture(scope="module")
def small_config():
    c = gdpnet.MGCNConfig()
    c.orders = [2, 3]
    c.filters = [8, 8, 8, 8]
    c.latent = 16
    return c


def test_hierarchy_sizes_and_operators(head, hierarchy):
    v, f = head
    assert hierarchy.sizes[0] == len(v)
    assert hierarchy.num_levels == 5
    for a, b in zip(hierarchy.sizes, hierarchy.sizes[1:]):
        assert abs(b - np.ceil(a / 4)) <= 2
    # D selects the kept vertices; U reproduces constants (rows sum to one).
    x = np.random.default_rng(0).normal(size=(len(v), 2)).astype(np.float32)
    np.testing.assert_array_equal(hierarchy.down(x, 0), x[hierarchy.kept(0)])
    ones = np.ones((hierarchy.sizes[1], 3), np.float32)
    np.testing.assert_allclose(hierarchy.up(ones, 0), 1.0, atol=1e-6)
    np.testing.assert_array_equal(hierarchy.vertices(1), hierarchy.vertices(0)[hierarchy.kept(0)])
    # Smooth field survives down-then-up.
    fld = np.sin(12 * v[:, 0]) + np.cos(9 * v[:, 1])
    back = hierarchy.up(hierarchy.down(fld.astype(np.float32), 0), 0)
    assert np.sqrt(np.mean((back - fld) ** 2)) < 0.03 * fld.std()
    with pytest.raises(ValueError):
        hierarchy.down(x[:10], 0)
    with pytest.raises(ValueError):
        hierarchy.up(ones, 7)


def test_train_encode_decode_save_load(tmp_path, head, hierarchy, small_config):
    v, f = head
    d = frames_for(v, 64)
    m = gdpnet.MGCN(small_config, hierarchy, seed=3)
    seen = []
    losses = m.train(d, epochs=15, batch=16, lr=5e-3, lr_decay=1.0, progress=seen.append)
    assert len(losses) == 15 and losses[-1] < 0.5 * losses[0], losses
    assert seen and seen[-1]["epoch_end"] and seen[-1]["epochs"] == 15
    r = m.encode(d)
    assert r.shape == (64, 16) and r.dtype == np.float32
    rec = m.decode(r)
    assert rec.shape == d.shape
    assert np.linalg.norm(rec - d) < 0.7 * np.linalg.norm(d - d.mean(0))
    # vertices + template give the same latents as displacements
    r2 = m.encode(d + v[None], templates=v)
    np.testing.assert_allclose(r2, r, rtol=1e-3, atol=1e-3)
    p = tmp_path / "mgcn.safetensors"
    m.save(str(p))
    back = gdpnet.MGCN.load(str(p))
    np.testing.assert_array_equal(back.encode(d), r)
    assert back.config.to_json() == m.config.to_json()
    assert abs(sum(back.fusion_weights) - 1) < 1e-6


def test_encode_reads_memmap_in_place(tmp_path, head, hierarchy, small_config):
    v, _ = head
    m = gdpnet.MGCN(small_config, hierarchy, seed=1)
    frames = 1500  # 89 MB of float32
    mm = np.lib.format.open_memmap(str(tmp_path / "frames.npy"), mode="w+", dtype=np.float32,
                                   shape=(frames, len(v), 3))
    block = frames_for(v, 100)
    for i in range(0, frames, 100):
        mm[i:i + 100] = block
    mm.flush()
    del mm
    ro = np.load(str(tmp_path / "frames.npy"), mmap_mode="r")

    def rss_anon_mib():
        for line in open("/proc/self/status"):
            if line.startswith("RssAnon:"):
                return int(line.split()[1]) / 1024
        return 0.0

    before = rss_anon_mib()
    r = m.encode(ro)
    grown = rss_anon_mib() - before
    assert r.shape == (frames, 16)
    assert grown < 60, f"encode grew anonymous memory by {grown:.0f} MiB: the memmap was copied"
    np.testing.assert_array_equal(r[:100], r[100:200])


def test_errors_and_cancel(head, hierarchy, small_config):
    v, f = head
    m = gdpnet.MGCN(small_config, hierarchy)
    d = frames_for(v, 8)
    with pytest.raises(ValueError, match="expected"):
        m.encode(d[:, :100])
    bad = d.copy()
    bad[3, 5, 1] = np.nan
    with pytest.raises(ValueError, match="frame 3"):
        m.encode(bad)
    with pytest.raises(gdpnet.Cancelled):
        m.train(d, epochs=2, batch=4, cancel=lambda: True)
    c = gdpnet.MGCNConfig()
    c.filters = [8] * 6
    with pytest.raises(ValueError, match="levels"):
        gdpnet.MGCN(c, hierarchy)
    with pytest.raises(ValueError, match="unknown field"):
        gdpnet.MGCNConfig.from_json('{"latnet": 3}')


def test_loader_refuses_bad_files(tmp_path, hierarchy, small_config):
    m = gdpnet.MGCN(small_config, hierarchy)
    p = tmp_path / "m.safetensors"
    m.save(str(p))
    data = p.read_bytes()
    (tmp_path / "cut.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(gdpnet.FormatError, match="cut.safetensors"):
        gdpnet.MGCN.load(str(tmp_path / "cut.safetensors"))
    (tmp_path / "other.safetensors").write_bytes(data.replace(b"gdpnet-mgcn", b"gdpnet-xxxx"))
    with pytest.raises(gdpnet.FormatError, match="format"):
        gdpnet.MGCN.load(str(tmp_path / "other.safetensors"))
