"""Where the native kernel's library lives, for each platform it is built for.

One name per platform, so that one zip can carry every build side by side
and the loader picks the one of the machine it runs on. The build script
(``scripts/build_native.py``) and the loader (``native/__init__.py``) both
take the names from here.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
from typing import Optional

SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "roughness_kernel.c")
LIB_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "lib")
# Written by scripts/build_native.py beside the libraries, and shipped with them.
BUILD_INFO = "build-info.json"

# Our platform tag -> (zig target, library suffix, Blender manifest platform).
TARGETS = {
    "linux-x86_64": ("x86_64-linux-gnu.2.17", ".so", "linux-x64"),
    "linux-aarch64": ("aarch64-linux-gnu.2.17", ".so", "linux-arm64"),
    # zig marks a library as macOS 15 only unless the version is in the target.
    "macos-x86_64": ("x86_64-macos.10.13", ".dylib", "macos-x64"),
    "macos-arm64": ("aarch64-macos.11.0", ".dylib", "macos-arm64"),
    "windows-x86_64": ("x86_64-windows-gnu", ".dll", "windows-x64"),
}


def host_tag() -> Optional[str]:
    """The tag of the machine Python runs on, or None where no build exists for it."""
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "x64": "x86_64", "arm64": "arm64", "aarch64": "arm64"}.get(machine)
    if arch is None:
        return None
    if sys.platform.startswith("linux"):
        tag = "linux-" + ("aarch64" if arch == "arm64" else arch)
    elif sys.platform == "darwin":
        tag = "macos-" + arch
    elif sys.platform == "win32":
        tag = "windows-" + arch
    else:
        return None
    return tag if tag in TARGETS else None


def library_name(tag: str) -> str:
    return "roughness_kernel-" + tag + TARGETS[tag][1]


def library_path(tag: Optional[str] = None) -> Optional[str]:
    """The library for ``tag`` (default: this machine) in the package's ``lib`` folder."""
    tag = tag or host_tag()
    return os.path.join(LIB_DIR, library_name(tag)) if tag else None


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def recorded_build(
    tag: Optional[str] = None, lib_dir: Optional[str] = None, source: Optional[str] = None
) -> Optional[dict]:
    """The build record of ``tag``'s library (default: this machine's) when
    ``build-info.json`` says that library is exactly the file the build
    wrote, from ``source`` as it is now; None otherwise.

    The zips carry the C source beside the libraries, so the source being
    there does not mean a source checkout, and file times do not tell a
    stale library either (unpacking a zip sets them): the hashes do."""
    tag = tag or host_tag()
    lib_dir = lib_dir or LIB_DIR
    source = source or SOURCE
    if tag is None:
        return None
    path = os.path.join(lib_dir, library_name(tag))
    try:
        with open(os.path.join(lib_dir, BUILD_INFO)) as fh:
            record = json.load(fh).get(tag)
        if (
            isinstance(record, dict)
            and record.get("library_sha256") == _sha256(path)
            and record.get("source_sha256") == _sha256(source)
        ):
            return record
    except (OSError, ValueError):
        pass
    return None
