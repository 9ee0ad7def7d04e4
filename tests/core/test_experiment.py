"""The masking experiment: the same draw on both clusters, one JSON schema."""

import json

import numpy as np
import pytest

from blender_addon.core.experiment import SCHEMA, masking_experiment, noise_masks
from blender_addon.core.shapes import feature_shape


@pytest.fixture(scope="module")
def shape():
    vertices, faces, _ = feature_shape(10, epsilon=0.05)
    # A vertex no face uses: it is in neither cluster and never moves.
    vertices = np.vstack([vertices, [[9.0, 9.0, 9.0]]])
    rng = np.random.default_rng(1)
    roughness = rng.random(len(vertices))
    return vertices, faces, roughness


def test_each_variant_moves_only_its_cluster_with_one_draw(shape):
    v, f, r = shape
    rep = masking_experiment(v, f, r, amplitude=0.01, seed=3, measure=False)
    rough_moved = np.any(rep.variants["cluster"]["rough"].vertices != v, axis=1)
    smooth_moved = np.any(rep.variants["cluster"]["smooth"].vertices != v, axis=1)
    assert not (rough_moved & smooth_moved).any()
    assert rough_moved.sum() == rep.n_rough and smooth_moved.sum() == rep.n_smooth
    assert not rough_moved[-1] and not smooth_moved[-1]
    assert rep.n_unreferenced == 1 and rep.n_rough + rep.n_smooth == len(v) - 1
    # The same seed draws the same vector for a vertex whichever cluster is noised.
    both = rep.variants["cluster"]["rough"].vertices.copy()
    both[smooth_moved] = rep.variants["cluster"]["smooth"].vertices[smooth_moved]
    a = 0.01 * rep.maxdim
    assert np.all(np.abs(both - v)[:-1] <= a) and np.any(np.abs(both - v)[:-1] > 0.5 * a)


def test_equal_count_moves_as_many_vertices_on_each_side(shape):
    v, f, r = shape
    rep = masking_experiment(v, f, r, selections=("equal_count",), measure=False)
    pair = rep.variants["equal_count"]
    assert pair["rough"].moved == pair["smooth"].moved == min(rep.n_rough, rep.n_smooth)


def test_zero_amplitude_measures_zero_distortion(shape):
    v, f, r = shape
    rep = masking_experiment(v, f, r, amplitude=0.0, selections=("cluster",))
    for mesh in rep.variants["cluster"].values():
        assert mesh.hausdorff_mean == 0.0 and mesh.msdm2 == pytest.approx(0.0, abs=1e-12)


def test_as_dict_is_the_documented_json_schema(shape):
    v, f, r = shape
    rep = masking_experiment(v, f, r, amplitude=0.002, seed=0)
    data = json.loads(json.dumps(rep.as_dict()))
    assert data["schema"] == SCHEMA
    assert set(data) == {
        "schema",
        "amplitude",
        "amplitude_model_units",
        "seed",
        "maxdim",
        "clusters",
        "variants",
        "units",
    }
    assert set(data["clusters"]) == {"rough", "smooth", "unreferenced", "rough_share", "threshold"}
    assert set(data["variants"]) == {"cluster", "equal_count"}
    for entry in data["variants"].values():
        assert set(entry) == {"rough", "smooth", "msdm2_rough_over_smooth", "hausdorff_rough_over_smooth"}
        for side in ("rough", "smooth"):
            assert set(entry[side]) == {
                "moved_vertices",
                "hausdorff_mean",
                "hausdorff_mean_model_units",
                "hausdorff_max",
                "msdm2",
                "seconds",
            }
            assert entry[side]["hausdorff_mean"] > 0 and entry[side]["msdm2"] > 0
    assert data["amplitude_model_units"] == pytest.approx(0.002 * data["maxdim"])


def test_unknown_selection_is_a_clear_error(shape):
    v, f, r = shape
    with pytest.raises(ValueError, match="unknown selection"):
        noise_masks(np.zeros(len(v), bool), np.ones(len(v), bool), "half")
