"""The headless main job: the paper's Figure 7 (visual masking) as PNG and JSON.

    python -m blender_addon.demo [--mesh FILE] [--output-dir out/demo] [--epsilon 1]
                                 [--amplitude 0.15] [--variant cluster|equal_count] [--seed 0]
    blender --background --python-exit-code 1 --python blender_addon/demo.py -- [same options]

It needs Blender's Python API: the ``bpy`` module (``pip install bpy``) or a
Blender binary.  Without ``--mesh`` it uses a mesh the project generates,
:func:`.core.shapes.feature_shape`: a closed cylinder with sharp rims, a
smooth side, flat caps and a noisy patch on the side facing the camera.

What it does, with the add-on's own code (:mod:`.tasks.figure`, what the
"Masking Demo" button runs):

1. loads the mesh into a Blender object (the file's vertex order is kept; a
   file is taken as Y-up and turned Z-up, as Blender's importers do);
2. computes the roughness map, classifies the vertices (exact 2-means),
   builds the Figure-7 scene: the classes, the same noise on the smooth
   cluster and on the rough cluster, labelled with their Hausdorff mean
   distance and MSDM2;
3. measures the other variant too (whole clusters / equal counts), so that
   the JSON holds both;
4. writes to the output folder:

   - ``figure7.png``: the three copies (Workbench render);
   - ``roughness.png``: the roughness map (dark blue smooth, red rough);
   - ``masking.json``: the masking experiment's report
     (:meth:`.core.experiment.MaskingReport.as_dict`, the schema the README
     documents: for both variants, the Hausdorff mean distance relative to
     the bounding-box side and MSDM2 of the rough- and the smooth-noised
     mesh, the cluster sizes), with the mesh, the settings and the timings;
   - ``roughness.npz``: the map (``roughness``, ``rough``, ``vertices``,
     ``faces``, ...);
   - ``figure7.blend`` with ``--blend``.

Exit code 0 on success, 1 on failure, 2 on a usage error.
"""

import argparse
import json
import os
import sys
import time

if not __package__:
    # Run as a script (``blender --python blender_addon/demo.py``): make the
    # folder above this one importable, then import the package by its name.
    _HERE = os.path.dirname(os.path.abspath(__file__))
    if sys.path and os.path.abspath(sys.path[0] or ".") == _HERE:
        del sys.path[0]
    if os.path.dirname(_HERE) not in sys.path:
        sys.path.insert(0, os.path.dirname(_HERE))
    __package__ = os.path.basename(_HERE)

from . import _requires  # noqa: F401  (one line, not a traceback, without numpy)

# isort: split
import numpy as np

from .batch.outputs import atomic_output

#: Size of the generated mesh: feature_shape(DEMO_SHAPE_N), 6 n^2 + 2 vertices (75,266): the
#: smallest n whose mean edge (0.92% of the box) is under the default epsilon of 1%, so the
#: demo's own mesh is not in the coarse regime it warns about (n = 64: 1.60%).
DEMO_SHAPE_N = 112
#: The paper's numbers on the Lion (Figure 7), for comparison in the JSON.
PAPER_LION = {"hausdorff_mean": {"rough": 0.71e-3, "smooth": 0.66e-3}, "msdm": {"rough": 0.36, "smooth": 0.42}}


class DemoError(Exception):
    """A failure with a message for the user (exit code 1)."""


