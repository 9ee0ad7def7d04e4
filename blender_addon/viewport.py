"""Showing the maps: the 3D view's shading and redraws, for every tool of the add-on."""

import bpy


def show_in_viewport(context, area=None):
    """Switch the 3D view the operator was called from (``area``, default
    the context's) to Solid shading in Attribute colour mode.  Does nothing
    in background mode."""
    if bpy.app.background:
        return
    if area is None:
        area = getattr(context, "area", None)
    try:
        if area is None or area.type != "VIEW_3D":
            return
        shading = area.spaces.active.shading
        if shading.type != "SOLID":
            shading.type = "SOLID"
        shading.color_type = "VERTEX"
        area.tag_redraw()
    except ReferenceError:  # the area was closed meanwhile
        pass


def redraw_all(context):
    """Redraw the screen's 3D views and property editors (a map was written)."""
    screen = getattr(context, "screen", None)
    if screen is None:
        return
    for area in screen.areas:
        if area.type in {"VIEW_3D", "PROPERTIES"}:
            area.tag_redraw()


def redraw_sidebars(context):
    """Redraw the 3D views' sidebars (the panel), not the views: a view redraws
    by itself when a map is written, and drawing it at every Live poll would
    cost the frames Live must not take (software OpenGL takes tenths of a second)."""
    wm = context.window_manager
    for window in wm.windows if wm is not None else ():
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                for region in area.regions:
                    if region.type == "UI":
                        region.tag_redraw()
