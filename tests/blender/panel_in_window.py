"""The Roughness tab of the sidebar in a real Blender window: a screenshot.

    xvfb-run -a -s "-screen 0 1400x900x24" blender --factory-startup \\
        --enable-event-simulate --python-exit-code 1 \\
        --python tests/blender/panel_in_window.py -- \\
        --output docs/panel.png [--subdivisions 3] [--click X Y] [--stale]

Enables the add-on from this checkout, adds Suzanne with ``--subdivisions``
levels of Subdivision applied (3 clears the coarse-mesh warning at the
default epsilon of 1%), computes its roughness, opens the N panel and saves a
screenshot of the window.  The sidebar's tab cannot be chosen from Python in
Blender 3.4, so ``--click X Y`` (window pixels, origin bottom left) clicks it,
with simulated events (an Esc closes the splash screen first).  ``--stale``
classifies the mesh and then computes it again at epsilon 2%, so that the
Classify box describes a map that is no longer there (issue 21.5).
Everything runs from ``bpy.app.timers``, since the interface draws only
while Blender's event loop runs.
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

OUTPUT = os.path.abspath(script_option("--output", "panel.png"))
SUBDIVISIONS = int(script_option("--subdivisions", "3"))
CLICK = script_option("--click", None, n=2)
STALE = "--stale" in script_args()
state = {"step": 0}


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = max((a for a in win.screen.areas if a.type == "VIEW_3D"), key=lambda a: a.width)
    return win, area


def setup():
    blender_addon.register()
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    win, area = view3d()
    with bpy.context.temp_override(window=win, area=area):
        obj = add_suzanne(subdivisions=SUBDIVISIONS)
        select_only(obj)
        assert bpy.ops.mesh.roughness_compute("EXEC_DEFAULT") == {"FINISHED"}
        if STALE:
            assert bpy.ops.mesh.roughness_classify("EXEC_DEFAULT") == {"FINISHED"}
            bpy.context.scene.roughness.epsilon_percent = 2.0
            assert bpy.ops.mesh.roughness_compute("EXEC_DEFAULT") == {"FINISHED"}
    space = area.spaces.active
    space.show_region_ui = True
    space.shading.type = "SOLID"
    space.shading.color_type = "VERTEX"
    win.event_simulate(type="ESC", value="PRESS")  # the splash screen
    win.event_simulate(type="ESC", value="RELEASE")
    sidebar = next(r for r in area.regions if r.type == "UI")
    info = {
        "sidebar": [sidebar.x, sidebar.y, sidebar.width, sidebar.height],
        "area": [area.x, area.y, area.width, area.height],
        "category": blender_addon.ui.panels.VIEW3D_PT_roughness.bl_category,
        "vertices": len(obj.data.vertices),
        "mean_edge_percent": bpy.context.scene.roughness.compute_result.mean_edge_percent,
    }
    print("PANEL " + json.dumps(info), flush=True)


def tick():
    try:
        state["step"] += 1
        if state["step"] == 1:
            setup()
            return 1.0
        if state["step"] == 2:
            win, area = view3d()
            region = next(r for r in area.regions if r.type == "WINDOW")
            with bpy.context.temp_override(window=win, area=area, region=region):
                bpy.ops.view3d.view_axis(type="FRONT")
                bpy.ops.view3d.view_selected()
        if state["step"] == 2 and CLICK:
            x, y = int(CLICK[0]), int(CLICK[1])
            win.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
            win.event_simulate(type="LEFTMOUSE", value="PRESS", x=x, y=y)
            win.event_simulate(type="LEFTMOUSE", value="RELEASE", x=x, y=y)
            return 1.0
        if state["step"] <= 3:
            return 1.0
        win, area = view3d()
        with bpy.context.temp_override(window=win, area=area):
            bpy.ops.screen.screenshot(filepath=OUTPUT)
        print("SCREENSHOT " + OUTPUT, flush=True)
        bpy.ops.wm.quit_blender()
    except Exception:  # printed, then quit so that no Blender is left
        traceback.print_exc()
        os._exit(1)
    return None


bpy.app.timers.register(tick, first_interval=1.0)
