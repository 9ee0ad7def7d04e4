"""The add-on's interface: the sidebar panels and the menu entries; each module
registers its own."""

from . import menus, panels


def register():
    panels.register()
    menus.register()


def unregister():
    menus.unregister()
    panels.unregister()
