"""The core of the roughness add-on: numpy, and no bpy, bmesh or mathutils here.

Everything in this package takes arrays and gives arrays, so it can be
imported, tested and benchmarked in a plain Python that has numpy. The
window sums run in a small C kernel (:mod:`.native`, loaded with ctypes)
where it loads, else in numpy (:mod:`.window_sums`).
"""

from .. import _requires  # noqa: F401  (one line, not a traceback, without numpy)
from .averaging import average_curvature
from .curvature import mesh_curvature, normal_cycle_curvature, principal_curvatures
from .distance import SurfaceDistance, closest_points, hausdorff_mean, surface_distance
from .io import MeshFormatError, load_mesh, save_obj, save_off, save_ply
from .masking import classify_rough, equal_count_masks, masking_noise, two_means_1d
from .mesh import MeshError, MeshTopology, dihedral_angles, maxdim, validate_mesh
from .msdm2 import MSDM2Result, msdm2
from .params import ALGORITHM_VERSION, ParameterError, RoughnessParams
from .roughness import ComputationCancelled, RoughnessError, RoughnessResult, cancels, compute_roughness
from .smoothing import adaptive_smoothing, laplacian_smoothing
from .windows import iter_local_windows, local_window

__all__ = [
    "ALGORITHM_VERSION",
    "ParameterError",
    "RoughnessParams",
    "cancels",
    "MSDM2Result",
    "SurfaceDistance",
    "classify_rough",
    "closest_points",
    "equal_count_masks",
    "hausdorff_mean",
    "masking_noise",
    "msdm2",
    "save_obj",
    "save_off",
    "save_ply",
    "surface_distance",
    "two_means_1d",
    "ComputationCancelled",
    "MeshError",
    "MeshFormatError",
    "MeshTopology",
    "RoughnessError",
    "RoughnessResult",
    "adaptive_smoothing",
    "average_curvature",
    "compute_roughness",
    "dihedral_angles",
    "iter_local_windows",
    "laplacian_smoothing",
    "load_mesh",
    "local_window",
    "maxdim",
    "mesh_curvature",
    "normal_cycle_curvature",
    "principal_curvatures",
    "validate_mesh",
]
