"""The roughness of the real meshes in ../shared/meshes, as the paper shows it.

These meshes are not in the repository (their licences forbid
redistribution): every test here skips with the reason when
``../shared/meshes`` is absent, as on a fresh clone.
"""

from pathlib import Path

import numpy as np
import pytest

from blender_addon.core import compute_roughness, load_mesh
from blender_addon.core.masking import classify_rough

MESHES = Path(__file__).resolve().parents[2].parent / "shared" / "meshes"


def shared_mesh(name):
    path = MESHES / name
    if not path.exists():
        pytest.skip(f"{path} is absent: the real meshes live in ../shared/meshes, beside the project")
    return load_mesh(path)


@pytest.fixture(scope="module")
def armadillo():
    v, f = shared_mesh("armadillo.obj")
    return v, f, compute_roughness(v, f, epsilon=0.01, curvature_radius=0.005)


def armadillo_regions(v):
    """Regions of the paper's Figure 1, by position (the model stands along +y, faces -z).

    Checked by rendering each mask: the chest is the two pectorals, the
    shins the lower legs down to the ankles, the ears the two ear tips
    (without the crest between them), the back the upper shell.
    """
    x, y, z = (v - (v.min(axis=0) + v.max(axis=0)) / 2).T
    top = y.max()
    return {
        "chest": (np.abs(x) < 0.12) & (y > 0.10) & (y < 0.20) & (z < 0),
        "shins": (y < -0.25) & (y > -0.40) & (np.abs(x) > 0.1),
        "ears": (y > top - 0.06) & (np.abs(x) > 0.04) & (np.abs(x) < 0.2),
        "back": (z > 0.1) & (np.abs(x) < 0.2) & (np.abs(y) < 0.2),
    }


def test_armadillo_legs_and_back_rough_chest_smooth(armadillo):
    v, _, result = armadillo
    r = result.roughness
    reg = armadillo_regions(v)
    assert min(m.sum() for m in reg.values()) > 300
    med = {k: float(np.median(r[m])) for k, m in reg.items()}
    assert med["shins"] > 5 * med["chest"]
    assert med["back"] > 3 * med["chest"]
    rough = classify_rough(r)
    assert rough[reg["shins"]].mean() > 0.7
    assert rough[reg["chest"]].mean() < 0.1


def test_armadillo_ears_are_edges_not_rough(armadillo):
    v, _, result = armadillo
    reg = armadillo_regions(v)
    ears = reg["ears"]
    # Sharp: the curvature is high there, and it survives the smoothing,
    # while the legs' noise does not...
    assert np.percentile(result.curvature[ears], 90) > 1.5 * np.percentile(result.curvature[reg["chest"]], 90)
    ac_s = result.average_curvature_smoothed
    assert np.median(ac_s[ears]) > 2 * np.median(ac_s[reg["shins"]])
    # ... so the roughness is low there.
    assert np.median(result.roughness[ears]) < 0.25 * np.median(result.roughness[reg["shins"]])
    assert classify_rough(result.roughness)[ears].mean() < 0.3


def test_fandisk_features_are_not_rough():
    v, f = shared_mesh("fandisk.obj")
    clean = compute_roughness(v, f).roughness
    d = float((v.max(axis=0) - v.min(axis=0)).max())
    rng = np.random.default_rng(0)
    noisy = compute_roughness(v + rng.uniform(-1, 1, v.shape) * 0.0015 * d, f).roughness
    assert np.percentile(clean, 95) < 0.15 * np.percentile(noisy, 95)
    assert np.median(clean) < 0.05 * np.median(noisy)
    # The same 2-means on the noisy copy would call most vertices rough; on
    # the clean part the rough cluster holds only a thin band at the features.
    assert classify_rough(clean).mean() < 0.25
