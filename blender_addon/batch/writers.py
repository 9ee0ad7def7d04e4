"""The per-mesh outputs: one writer per format, in a table, each writing
one mesh's result to a path; :func:`write_mesh_outputs` returns
``{format: path}`` of what it wrote."""

from __future__ import annotations

import json
from typing import Dict

import numpy as np

from .options import Options
from .outputs import Journal, atomic_output, mesh_outputs


def colors(values, valid, opts: Options, linear):
    from ..core.colormap import auto_range, roughness_colors

    if opts.color_range is not None:
        lo, hi = opts.color_range
    else:
        lo, hi = auto_range(values[valid] if valid.any() else values)
    out, _ = roughness_colors(values, lo, hi, linear=linear)
    return out


def write_ply(path, item, result, rough, valid, opts):
    from ..core.io import save_ply

    save_ply(path, item.vertices, item.faces, colors(result.roughness, valid, opts, False))


def write_npz(path, item, result, rough, valid, opts):
    arrays = dict(
        roughness=result.roughness,
        curvature=result.curvature,
        curvature_smoothed=result.curvature_smoothed,
        vertices=np.asarray(item.vertices, dtype=np.float64),
        faces=np.asarray(item.faces, dtype=np.int64),
        rough=np.asarray(rough, dtype=bool),
        epsilon=np.float64(opts.epsilon),
        curvature_radius=np.float64(opts.curvature_radius),
        iterations=np.int64(opts.iterations),
        maxdim=np.float64(result.maxdim),
    )
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def write_csv(path, item, result, rough, valid, opts):
    n = len(item.vertices)
    v = item.vertices
    table = np.column_stack(
        [
            np.arange(n),
            v[:, 0],
            v[:, 1],
            v[:, 2],
            result.roughness,
            result.curvature,
            result.curvature_smoothed,
            np.asarray(rough, dtype=np.int64),
        ]
    )
    with open(path, "w", newline="\n") as f:
        np.savetxt(
            f,
            table,
            fmt=["%d"] + ["%.9g"] * 6 + ["%d"],
            delimiter=",",
            comments="",
            header="index,x,y,z,roughness,curvature,curvature_smoothed,rough",
        )


#: ``{format: writer(path, item, result, rough, valid, opts)}``.
WRITERS = {"ply": write_ply, "npz": write_npz, "csv": write_csv}


def masking(item, result, rough, opts: Options, paths: Dict[str, str], journal: Journal):
    """The paper's masking experiment (spec §5, its distances §6) on the batch's clusters: the
    two noised meshes as PLY and the report's ``as_dict()`` as JSON; returns
    the :class:`~..core.experiment.MaskingReport`."""
    from ..core.experiment import masking_experiment
    from ..core.io import save_ply

    report = masking_experiment(
        item.vertices,
        item.faces,
        result.roughness,
        amplitude=opts.masking_amplitude,
        seed=opts.seed,
        selections=("cluster",),
        rough=rough,
    )
    for target, noised in report.variants["cluster"].items():
        with atomic_output(paths["noise_" + target], journal) as tmp:
            save_ply(tmp, noised.vertices, item.faces)
    with atomic_output(paths["masking"], journal) as tmp:
        with open(tmp, "w") as fh:
            json.dump(report.as_dict(), fh, indent=2)
    return report


def summary_figures(report):
    """The report flattened into the summary's masking columns."""
    rough, smooth = report.variants["cluster"]["rough"], report.variants["cluster"]["smooth"]
    return {
        "hausdorff_rough": rough.hausdorff_mean,
        "hausdorff_smooth": smooth.hausdorff_mean,
        "msdm2_rough": rough.msdm2,
        "msdm2_smooth": smooth.msdm2,
    }


def write_mesh_outputs(item, result, rough, valid, opts: Options, journal: Journal):
    """Every per-mesh output of ``item``; ``({kind: path}, the summary's masking
    columns or None)``."""
    paths = mesh_outputs(opts, item.base)
    written = {}
    for fmt, writer in WRITERS.items():
        if fmt in paths:
            with atomic_output(paths[fmt], journal) as tmp:
                writer(tmp, item, result, rough, valid, opts)
            written[fmt] = paths[fmt]
    figures = None
    if opts.masking:
        figures = summary_figures(masking(item, result, rough, opts, paths, journal))
        written.update((k, paths[k]) for k in ("noise_rough", "noise_smooth", "masking"))
    return written, figures
