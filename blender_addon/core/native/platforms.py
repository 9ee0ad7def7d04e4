"""Where the native kernel's library lives, for each platform it is built for.

One name per platform, so that one zip can carry every build side by side
and the loader picks the one of the machine it runs on. The build script
(``scripts/build_native.py``) and the loader (``native/loader.py``) both
take from here the names, the sources and the compiler flags.

The kernel is every ``.c`` file of this folder (one algorithm per file, with
``roughness_kernel.h`` their boundary) compiled into one library; the build
record's source hash covers every ``.c`` and ``.h`` file here.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
from typing import Optional

SOURCE_DIR = os.path.dirname(os.path.abspath(__file__))
# The file whose presence says "this package carries the kernel's sources".
SOURCE = os.path.join(SOURCE_DIR, "roughness_kernel.c")
LIB_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "lib")
# Written by scripts/build_native.py beside the libraries, and shipped with them.
BUILD_INFO = "build-info.json"

# Every build's compiler flags, the loader's cc as build_native's zig and cc:
# -ffp-contract=off: no fused multiply-adds, so aarch64 rounds as x86 and numpy do.
CFLAGS = ("-O2", "-ffp-contract=off", "-std=c99")
# A shared library; -fPIC where the target wants it (not Windows or macOS, where it is the default).
LINK_FLAGS = ("-shared",)

# Our platform tag -> (zig target, library suffix, Blender manifest platform).
TARGETS = {
    "linux-x86_64": ("x86_64-linux-gnu.2.17", ".so", "linux-x64"),
    "linux-aarch64": ("aarch64-linux-gnu.2.17", ".so", "linux-arm64"),
    # zig marks a library as macOS 15 only unless the version is in the target.
    "macos-x86_64": ("x86_64-macos.10.13", ".dylib", "macos-x64"),
    "macos-arm64": ("aarch64-macos.11.0", ".dylib", "macos-arm64"),
    "windows-x86_64": ("x86_64-windows-gnu", ".dll", "windows-x64"),
    "windows-arm64": ("aarch64-windows-gnu", ".dll", "windows-arm64"),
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


def sources(source: Optional[str] = None) -> list:
    """The C files of the kernel of ``source`` (a folder, or one of its files; default the package's), sorted.

    Every ``.c`` of the folder goes into the one library, so that a new
    algorithm is one new file and no build needs to be told about it."""
    folder = kernel_folder(source)
    return sorted(os.path.join(folder, f) for f in os.listdir(folder) if f.endswith(".c"))


def kernel_folder(source: Optional[str] = None) -> str:
    """The folder of the kernel's sources: ``source`` itself, or the folder of a file in it."""
    source = source or SOURCE_DIR
    return source if os.path.isdir(source) else os.path.dirname(os.path.abspath(source))


def sources_sha256(source: Optional[str] = None) -> str:
    """One hash of every ``.c`` and ``.h`` file of the kernel of ``source`` (names and contents)."""
    folder = kernel_folder(source)
    h = hashlib.sha256()
    for name in sorted(f for f in os.listdir(folder) if f.endswith((".c", ".h"))):
        h.update(name.encode() + b"\0" + _sha256(os.path.join(folder, name)).encode() + b"\0")
    return h.hexdigest()


def newest_source_mtime(source: Optional[str] = None) -> float:
    """The latest modification time of the kernel's ``.c`` and ``.h`` files (0 where there are none)."""
    folder = kernel_folder(source)
    times = [os.path.getmtime(os.path.join(folder, f)) for f in os.listdir(folder) if f.endswith((".c", ".h"))]
    return max(times, default=0.0)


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
    wrote, from the kernel sources of ``source`` (:func:`sources_sha256`)
    as they are now; None otherwise.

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
            and record.get("source_sha256") == sources_sha256(source)
        ):
            return record
    except (OSError, ValueError):
        pass
    return None
