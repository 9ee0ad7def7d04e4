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
from blender_addon.core.mesh import maxdim

MESHES = Path(__file__).resolve().parents[2].parent / "shared" / "meshes"


def shared_mesh(name):
    path = MESHES / name
    if not path.exists():
        pytest.skip(f"../shared/meshes/{path.name} is absent (the sample meshes beside the checkout)")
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
    """The paper's Figure 1: the legs and the back are rough, the chest is smooth.

    Under the old rule of spec §2 the chest's median R was near 0 (1.6),
    but partly for a false reason: 46% of its vertices lie within 2 epsilon
    of a face the smoothing folds, and the folds' spikes of smoothed
    curvature clamped R to 0 there (39% of the chest was R = 0, 27% now).
    With the holes gone the chest's median is 7.1, still dark blue in the
    map and under the 2-means threshold (16), against 20.6 on the shins and
    13.9 on the back: the ordering of Figure 1, by a factor 2.9 and 1.9.
    """
    v, _, result = armadillo
    r = result.roughness
    reg = armadillo_regions(v)
    assert min(m.sum() for m in reg.values()) > 300
    med = {k: float(np.median(r[m])) for k, m in reg.items()}
    assert med["shins"] > 2.5 * med["chest"]
    assert med["back"] > 1.5 * med["chest"]
    rough = classify_rough(r)
    threshold = r[rough].min()
    assert med["chest"] < 0.5 * threshold < threshold < med["shins"]
    assert rough[reg["shins"]].mean() > 0.6
    assert rough[reg["chest"]].mean() < 0.25
    assert rough[reg["shins"]].mean() > 3 * rough[reg["chest"]].mean()


def test_armadillo_fold_holes_close():
    """Spec §2's fold guard on Armadillo: the smoothed curvature stays within the
    input's at >= 99.98% of the vertices under the new rule (0.2% exceed it
    under the old one), and fewer vertices get R = 0."""
    v, f = shared_mesh("armadillo.obj")
    new = compute_roughness(v, f)
    old = compute_roughness(v, f, dihedral="angle", fold_guard=False)
    spike = {k: (r.curvature_smoothed > r.curvature.max()).mean() for k, r in (("new", new), ("old", old))}
    assert spike["new"] <= 0.0002
    assert spike["old"] > 5 * spike["new"]
    assert (new.roughness == 0).mean() < 0.5 * (old.roughness == 0).mean()


def _dragon_needs_native():
    from blender_addon.core import shapes

    # The backend that ran a tiny map says whether the native kernel loads.
    if compute_roughness(*shapes.icosphere(1)).backend != "native":
        pytest.skip(
            "the dragon (437K vertices) takes minutes per map with the numpy backend; this test "
            "runs when the native kernel loads (scripts/fold_guard_maps.py runs it once)"
        )


def test_dragon_fold_holes_close():
    _dragon_needs_native()
    v, f = shared_mesh("dragon_vrip.ply")
    new = compute_roughness(v, f)
    # Measured once with scripts/fold_guard_maps.py on this 437K-vertex scan:
    # old rule 2.6% of the vertices above the input's maximum and R = 0
    # nearly everywhere; new rule 0.033% and 5.6%. An earlier 0.02% was
    # measured on a 100K copy of the dragon; this denser one folds more.
    assert (new.curvature_smoothed > new.curvature.max()).mean() <= 0.0005
    assert (new.roughness == 0).mean() < 0.10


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
    d = maxdim(v)
    rng = np.random.default_rng(0)
    noisy = compute_roughness(v + rng.uniform(-1, 1, v.shape) * 0.0015 * d, f).roughness
    assert np.percentile(clean, 95) < 0.15 * np.percentile(noisy, 95)
    assert np.median(clean) < 0.05 * np.median(noisy)
    # The same 2-means on the noisy copy would call most vertices rough; on
    # the clean part the rough cluster holds only a thin band at the features.
    assert classify_rough(clean).mean() < 0.25
