"""Spec §2's fold guard closes the fold holes of a generated mesh built to fold.

The adaptive smoothing folds a few faces of dense, uneven meshes. Under the
old rule (``dihedral="angle"``, no fold guard) a folded pair of faces reads
nearly pi, the smoothed curvature spikes far above anything on the input,
the 2 epsilon average spreads the spike and ``R = max(AC - AC_s, 0)`` is
clamped to 0 over a round hole. The new default (``asin(sin theta)`` and
``beta = 0`` on faces that turned by 60 degrees or more) closes the holes.
The same on the shared scans is in ``test_real_meshes.py``.
"""

import numpy as np
import pytest

from blender_addon.core import MeshTopology, compute_roughness, shapes
from blender_addon.core.mesh import FOLD_COS, dihedral_angles, oriented_face_normals

EPS = 0.03
OLD = dict(dihedral="angle", fold_guard=False)


@pytest.fixture(scope="module")
def folding():
    v, f = shapes.folding_sphere(epsilon=EPS)
    return v, f, compute_roughness(v, f, epsilon=EPS), compute_roughness(v, f, epsilon=EPS, **OLD)


def spikes(result):
    """The vertices whose smoothed curvature exceeds anything on the input."""
    return result.curvature_smoothed > result.curvature.max()


def test_the_generated_mesh_does_fold(folding):
    v, f, new, old = folding
    topo = MeshTopology.build(len(v), f)
    n, _, _ = oriented_face_normals(topo, v)
    n_s, _, _ = oriented_face_normals(topo, new.smoothed_vertices)
    folded = np.einsum("ij,ij->i", n, n_s) < FOLD_COS
    assert folded.sum() >= 3
    # Under the old rule the folds make spikes: what this file is about.
    assert spikes(old).sum() >= 3


def test_new_rule_keeps_the_smoothed_curvature_within_the_inputs(folding):
    _, _, new, old = folding
    assert spikes(new).mean() <= 0.0002  # >= 99.98% of the vertices
    assert spikes(new).sum() < spikes(old).sum()


def test_no_holes_around_the_old_rules_spikes(folding):
    v, _, new, old = folding
    near = np.zeros(len(v), dtype=bool)
    for s in np.flatnonzero(spikes(old)):
        near |= np.linalg.norm(v - v[s], axis=1) < 2 * new.epsilon
    assert near.sum() > 20
    # The whole sphere is noisy: R > 0 nearly everywhere, except in the old rule's holes.
    hole_old = (old.roughness[near] == 0).mean()
    hole_new = (new.roughness[near] == 0).mean()
    assert hole_old > 0.5, hole_old
    assert hole_new < 0.10, hole_new


def test_old_rule_is_reachable(folding):
    v, f, new, old = folding
    # The noise folds some input triangles too, as in some scans: the
    # conventions then differ on the input already.
    topo = MeshTopology.build(len(v), f)
    angle = dihedral_angles(topo, v, convention="angle")
    assert np.abs(angle).max() > np.pi / 2
    np.testing.assert_allclose(dihedral_angles(topo, v), np.arcsin(np.sin(angle)), atol=1e-15)
    # The smoothing does not depend on the rule; the curvatures and R do.
    np.testing.assert_array_equal(old.smoothed_vertices, new.smoothed_vertices)
    assert not np.allclose(old.curvature_smoothed, new.curvature_smoothed)
    assert (old.roughness == 0).sum() > (new.roughness == 0).sum()
    guard_only = compute_roughness(v, f, epsilon=EPS, dihedral="angle")
    assert not np.allclose(guard_only.curvature_smoothed, old.curvature_smoothed)
    np.testing.assert_array_equal(guard_only.curvature, old.curvature)


def test_fold_guard_zeroes_the_edges_of_a_turned_face():
    # A hinge of two faces; the smoothed copy turns the second face by 90 degrees.
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0]], float)
    f = np.array([[0, 1, 2], [1, 0, 3]])
    topo = MeshTopology.build(4, f)
    turned = v.copy()
    turned[3] = [0.5, 0, -1]  # the second face now stands vertical: a 90 degree turn
    beta = dihedral_angles(topo, turned, reference=v)
    assert np.all(beta == 0)
    unguarded = dihedral_angles(topo, turned, reference=v, fold_guard=False)
    assert np.abs(unguarded).max() == pytest.approx(np.pi / 2)
    slight = v.copy()
    slight[3] = [0.5, -1, -0.5]  # 26.6 degrees: under the guard's 60
    np.testing.assert_allclose(dihedral_angles(topo, slight, reference=v), dihedral_angles(topo, slight), atol=0)
