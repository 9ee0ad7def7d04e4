"""Live roughness in a real Blender window (Blender 3.4 under Xvfb).

    xvfb-run -a -s "-screen 0 1280x800x24" blender --factory-startup \\
        --enable-event-simulate --python-exit-code 1 \\
        --python tests/blender/live_in_window.py -- --result /tmp/live.json \\
        [--mesh ../shared/meshes/armadillo.obj] [--screenshots docs/live_epsilon.png]

Loads the mesh, turns Live on and, from a timer, moves epsilon through ten
values 50 ms apart, as a drag of the slider would. Meanwhile a second timer
runs every 5 ms on the main thread and records the gaps between its calls:
the longest gap is how long Blender's event loop (and so the viewport) was
held. The script then checks that only the last value's map was written and
that it equals the core's at that value, writes its findings as JSON to
``--result`` and quits; ``test_live_window.py`` reads them.

With ``--screenshots OUT`` it then sets epsilon to 0.5, 1, 2 and 4 %, waits
for each map, takes a screenshot of the 3D view and puts the four side by
side in ``OUT`` (the object is renamed after its epsilon, so that the view's
text overlay labels each picture).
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
sys.path.insert(0, HERE)

from blender_helpers import script_args, script_option  # noqa: E402

import blender_addon  # noqa: E402
from blender_addon import bridge, live  # noqa: E402
from blender_addon.core import compute_roughness, load_mesh  # noqa: E402

RESULT = script_option("--result")
MESH = os.path.abspath(script_option("--mesh", os.path.join(ROOT, "..", "shared", "meshes", "armadillo.obj")))
SCREENSHOTS = script_option("--screenshots")
VALUES = [0.6 + 0.15 * i for i in range(10)]  # percent, 50 ms apart
SHOTS = [0.5, 1.0, 2.0, 4.0]
STEP_SECONDS = 0.05
WATCHDOG_SECONDS = 300

out = {"errors": [], "mesh": os.path.basename(MESH)}
state = {"step": "start", "i": 0, "t": 0.0, "shots": []}
gaps = {"last": None, "max": 0.0, "count": 0, "on": False}


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = max((a for a in win.screen.areas if a.type == "VIEW_3D"), key=lambda a: a.width)
    return win, area


def watch():
    """Every 5 ms on the main thread: the gaps between calls are the stalls."""
    now = time.perf_counter()
    if gaps["on"] and gaps["last"] is not None:
        if now - gaps["last"] > gaps["max"]:
            gaps["worst_at"] = [round(now - STARTED, 3), state["step"], state["i"], live.status.running]
        gaps["max"] = max(gaps["max"], now - gaps["last"])
        gaps["count"] += 1
    gaps["last"] = now
    return 0.005


def idle():
    return (
        not live.status.running
        and live._changed_at is None
        and not any(w.busy() or w.outcome is not None for w in live._workers.values())
    )


def finish(code=0):
    out["exit"] = code
    if RESULT:
        with open(RESULT, "w") as fh:
            json.dump(out, fh, indent=1)
    print("LIVE RESULT " + json.dumps(out), flush=True)
    bpy.ops.wm.quit_blender()


def setup():
    blender_addon.register()
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    v, f = load_mesh(MESH)
    obj = bridge.new_mesh_object("Armadillo", v, f, bpy.context.scene.collection)
    obj.rotation_euler.x = np.pi / 2  # the file is y-up; the object turns, the mesh does not
    # Live follows the active object; unselected, it has no outline in the pictures.
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)  # for view_selected; deselected once framed
    win, area = view3d()
    space = area.spaces.active
    space.shading.type = "SOLID"
    space.shading.color_type = "VERTEX"
    space.overlay.show_text = True
    for name in ("show_ortho_grid", "show_axis_x", "show_axis_y", "show_cursor"):
        setattr(space.overlay, name, False)  # the lines and the cursor cross the mesh
    win.event_simulate(type="ESC", value="PRESS")  # the splash screen
    win.event_simulate(type="ESC", value="RELEASE")
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.view3d.view_axis(type="FRONT")
        bpy.ops.view3d.view_selected()
        for _ in range(2):
            bpy.ops.view3d.zoom(delta=-1)  # room above the ears for the view's label
    obj.select_set(False)
    out["vertices"] = len(obj.data.vertices)
    out["backend_threads"] = None
    settings = bpy.context.scene.roughness
    settings.epsilon_percent = VALUES[0] - 0.1


def stored():
    obj = bpy.context.view_layer.objects.active
    a = obj.data.attributes.get("roughness")
    if a is None:
        return None
    values = np.empty(len(obj.data.vertices), np.float32)
    a.data.foreach_get("value", values)
    return values


def screenshot(path):
    win, area = view3d()
    with bpy.context.temp_override(window=win, area=area):
        bpy.ops.screen.screenshot(filepath=path)
    region = next(r for r in area.regions if r.type == "WINDOW")
    return path, (region.x, region.y, region.width, region.height)


def combine(shots, output):
    """The view's region of each screenshot, side by side, in one PNG."""
    crops = []
    for path, (x, y, w, h) in shots:
        img = bpy.data.images.load(path)
        W, H = img.size
        px = np.empty(W * H * 4, np.float32)
        img.pixels.foreach_get(px)
        px = px.reshape(H, W, 4)
        # The middle of the view (the mesh), with the view's label (top left,
        # naming the object and so epsilon) pasted into its corner.
        cw = min(w, int(h * 0.8))
        x0 = x + (w - cw) // 2
        # The label sits below the header and right of the toolbar, which
        # overlap the view; the view is zoomed out enough to leave it room.
        lw, top, bottom = min(cw, 330), h - 130, h - 45
        floor = h // 6  # empty below the feet once zoomed out
        crop = px[y + floor : y + bottom, x0 : x0 + cw].copy()
        crop[top - floor : bottom - floor, :lw] = px[y + top : y + bottom, x + 50 : x + 50 + lw]
        crops.append(crop)
        bpy.data.images.remove(img)
    h = min(c.shape[0] for c in crops)
    strip = np.concatenate([c[:h] for c in crops], axis=1)
    img = bpy.data.images.new("live_epsilon", strip.shape[1], strip.shape[0], alpha=False)
    img.pixels.foreach_set(np.ascontiguousarray(strip).ravel())
    img.filepath_raw = output
    img.file_format = "PNG"
    img.save()
    return list(strip.shape[:2])


