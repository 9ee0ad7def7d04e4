"""Helpers shared by the add-on's tests, in the bpy module and inside the real
Blender binary (``run.py``), and by ``panel_in_window.py``. ``bpy`` is imported
only where a helper needs it, so the module imports anywhere.
"""


def add_suzanne(name="Suzanne", subdivisions=0):
    """Suzanne, named ``name``, with ``subdivisions`` levels of Subdivision applied."""
    import bpy

    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    obj.name = obj.data.name = name
    if subdivisions:
        mod = obj.modifiers.new("Subdivision", "SUBSURF")
        mod.levels = subdivisions
        bpy.ops.object.modifier_apply(modifier=mod.name)
    return obj


def select_only(*objs):
    """Select exactly ``objs``; the first becomes active."""
    import bpy

    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0] if objs else None


class FakeLayout:
    """Records what a panel draws; enough of UILayout for our panels."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = False
        self.use_property_decorate = True
        self.enabled = True
        self.alert = False
        self.alignment = "EXPAND"

    def _child(self, *args, **kwargs):
        return FakeLayout(self.log)

    column = row = box = split = _child

    def prop(self, data, name, **kwargs):
        assert hasattr(data, name), name
        self.log.append(("prop", name))

    def operator(self, idname, **kwargs):
        self.log.append(("operator", idname))

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def separator(self, **kwargs):
        pass
