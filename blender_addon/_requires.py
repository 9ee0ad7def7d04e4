"""One clear line instead of a traceback when numpy is missing.

Imported first by the package's entry points (``blender_addon.core``,
``blender_addon.cli``, ``blender_addon.demo``), before anything imports
numpy.  Imports nothing itself but the standard library.
"""

import sys

HOW_TO_GET_NUMPY = (
    "in a venv: python -m pip install 'numpy>=1.26'; for Debian's Blender: "
    "apt-get install python3-numpy; Blender's own builds ship numpy"
)


def missing_numpy_message(exc):
    return "mesh roughness: numpy is missing from this Python (%s: %s); %s" % (
        sys.executable or "python",
        exc,
        HOW_TO_GET_NUMPY,
    )


def require_numpy():
    """Return the numpy module.  Without it: in plain Python, one line on
    stderr and exit code 1; inside Blender (which must not be made to quit)
    an ImportError with that line, which Blender shows when enabling fails."""
    try:
        import numpy
    except ImportError as exc:
        message = missing_numpy_message(exc)
        if "bpy" in sys.modules:
            raise ImportError(message) from None
        sys.stderr.write(message + "\n")
        raise SystemExit(1) from None
    return numpy


require_numpy()
