"""What every operator of the add-on shares: the poll rules, once."""

from .. import bridge
from ..tasks.clusters import MaskingError
from ..tasks.compute import target_objects


class RoughnessOperator:
    """Mixin of the add-on's operators (as Node Wrangler's ``NWBase``).

    ``poll_modes``: the modes the operator works in.  ``poll_target``:
    ``"selection"`` needs a mesh among the targets (the objects in Edit mode,
    else the selected objects); ``"any"`` any selected object, so that
    ``execute`` can say why none was usable; ``"active"`` an active mesh
    object.
    """

    bl_options = {"REGISTER", "UNDO"}
    poll_modes = {"OBJECT", "EDIT_MESH"}
    poll_target = "selection"

    @classmethod
    def poll(cls, context):
        if context.mode not in cls.poll_modes:
            cls.poll_message_set(
                "Works in Object mode and in mesh Edit mode" if len(cls.poll_modes) > 1 else "Works in Object mode"
            )
            return False
        if cls.poll_target == "active":
            obj = context.active_object
            if obj is None or obj.type != "MESH":
                cls.poll_message_set("Make a mesh object active")
                return False
        elif cls.poll_target == "any":
            if context.mode == "OBJECT" and not context.selected_objects:
                cls.poll_message_set("Select one or more mesh objects")
                return False
        elif not any(o.type == "MESH" for o in target_objects(context)):
            cls.poll_message_set("Select one or more mesh objects")
            return False
        return True

    def attempt(self, work, *args, **kwargs):
        """``work(*args, **kwargs)``, its notes reported; ``None`` with the
        error reported when the mesh cannot be worked on."""
        try:
            done = work(*args, **kwargs)
        except (MaskingError, bridge.BridgeError) as exc:
            self.report({"ERROR"}, str(exc))
            return None
        for note in getattr(done, "notes", ()):
            self.report({"INFO"}, note)
        return done


class ActiveMeshOperator(RoughnessOperator):
    """An operator on the active mesh object, in Object mode (the masking tools)."""

    poll_modes = {"OBJECT"}
    poll_target = "active"


class FromSceneSettings:
    """Mixin of the operators whose properties default to the Scene's settings.

    ``SETTINGS`` pairs each operator property with its Scene setting; from the
    panel or F3 (:meth:`invoke`) the properties the caller did not set take
    the setting's value (a script's call runs ``execute()`` directly)."""

    SETTINGS = ()

    def invoke(self, context, event):
        fill_from_settings(self.properties, context.scene.roughness, self.SETTINGS)
        return self.execute(context)


def fill_from_settings(properties, settings, mapping):
    """Set each operator property of ``mapping`` (pairs of property and
    setting names) that the caller did not set from the Scene's settings."""
    for prop, setting in mapping:
        if not properties.is_property_set(prop):
            setattr(properties, prop, getattr(settings, setting))
