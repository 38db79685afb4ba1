"""gdpnet.demo_head(): the region labels a renderer colours the head with."""
import numpy as np

import gdpnet

NAMES = ["skin", "lips", "brows", "eye_white", "iris", "pupil"]


def test_regions_label_every_vertex():
    h = gdpnet.demo_head()
    regions, names = h["regions"], h["region_names"]
    assert names == NAMES
    assert regions.dtype == np.uint8 and regions.shape == (len(h["vertices"]),)
    counts = np.bincount(regions, minlength=len(names))
    assert len(counts) == len(names) and (counts > 0).all(), dict(zip(names, counts))
    assert (regions[np.asarray(h["mouth_loop"])] == names.index("lips")).all()


def test_regions_sit_on_the_features():
    h = gdpnet.demo_head()
    v, regions, names = h["vertices"], h["regions"], h["region_names"]
    at = {name: v[regions == i] for i, name in enumerate(names)}
    loop = v[np.asarray(h["mouth_loop"])]
    assert abs(at["lips"][:, 1].mean() - loop[:, 1].mean()) < 0.004  # around the mouth
    for eye in ("eye_white", "iris", "pupil"):
        assert at[eye][:, 1].min() > loop[:, 1].max() + 0.05  # well above the mouth
        assert abs(at[eye][:, 0].mean()) < 1e-4  # one each side
        assert at[eye][:, 1].max() < at["brows"][:, 1].min()  # below the brows
