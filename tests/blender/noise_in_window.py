"""Masking Noise and the Visual Masking box in a real Blender window: a
screenshot, and where the copy landed on the screen.

    xvfb-run -a -s "-screen 0 1400x900x24" blender --factory-startup \\
        --enable-event-simulate --python-exit-code 1 \\
        --python tests/blender/noise_in_window.py -- \\
        --output noise.png --result noise.json [--click X Y] [--demo]

Suzanne subdivided 3 times, framed in the front view with the sidebar open
(so that a copy 1 m to the right would sit behind it); Compute Roughness,
then Masking Noise from the view (and the Masking Demo with ``--demo``, for
its box). ``--click X Y`` picks the sidebar's Roughness tab as in
``panel_in_window.py``. The result says whether every corner of the copy's
bounding box is on screen outside the sidebar.
"""

import json
import os
import sys
import traceback

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))
sys.path.insert(0, HERE)

from blender_helpers import add_suzanne, script_args, script_option, select_only  # noqa: E402

import blender_addon  # noqa: E402

OUTPUT = os.path.abspath(script_option("--output", "noise.png"))
RESULT = os.path.abspath(script_option("--result", "noise.json"))
CLICK = script_option("--click", None, n=2)
state = {"step": 0, "out": {}}


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = max((a for a in win.screen.areas if a.type == "VIEW_3D"), key=lambda a: a.width)
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region


def on_screen(obj, area, region):
    """Every corner of ``obj``'s world box, in region pixels, inside the part the sidebar leaves free?"""
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    from mathutils import Vector

    rv3d = area.spaces.active.region_3d
    ui = next(r for r in area.regions if r.type == "UI")
    free = region.width - ui.width
    co = [obj.matrix_world @ v.co for v in obj.data.vertices]
    lo = [min(c[i] for c in co) for i in range(3)]
    hi = [max(c[i] for c in co) for i in range(3)]
    pts = [
        location_3d_to_region_2d(region, rv3d, Vector((x, y, z)))
        for x in (lo[0], hi[0])
        for y in (lo[1], hi[1])
        for z in (lo[2], hi[2])
    ]
    xs = [p.x for p in pts if p is not None]
    ys = [p.y for p in pts if p is not None]
    inside = len(xs) == 8 and min(xs) >= 0 and max(xs) <= free and min(ys) >= 0 and max(ys) <= region.height
    return {"x": [min(xs), max(xs)], "y": [min(ys), max(ys)], "free_width": free, "inside": inside}


def tick():
    win, area, region = view3d()
    out = state["out"]
    try:
        state["step"] += 1
        step = state["step"]
        if step == 1:
            blender_addon.register()
            for obj in list(bpy.data.objects):
                bpy.data.objects.remove(obj)
            with bpy.context.temp_override(window=win, area=area):
                obj = add_suzanne(subdivisions=3)
                select_only(obj)
                assert bpy.ops.mesh.roughness_compute("EXEC_DEFAULT") == {"FINISHED"}
            space = area.spaces.active
            space.show_region_ui = True
            space.shading.type = "SOLID"
            space.shading.color_type = "VERTEX"
            win.event_simulate(type="ESC", value="PRESS")  # the splash screen
            win.event_simulate(type="ESC", value="RELEASE")
            return 1.0
        if step == 2:
            with bpy.context.temp_override(window=win, area=area, region=region):
                bpy.ops.view3d.view_axis(type="FRONT")
                bpy.ops.view3d.view_selected()
            if CLICK:
                x, y = int(CLICK[0]), int(CLICK[1])
                win.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
                win.event_simulate(type="LEFTMOUSE", value="PRESS", x=x, y=y)
                win.event_simulate(type="LEFTMOUSE", value="RELEASE", x=x, y=y)
            return 1.0
        if step == 3:
            obj = bpy.data.objects["Suzanne"]
            out["original_before"] = on_screen(obj, area, region)
            rv3d = area.spaces.active.region_3d
            out["view_distance_before"] = rv3d.view_distance
            with bpy.context.temp_override(window=win, area=area, region=region):
                assert bpy.ops.mesh.roughness_masking_noise("EXEC_DEFAULT") == {"FINISHED"}
                if "--demo" in script_args():
                    select_only(obj)
                    assert bpy.ops.mesh.roughness_masking_demo("EXEC_DEFAULT") == {"FINISHED"}
            out["view_distance_after"] = rv3d.view_distance
            return 1.0
        if step == 4:
            copy = bpy.data.objects["Suzanne_noise_rough"]
            out["copy"] = on_screen(copy, area, region)
            out["original"] = on_screen(bpy.data.objects["Suzanne"], area, region)
            with bpy.context.temp_override(window=win, area=area):
                bpy.ops.screen.screenshot(filepath=OUTPUT)
            out["screenshot"] = OUTPUT
            with open(RESULT, "w") as fh:
                json.dump(out, fh, indent=1)
            print("NOISE " + json.dumps(out), flush=True)
            bpy.ops.wm.quit_blender()
    except Exception:  # printed, then quit so that no Blender is left
        traceback.print_exc()
        os._exit(1)
    return None


bpy.app.timers.register(tick, first_interval=1.0)
