"""Batch roughness over mesh files, headless: one module per job.

- :mod:`.options`: what to compute, the errors, the checks made before the
  first file;
- :mod:`.inputs`: finding the files and naming their outputs;
- :mod:`.reading`: the core's readers, Blender for ``.blend`` only;
- :mod:`.writers`: the per-mesh outputs, ``{format: writer}``;
- :mod:`.render`: the blend and png outputs;
- :mod:`.outputs`: output paths, atomic writes, the inputs' records;
- :mod:`.pipeline`: one file, from reading to rows;
- :mod:`.schedulers`: this process, or worker processes;
- :mod:`.summary`: progress lines and the summary;
- :mod:`.run`: :func:`run_batch`, the entry point.

The command line (:mod:`..cli`) only parses options and calls
:func:`run_batch`.
"""

from .inputs import FileJob, discover
from .options import DEFAULT_FORMATS, FORMATS, MESH_EXTENSIONS, UP_AXES, BatchUsageError, Options
from .outputs import atomic_output, file_outputs, mesh_outputs
from .pipeline import process_file
from .run import run_batch
from .schedulers import worker_main
from .summary import MASKING_COLUMNS, SUMMARY_COLUMNS
from .writers import WRITERS

__all__ = [
    "BatchUsageError",
    "DEFAULT_FORMATS",
    "FORMATS",
    "FileJob",
    "MASKING_COLUMNS",
    "MESH_EXTENSIONS",
    "Options",
    "SUMMARY_COLUMNS",
    "UP_AXES",
    "WRITERS",
    "atomic_output",
    "discover",
    "file_outputs",
    "mesh_outputs",
    "process_file",
    "run_batch",
    "worker_main",
]