def step():
    s = state
    if time.perf_counter() - STARTED > WATCHDOG_SECONDS:
        out["errors"].append("watchdog: still at step %r" % s["step"])
        finish(1)
        return None
    if s["step"] == "start":
        setup()
        s.update(step="baseline", i=0)
        return 0.5
    settings = bpy.context.scene.roughness
    if s["step"] == "baseline":  # the same drag with Live off: what drawing costs
        if s["i"] < len(VALUES):
            if s["i"] == 0:
                gaps.update(on=True, max=0.0, count=0, last=None)
            settings.epsilon_percent = VALUES[s["i"]]
            s["i"] += 1
            return STEP_SECONDS
        if time.perf_counter() - s.setdefault("t_end", time.perf_counter()) < 1.0:
            return 0.05
        gaps["on"] = False
        out["baseline_max_gap_seconds"] = gaps["max"]
        out["baseline_gap_samples"] = gaps["count"]
        settings.epsilon_percent = VALUES[0] - 0.1
        settings.live = True
        s.update(step="first", i=0)
        return 0.05
    if s["step"] == "first":  # the first map, before the drag
        if not idle() or not live.status.writes:
            return 0.05
        out["first_write_latency"] = live.status.last_latency
        live.status.writes.clear()
        live.status.longest_poll = 0.0
        gaps.update(on=True, max=0.0, count=0, last=None)
        s.update(step="drag", i=0, t=time.perf_counter())
        return 0.0
    if s["step"] == "drag":  # ten values, 50 ms apart
        settings.epsilon_percent = VALUES[s["i"]]
        s["i"] += 1
        if s["i"] == len(VALUES):
            s.update(step="settle", t_last=time.perf_counter())
        return STEP_SECONDS
    if s["step"] == "settle":
        if not idle():
            return 0.01
        gaps["on"] = False
        out["max_gap_seconds"] = gaps["max"]
        out["gap_samples"] = gaps["count"]
        out["worst_gap_at"] = gaps.get("worst_at")
        out["seconds_after_last_change"] = time.perf_counter() - s["t_last"]
        # From the first value to the last: 9 steps of 50 ms, longer when the main thread is slow.
        out["drag_seconds"] = s["t_last"] - s["t"]
        out["drag_values"] = len(VALUES)
        out["latency"] = live.status.last_latency
        out["compute_seconds"] = live.status.last_seconds
        out["writes"] = [list(w) for w in live.status.writes]
        out["cancelled"] = live.status.cancelled
        out["message"] = live.status.message
        out["longest_poll_seconds"] = live.status.longest_poll
        obj = bpy.context.view_layer.objects.active
        me = obj.data
        v = bridge.read_vertices(me)
        f = bridge.read_triangles(me)
        expected = compute_roughness(
            v,
            f,
            epsilon=settings.epsilon_percent / 100.0,
            curvature_radius=settings.curvature_radius_percent / 100.0,
            iterations=settings.iterations,
        ).roughness.astype(np.float32)
        got = stored()
        out["final_equals_core"] = bool(got is not None and np.array_equal(got, expected))
        out["final_epsilon_percent"] = settings.compute_result.epsilon_percent
        out["last_value_percent"] = VALUES[-1]
        if not SCREENSHOTS:
            finish(0)
            return None
        s.update(step="shot", i=0, waiting=False)
        return 0.1
    if s["step"] == "shot":
        if not s["waiting"]:
            eps = SHOTS[s["i"]]
            settings.epsilon_percent = eps
            s.update(waiting=True, t=time.perf_counter())
            return 0.1
        if not idle():
            return 0.05
        if time.perf_counter() - s["t"] < 1.0:  # the view redraws the new colours
            return 0.1
        obj = bpy.context.view_layer.objects.active
        if not s.get("named"):
            obj.name = "Armadillo  epsilon %g%%" % SHOTS[s["i"]]
            s["named"] = True
            return 0.5
        s["named"] = False
        path = os.path.join(os.path.dirname(os.path.abspath(SCREENSHOTS)), ".live_%d.png" % s["i"])
        s["shots"].append(screenshot(path))
        s["i"] += 1
        s["waiting"] = False
        if s["i"] == len(SHOTS):
            out["screenshots"] = os.path.abspath(SCREENSHOTS)
            out["screenshot_size"] = combine(s["shots"], os.path.abspath(SCREENSHOTS))
            for path, _ in s["shots"]:
                if "--keep-shots" not in script_args():
                    os.remove(path)
            finish(0)
            return None
        return 0.1
    return None


def tick():
    try:
        return step()
    except Exception:
        out["errors"].append(traceback.format_exc())
        finish(1)
        return None


STARTED = time.perf_counter()
bpy.app.timers.register(tick, first_interval=1.0)
bpy.app.timers.register(watch, first_interval=1.0)
