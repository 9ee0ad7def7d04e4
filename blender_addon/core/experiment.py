"""The visual-masking experiment of paper §6 (Figure 7), in one place.

The same seeded noise goes on the rough cluster and on the smooth cluster of
a mesh, and each noisy mesh is compared with the original by the Hausdorff
mean distance and MSDM2.  If the roughness map predicts masking, the noise on
the rough cluster should cost less MSDM2 than the same noise on the smooth
one, although both move the vertices by the same amount.

Two ways of choosing the noised vertices (spec §5):

- ``"cluster"``: every vertex of the cluster, the paper's experiment (the
  clusters differ in size, so the bigger one gets more noise);
- ``"equal_count"``: as many vertices as the smaller cluster has, drawn
  (seeded) from each cluster, the fair comparison.

:meth:`MaskingReport.as_dict` is the one JSON schema of the experiment, used
by the add-on's operator and demo and by the batch (documented in the
README's "Visual masking" section).
"""

import time
from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence

import numpy as np

from .distance import surface_distance
from .masking import equal_count_masks, masking_noise, two_means_1d
from .mesh import maxdim as bbox_maxdim
from .mesh import referenced_vertices
from .msdm2 import msdm2

#: Written into every report, so that readers of the JSON can tell versions apart.
SCHEMA = "mesh-roughness/masking/1"
TARGETS = ("rough", "smooth")
SELECTIONS = ("cluster", "equal_count")


@dataclass
class NoisedMesh:
    """One noisy copy: which vertices moved, and how far the result is from the original."""

    target: str  # "rough", "smooth" or "all"
    selection: str  # "cluster" or "equal_count"
    moved: int
    vertices: np.ndarray = field(repr=False)  # (N, 3) the noisy positions
    measured: bool = False
    hausdorff_mean: float = float("nan")  # over D, the larger of the two directions
    hausdorff_mean_model_units: float = float("nan")
    hausdorff_max: float = float("nan")  # over D
    msdm2: float = float("nan")
    seconds: float = 0.0

    def as_dict(self):
        out = {"moved_vertices": int(self.moved)}
        if self.measured:
            out.update(
                hausdorff_mean=self.hausdorff_mean,
                hausdorff_mean_model_units=self.hausdorff_mean_model_units,
                hausdorff_max=self.hausdorff_max,
                msdm2=self.msdm2,
            )
        out["seconds"] = self.seconds
        return out


def _ratio(a, b):
    return float(a / b) if b else float("nan")


@dataclass
class MaskingReport:
    """What :func:`masking_experiment` did and measured."""

    amplitude: float  # fraction of D
    seed: int
    maxdim: float  # D: the largest side of the bounding box of the used vertices
    n_rough: int
    n_smooth: int
    n_unreferenced: int
    threshold: float  # rough means roughness > threshold (NaN: no split)
    variants: Dict[str, Dict[str, NoisedMesh]]  # selection -> target -> noisy mesh

    @property
    def amplitude_model_units(self):
        return self.amplitude * self.maxdim

    def as_dict(self):
        n_valid = self.n_rough + self.n_smooth
        variants = {}
        for selection, pair in self.variants.items():
            entry = {target: mesh.as_dict() for target, mesh in pair.items()}
            r, s = pair.get("rough"), pair.get("smooth")
            if r is not None and s is not None and r.measured and s.measured:
                entry["msdm2_rough_over_smooth"] = _ratio(r.msdm2, s.msdm2)
                entry["hausdorff_rough_over_smooth"] = _ratio(r.hausdorff_mean, s.hausdorff_mean)
            variants[selection] = entry
        return {
            "schema": SCHEMA,
            "amplitude": self.amplitude,
            "amplitude_model_units": self.amplitude_model_units,
            "seed": self.seed,
            "maxdim": self.maxdim,
            "clusters": {
                "rough": self.n_rough,
                "smooth": self.n_smooth,
                "unreferenced": self.n_unreferenced,
                "rough_share": _ratio(self.n_rough, n_valid),
                "threshold": self.threshold,
            },
            "variants": variants,
            "units": "hausdorff_mean and hausdorff_max are relative to maxdim, "
            "*_model_units are not; msdm2 is the symmetric global MSDM2",
        }


def noise_masks(rough, valid, selection="cluster", seed=0):
    """``{"rough": mask, "smooth": mask}``: the vertices each variant moves."""
    if selection == "cluster":
        return {"rough": rough & valid, "smooth": valid & ~rough}
    if selection == "equal_count":
        r, s = equal_count_masks(rough, valid, seed=seed)
        return {"rough": r, "smooth": s}
    raise ValueError("unknown selection %r (expected one of %s)" % (selection, ", ".join(SELECTIONS)))


def noised_mesh(
    vertices, faces, mask, amplitude, seed=0, maxdim=None, measure=True, target="rough", selection="cluster"
):
    """The vertices of ``mask`` moved by :func:`.masking_noise`, measured against
    the original when ``measure`` (Hausdorff mean distance, MSDM2)."""
    t0 = time.perf_counter()
    noisy = masking_noise(vertices, mask, amplitude=amplitude, seed=seed, maxdim=maxdim)
    out = NoisedMesh(target, selection, int(mask.sum()), noisy)
    if measure:
        sd = surface_distance(vertices, faces, noisy, faces)
        out.measured = True
        out.hausdorff_mean = float(sd.mean_relative)
        out.hausdorff_mean_model_units = float(sd.mean)
        out.hausdorff_max = float(sd.max_relative)
        out.msdm2 = float(msdm2(vertices, faces, noisy, faces))
    out.seconds = time.perf_counter() - t0
    return out


def masking_experiment(
    vertices,
    faces,
    roughness,
    *,
    amplitude: float = 0.0015,
    seed: int = 0,
    selections: Sequence[str] = SELECTIONS,
    measure: bool = True,
    rough: Optional[np.ndarray] = None,
) -> MaskingReport:
    """The paper's masking experiment on one mesh.

    ``vertices`` (N, 3), ``faces`` (M, 3) and its ``roughness`` (N,); the
    rough cluster is the exact 1-D 2-means of the roughness over the vertices
    a face uses, unless ``rough`` (N,) bool is given.  ``amplitude`` is a
    fraction of ``D``, the largest side of the bounding box (the paper:
    0.0015); each component of each moved vertex is drawn uniformly in
    ``[-amplitude D, amplitude D]`` with ``seed``, the same draw for both
    clusters.  ``selections``: any of ``"cluster"`` and ``"equal_count"``.
    ``measure=False`` skips the distances (the noisy meshes only).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    valid = referenced_vertices(len(v), f)
    split = two_means_1d(np.asarray(roughness, dtype=np.float64), valid)
    if rough is None:
        rough = split.high
    rough = np.asarray(rough, dtype=bool) & valid
    d = bbox_maxdim(v, valid)
    variants = {}
    for selection in selections:
        masks = noise_masks(rough, valid, selection, seed)
        variants[selection] = {
            target: noised_mesh(v, f, masks[target], amplitude, seed, d, measure, target, selection)
            for target in TARGETS
        }
    return MaskingReport(
        float(amplitude),
        int(seed),
        float(d),
        int(rough.sum()),
        int((valid & ~rough).sum()),
        int(len(v) - valid.sum()),
        float(split.threshold),
        variants,
    )
