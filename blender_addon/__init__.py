"""Mesh Roughness: Lavoué's perceptual roughness map of a mesh (APGV 2007),
and its use for visual masking.

The package works in two ways:

- in Blender, as an extension (4.2+, ``blender_manifest.toml``) or a legacy
  add-on (3.x, ``bl_info``);
- in plain Python, where ``import blender_addon.core`` gives the pure-numpy
  algorithm.  That is why nothing here imports ``bpy`` at module level: the
  Blender layer is imported inside :func:`register`/:func:`unregister`.
"""

bl_info = {
    "name": "Mesh Roughness",
    "author": "Mesh Roughness contributors",
    "version": (0, 2, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > Roughness",
    "description": "Perceptual roughness map of a mesh (Lavoué 2007), as a float "
    "attribute and a colour map, for visual masking",
    "category": "Mesh",
}


def register():
    # Property groups first (the operators read them), the interface last.
    from . import (
        _requires,  # noqa: F401  (one clear line when numpy is missing)
        cli,
        live,
        operators,
        properties,
        ui,
    )

    properties.register()
    operators.register()
    ui.register()
    live.register()
    cli.register_cli_command()  # `blender --command roughness ...` on 4.2+


def unregister():
    from . import cli, live, operators, properties, ui

    cli.unregister_cli_command()
    live.unregister()
    ui.unregister()
    operators.unregister()
    properties.unregister()
