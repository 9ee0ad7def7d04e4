"""Spec §2, Orientation: the map does not depend on how the faces are wound.

A face stored with the opposite winding used to give its three edges a
dihedral angle of nearly pi. The normals are now compared as if the faces
were consistently oriented, so flipping faces changes nothing but round-off.
"""

from pathlib import Path

import numpy as np
import pytest

from blender_addon.core import MeshTopology, compute_roughness, dihedral_angles, load_mesh, shapes

MESHES = Path(__file__).resolve().parents[2].parent / "shared" / "meshes"


def flip(faces, which):
    out = faces.copy()
    out[which] = out[which][:, [0, 2, 1]]
    return out


def random_flip(faces, share, seed=0):
    rng = np.random.default_rng(seed)
    which = rng.choice(len(faces), size=max(1, int(share * len(faces))), replace=False)
    return flip(faces, which)


def assert_same_map(a, b):
    # The faces are the same, only the winding of some differs: the
    # arithmetic is the same up to the order of three cross-product terms.
    np.testing.assert_allclose(a.curvature, b.curvature, rtol=0, atol=1e-9 * a.curvature.max())
    np.testing.assert_allclose(a.roughness, b.roughness, rtol=0, atol=1e-9 * a.roughness.max())


@pytest.fixture(scope="module")
def noisy_sphere():
    v, f = shapes.icosphere(4)
    v = shapes.displace(v, f, np.ones(len(v), bool), 0.004, 0.03, seed=3)
    return v, f, compute_roughness(v, f)


def test_one_percent_of_the_faces_flipped_gives_the_same_map(noisy_sphere):
    v, f, clean = noisy_sphere
    assert clean.roughness.max() > 1
    assert_same_map(clean, compute_roughness(v, random_flip(f, 0.01)))


def test_bimba_with_one_percent_of_its_faces_flipped():
    path = MESHES / "bimba_original.off"
    if not path.exists():
        pytest.skip(f"../shared/meshes/{path.name} is absent (the sample meshes beside the checkout)")
    v, f = load_mesh(path)
    clean = compute_roughness(v, f)
    flipped = compute_roughness(v, random_flip(f, 0.01, seed=1))
    assert_same_map(clean, flipped)


def test_the_whole_mesh_flipped_gives_the_same_map(noisy_sphere):
    v, f, clean = noisy_sphere
    assert_same_map(clean, compute_roughness(v, f[:, [0, 2, 1]]))


def test_majority_keeps_its_winding():
    v, f = shapes.icosphere(2)
    which = np.arange(0, len(f), 7)
    topo = MeshTopology.build(len(v), flip(f, which))
    assert np.array_equal(np.flatnonzero(topo.face_flip), which)
    # The convex sphere reads convex: the majority of its faces point outwards.
    assert (dihedral_angles(topo, v) > 0).all()


def test_two_components_wound_differently():
    a, fa = shapes.icosphere(3)
    b, fb = shapes.icosphere(3)
    a = shapes.displace(a, fa, np.ones(len(a), bool), 0.004, 0.05, seed=1)
    b = a + [3.0, 0.0, 0.0]
    v = np.concatenate([a, b])
    f_same = np.concatenate([fa, fb + len(a)])
    f_mixed = np.concatenate([fa, fb[:, [0, 2, 1]] + len(a)])
    topo = MeshTopology.build(len(v), f_mixed)
    # Each component is consistent on its own: nothing to flip.
    assert not topo.face_flip.any()
    beta = dihedral_angles(topo, v)
    beta_same = dihedral_angles(MeshTopology.build(len(v), f_same), v)
    # The inward-wound component reads concave (the sign follows each
    # component's own winding); C is unsigned, so the map is the same.
    ne = len(MeshTopology.build(len(a), fa).edges)
    np.testing.assert_allclose(beta[:ne], beta_same[:ne], atol=1e-12)
    np.testing.assert_allclose(beta[ne:], -beta_same[ne:], atol=1e-12)
    assert_same_map(compute_roughness(v, f_same), compute_roughness(v, f_mixed))


def test_non_orientable_strip_does_not_crash():
    # A Moebius strip: no winding makes it consistent; the map is still finite.
    n, w = 96, 6
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    s = np.linspace(-0.3, 0.3, w)
    tt, ss = np.meshgrid(t, s, indexing="ij")
    x = (1 + ss * np.cos(tt / 2)) * np.cos(tt)
    y = (1 + ss * np.cos(tt / 2)) * np.sin(tt)
    z = ss * np.sin(tt / 2)
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    faces = []
    for i in range(n):
        for j in range(w - 1):
            i2 = (i + 1) % n
            # The strip closes with a half twist: row j meets row w-1-j.
            j2, j3 = (j, j + 1) if i2 else (w - 1 - j, w - 2 - j)
            a, b, c, d = i * w + j, i * w + j + 1, i2 * w + j2, i2 * w + j3
            faces += [[a, c, b], [b, c, d]]
    f = np.array(faces)
    topo = MeshTopology.build(len(v), f)
    assert (topo.edge_faces[:, 0] >= 0).sum() == len(f) * 3 // 2 - n
    result = compute_roughness(v, f, epsilon=0.02, curvature_radius=0.02)
    assert np.isfinite(result.roughness).all() and np.isfinite(result.curvature).all()
    # Away from the one seam where the search's two fronts meet, the strip
    # reads as the smooth twisted band it is: no edge of nearly pi.
    assert np.median(np.abs(dihedral_angles(topo, v))) < 0.2
