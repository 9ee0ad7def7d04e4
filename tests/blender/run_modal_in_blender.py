"""The interactive path, in a Blender with a window (not ``--background``):
the operator invoked from the 3D view runs the core in a thread, driven by
its modal timer; the interface keeps running; Esc cancels and leaves the
mesh as it was; the view switches to the attribute colours.

Needs a display; on a headless machine run it under Xvfb:

    xvfb-run -a -s "-screen 0 1280x800x24" blender --factory-startup \\
        --enable-event-simulate --python-exit-code 1 \\
        --python tests/blender/run_modal_in_blender.py -- --result /tmp/modal.json

``--enable-event-simulate`` makes Blender ignore the real input, so the
script's simulated Esc is the only key press.  ``--python-exit-code 1``
makes an error in the script itself quit Blender instead of leaving its
window open.  The script writes its
findings as JSON to ``--result`` and quits; ``test_blender_binary.py`` reads
it.  Everything is driven from ``bpy.app.timers``, since the modal operator
only runs while Blender's event loop does.
"""

import json
import os
import sys
import time
import traceback

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, ROOT)

import blender_addon  # noqa: E402
from blender_addon.operators import compute  # noqa: E402  (active_job: the modal run)
from blender_addon.tasks import compute as compute_task  # noqa: E402

# The native kernel finishes this sphere before the timer samples the
# progress twice; the numpy backend takes long enough to watch the modal
# path (the kernel has tests of its own).
_core_compute = compute_task.compute_roughness
compute_task.compute_roughness = lambda *a, **k: _core_compute(*a, **dict(k, backend="numpy"))

argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
RESULT = argv[argv.index("--result") + 1] if "--result" in argv else None

out = {"errors": [], "runs": {}}
state = {"step": "start", "t0": 0.0, "samples": [], "ticks": 0}


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region


def roughness_values(obj):
    a = obj.data.attributes.get("roughness")
    if a is None:
        return None
    v = np.empty(len(obj.data.vertices), np.float32)
    a.data.foreach_get("value", v)
    return v


def invoke():
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        return sorted(bpy.ops.mesh.roughness_compute("INVOKE_DEFAULT"))


def finish(code=0):
    out["exit"] = code
    if RESULT:
        with open(RESULT, "w") as fh:
            json.dump(out, fh, indent=1)
    print("MODAL RESULT " + json.dumps(out), flush=True)
    bpy.ops.wm.quit_blender()


def tick():
    try:
        return step()
    except Exception:  # recorded, then quit
        out["errors"].append(traceback.format_exc())
        finish(1)
        return None


#: Give up (and quit, so that no Blender is left running) after this long.
WATCHDOG_SECONDS = 420


def step():
    s = state
    s["ticks"] += 1
    if time.perf_counter() - STARTED > WATCHDOG_SECONDS:
        if compute.active_job is not None:
            compute.active_job.cancel()
        out["errors"].append("watchdog: still at step %r after %d s" % (s["step"], WATCHDOG_SECONDS))
        finish(1)
        return None
    job = compute.active_job
    if s["step"] == "start":
        blender_addon.register()
        bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=7, radius=1.0)
        obj = bpy.context.active_object
        obj.name = "Sphere"
        me = obj.data
        co = np.empty(3 * len(me.vertices), np.float32)
        me.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        rough = co[:, 0] > 0.3
        rng = np.random.default_rng(0)
        co[rough] *= 1.0 + rng.uniform(-0.004, 0.004, (rough.sum(), 1))
        me.vertices.foreach_set("co", co.ravel())
        me.update()
        out["vertices"] = len(me.vertices)
        win, area, region = view3d()
        area.spaces.active.shading.type = "WIREFRAME"
        out["runs"]["full"] = {"invoke": invoke()}
        s.update(step="full", t0=time.perf_counter(), samples=[])
        return 0.05

    if s["step"] == "full":
        if job is not None:
            s["samples"].append(round(job.fraction, 4))
            return 0.05
        run = out["runs"]["full"]
        run["seconds"] = time.perf_counter() - s["t0"]
        run["samples"] = s["samples"]
        obj = bpy.data.objects["Sphere"]
        values = roughness_values(obj)
        run["written"] = values is not None
        run["max"] = float(values.max()) if values is not None else None
        run["active_color"] = (
            obj.data.color_attributes.active_color.name if obj.data.color_attributes.active_color else None
        )
        win, area, region = view3d()
        shading = area.spaces.active.shading
        run["shading"] = [shading.type, shading.color_type]
        run["has_result"] = bpy.context.scene.roughness.compute_result.done
        s["first_values"] = values
        # Second run, cancelled with Esc once it is under way.
        bpy.context.scene.roughness.epsilon_percent = 2.0
        out["runs"]["cancel"] = {"invoke": invoke()}
        s.update(step="cancel", t0=time.perf_counter(), samples=[], esc=False)
        return 0.05

    if s["step"] == "cancel":
        if job is not None:
            s["samples"].append(round(job.fraction, 4))
            if not s["esc"] and job.fraction > 0.15:
                win, _, _ = view3d()
                win.event_simulate(type="ESC", value="PRESS")
                win.event_simulate(type="ESC", value="RELEASE")
                s["esc"] = True
                out["runs"]["cancel"]["esc_at"] = job.fraction
            return 0.05
        run = out["runs"]["cancel"]
        run["seconds"] = time.perf_counter() - s["t0"]
        run["samples"] = s["samples"]
        values = roughness_values(bpy.data.objects["Sphere"])
        run["unchanged"] = bool(np.array_equal(values, s["first_values"]))
        run["last_epsilon_percent"] = bpy.context.scene.roughness.compute_result.epsilon_percent
        out["ticks"] = s["ticks"]
        finish(0)
        return None
    return None


STARTED = time.perf_counter()
bpy.app.timers.register(tick, first_interval=0.5)