def build_parser():
    p = argparse.ArgumentParser(
        prog="python -m blender_addon.demo",
        description="The paper's Figure 7: the same noise on the rough and on the smooth "
        "cluster of a mesh, rendered and measured (Hausdorff mean distance, "
        "MSDM2). Needs bpy (pip install bpy) or a Blender binary.",
    )
    p.add_argument(
        "--mesh",
        help="OFF, OBJ or PLY file (default: a generated mesh with smooth parts, sharp edges and a rough region)",
    )
    p.add_argument(
        "--output-dir", "-o", default=os.path.join("out", "demo"), help="where the outputs go (default: out/demo)"
    )
    p.add_argument(
        "--epsilon",
        type=float,
        default=1.0,
        help="roughness scale, %% of the bounding-box side (default 1, the paper's)",
    )
    p.add_argument(
        "--amplitude",
        type=float,
        default=0.15,
        help="noise amplitude, %% of the bounding-box side (default 0.15, the paper's)",
    )
    p.add_argument(
        "--variant",
        choices=("cluster", "equal_count"),
        default="cluster",
        help="what figure7.png shows: noise on the whole clusters (the paper's "
        "experiment, default) or on the same number of vertices drawn from "
        "each; the JSON has both",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.add_argument(
        "--up", choices=("Y", "Z"), default="Y", help="up axis of the mesh file (default Y, as OBJ/OFF/PLY usually are)"
    )
    p.add_argument(
        "--turn",
        type=float,
        default=0.0,
        help="turn the mesh by this many degrees about the up axis before the figure (e.g. 180 to see the other side)",
    )
    p.add_argument("--width", type=int, default=1800, help="width of figure7.png in pixels")
    p.add_argument(
        "--shape-n",
        type=int,
        default=DEMO_SHAPE_N,
        help="resolution of the generated mesh (6 n^2 + 2 vertices; default %d)" % DEMO_SHAPE_N,
    )
    p.add_argument("--blend", action="store_true", help="also save figure7.blend")
    return p


def _argv(argv):
    if argv is not None:
        return list(argv)
    if "--" in sys.argv:  # blender ... --python demo.py -- options
        return sys.argv[sys.argv.index("--") + 1 :]
    if os.path.basename(sys.argv[0]).startswith("blender"):
        return []
    return sys.argv[1:]


def _register(bpy):
    """Register the add-on's classes unless a copy already is."""
    if hasattr(bpy.types, "MESH_OT_roughness_masking_demo") and hasattr(bpy.types.Scene, "roughness"):
        return
    from . import register

    register()


def _load(bpy, args, core, bridge):
    """The mesh object of the run and a description of its origin."""
    import math

    scene = bpy.context.scene
    if args.mesh:
        path = os.path.abspath(args.mesh)
        if not os.path.isfile(path):
            raise DemoError("no such mesh file: %s" % path)
        try:
            vertices, faces = core.load_mesh(path)
        except Exception as exc:  # the reader names file and line
            raise DemoError(str(exc)) from exc
        name = os.path.splitext(os.path.basename(path))[0]
        origin = path
        rotation = (math.pi / 2, 0.0, 0.0) if args.up == "Y" else (0.0, 0.0, 0.0)
    else:
        from .core.shapes import feature_shape

        vertices, faces, _ = feature_shape(args.shape_n, epsilon=args.epsilon / 100.0)
        name = "feature_shape"
        origin = "generated: core.shapes.feature_shape(n=%d, epsilon=%g)" % (args.shape_n, args.epsilon / 100.0)
        # The noisy patch is around +x; turn it towards the camera (-y).
        rotation = (0.0, 0.0, -math.pi / 2)
    obj = bridge.new_mesh_object(name, vertices, faces, scene.collection)
    obj.rotation_mode = "XYZ"
    # Blender's XYZ Euler turns about x first, then about the world's z (up).
    obj.rotation_euler = (rotation[0], rotation[1], rotation[2] + math.radians(args.turn))
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj, origin


def coarse_warnings(name, state, epsilon):
    """The coarse-mesh warning the panel and the batch give (mean edge longer
    than epsilon, with what to do), as a list of zero or one line."""
    from .core.coarse import coarse_warning
    from .core.mesh import MeshTopology, maxdim, mean_edge_length

    topology = MeshTopology.build(len(state.vertices), state.faces)
    mean_edge = mean_edge_length(topology, state.vertices) / maxdim(state.vertices, state.valid)
    return [coarse_warning(name, mean_edge, epsilon)] if mean_edge > epsilon else []


def _write_json(path, data):
    # Through a new file in a private folder, renamed when complete: never
    # through a link planted at the name (the batch's own writer).
    with atomic_output(path) as tmp:
        with open(tmp, "w") as fh:
            json.dump(data, fh, indent=2)
            fh.write("\n")


def _render(figure, scene, path):
    """Render ``scene`` to the PNG ``path`` through an exclusive temporary (Blender writes through links)."""
    with atomic_output(path) as tmp:
        figure.render_scene(scene, tmp)
    return path


def _save_map(out_dir, state, classes, settings, epsilon_percent):
    """roughness.npz: the map, the clusters, the mesh and the settings that made them."""
    npz = os.path.join(out_dir, "roughness.npz")
    with atomic_output(npz) as tmp:
        np.savez_compressed(
            tmp,
            roughness=state.roughness,
            rough=classes.rough,
            smooth=classes.smooth,
            valid=state.valid,
            vertices=state.vertices,
            faces=state.faces,
            epsilon=epsilon_percent / 100.0,
            curvature_radius=settings.curvature_radius_percent / 100.0,
            iterations=settings.iterations,
        )
    return npz


def run(args):
    try:
        import bpy
    except ImportError as exc:
        raise DemoError(
            "the demo needs Blender's Python API: run it with a Python that has the "
            "bpy module (pip install bpy==5.0.1, or scripts/demo.sh), or with "
            "blender --background --python blender_addon/demo.py -- ..."
        ) from exc
    from . import bridge, core
    from .tasks import clusters as classify
    from .tasks import figure

    t_start = time.perf_counter()

    out_dir = os.path.abspath(args.output_dir)
    os.makedirs(out_dir, exist_ok=True)
    # An empty scene; read_homefile keeps the preferences and the enabled
    # add-ons (read_factory_settings would disable an installed copy).
    bpy.ops.wm.read_homefile(use_empty=True)
    _register(bpy)
    scene = bpy.context.scene
    settings = scene.roughness
    settings.epsilon_percent = args.epsilon
    settings.masking_amplitude_percent = args.amplitude
    settings.masking_seed = args.seed
    variant = args.variant.upper()
    settings.demo_variant = variant
    timings = {}

    t0 = time.perf_counter()
    obj, origin = _load(bpy, args, core, bridge)
    timings["load"] = time.perf_counter() - t0
    print("mesh: %s (%d vertices, %d faces)" % (origin, len(obj.data.vertices), len(obj.data.polygons)))

    t0 = time.perf_counter()
    try:
        state = classify.ensure_roughness(bpy.context, obj, settings=settings)
    except classify.MaskingError as exc:
        raise DemoError(str(exc)) from exc
    timings["roughness"] = time.perf_counter() - t0
    classes = classify.classify_state(state)
    warnings = coarse_warnings(obj.name, state, args.epsilon / 100.0)
    for line in warnings:
        print("warning: " + line)

    other = "EQUAL_COUNT" if variant == "CLUSTER" else "CLUSTER"
    outputs = {}
    figures = {}
    for v in (variant, other):
        png = "figure7.png" if v == variant else "figure7_%s.png" % v.lower()
        t0 = time.perf_counter()
        try:
            fig = figure.build_figure7(
                bpy.context, obj, args.amplitude, args.seed, v, settings=settings, resolution_width=args.width
            )
        except classify.MaskingError as exc:
            raise DemoError(str(exc)) from exc
        timings["figure7_%s_scene_and_measures" % v.lower()] = time.perf_counter() - t0
        t0 = time.perf_counter()
        outputs[png] = _render(figure, bpy.data.scenes[fig.scene_name], os.path.join(out_dir, png))
        timings["render_" + png] = time.perf_counter() - t0
        figures[v] = fig
    figure.store_figure(settings, figures[variant])

    t0 = time.perf_counter()
    rough_scene = figure.build_roughness_view(bpy.context, obj, epsilon_percent=args.epsilon)
    outputs["roughness.png"] = _render(figure, rough_scene, os.path.join(out_dir, "roughness.png"))
    timings["render_roughness"] = time.perf_counter() - t0

    outputs["roughness.npz"] = _save_map(out_dir, state, classes, settings, args.epsilon)

    if args.blend:
        blend = os.path.join(out_dir, "figure7.blend")
        bpy.ops.wm.save_as_mainfile(filepath=blend, copy=True, check_existing=False)
        outputs["figure7.blend"] = blend

    # One experiment, both variants: the schema of core.experiment, plus the run's context.
    report = figures[variant].report
    for made in figures.values():
        report.variants.update(made.report.variants)
    timings["total"] = time.perf_counter() - t_start
    data = report.as_dict()
    data.update(
        {
            "mesh": origin,
            "vertices": int(len(state.vertices)),
            "faces": int(len(state.faces)),
            "blender": bpy.app.version_string,
            "settings": {
                "epsilon_percent": args.epsilon,
                "curvature_radius_percent": float(settings.curvature_radius_percent),
                "iterations": int(settings.iterations),
                "amplitude_percent": args.amplitude,
                "seed": args.seed,
                "figure_variant": variant.lower(),
            },
            "paper_lion": PAPER_LION,
            "warnings": warnings,
            "timings_seconds": timings,
            "outputs": outputs,
        }
    )
    outputs["masking.json"] = os.path.join(out_dir, "masking.json")
    _write_json(outputs["masking.json"], data)
    return data


def _print_summary(data):
    print()
    print("%-12s %-8s %10s %22s %8s" % ("variant", "noise on", "vertices", "Hausdorff mean (x D)", "MSDM2"))
    for name, entry in data["variants"].items():
        for cluster in ("rough", "smooth"):
            e = entry[cluster]
            print(
                "%-12s %-8s %10s %22s %8.3f"
                % (
                    name,
                    cluster,
                    format(e["moved_vertices"], ","),
                    "%.3fe-3" % (1000 * e["hausdorff_mean"]),
                    e["msdm2"],
                )
            )
    c = data["clusters"]
    print(
        "clusters: %s rough (%.1f%%), %s smooth"
        % (format(c["rough"], ","), 100 * c["rough_share"], format(c["smooth"], ","))
    )
    print("paper (Lion): Hausdorff mean 0.71e-3 rough vs 0.66e-3 smooth, MSDM 0.36 vs 0.42")
    for line in data["warnings"]:
        print("warning: " + line)
    print("total %.1f s" % data["timings_seconds"]["total"])
    print("outputs:")
    for path in data["outputs"].values():
        print("  %s" % path)


def main(argv=None):
    parser = build_parser()
    try:
        args = parser.parse_args(_argv(argv))
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.amplitude < 0 or args.epsilon <= 0 or args.width < 64 or args.shape_n < 4:
        parser.print_usage(sys.stderr)
        print("error: --epsilon must be > 0, --amplitude >= 0, --width >= 64, --shape-n >= 4", file=sys.stderr)
        return 2
    try:
        data = run(args)
    except DemoError as exc:
        print("demo: error: %s" % exc, file=sys.stderr)
        return 1
    _print_summary(data)
    return 0


def _exit(code):
    """Leave with ``code``.  In the bpy module (no Blender binary around it)
    the outputs are written and flushed, then the process ends without
    Python's teardown: bpy 4.2 crashes there (SIGSEGV at exit once an add-on
    is registered, with or without this demo), which would turn a finished
    run into exit code 139.  Inside Blender, ``sys.exit`` as usual."""
    try:
        import bpy

        in_module = not bpy.app.binary_path
    except ImportError:
        in_module = False
    if in_module:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    if code:
        sys.exit(code)


if __name__ == "__main__":
    _exit(main())
