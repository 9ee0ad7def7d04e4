"""What the add-on's tools do to Blender objects, without the operators.

The operators (:mod:`..operators`) keep ``poll``, ``invoke``, ``execute``,
``modal`` and their reports, and hand the work to these modules, which
scripts and tests can call directly:

- :mod:`.compute`: read meshes, run the core, write the roughness map and its
  fingerprint (:func:`.compute.start_job`, :func:`.compute.compute_objects`);
- :mod:`.writeback`: a map into the mesh and its figures into the panel, the
  one path of Compute Roughness and Live, and whether a stored result still
  describes the current maps;
- :mod:`.clusters`: make the map current, split the vertices into rough and
  smooth, write the vertex groups and colours;
- :mod:`.noise`: the masking noise on one cluster of an object, measured;
- :mod:`.figure`: the paper's Figure 7 as a scene of its own, and its render.

Imports go one way: operators -> tasks -> bridge and core.
"""
