"""The native boundary: roughness_kernel.h against the ctypes signatures of native/loader.py.

A wrong argtype is not an error in ctypes, it is a crash or a garbage map:
so every exported function of the header must have its signature in
``loader.SIGNATURES``, with the same return type and the same parameters one
for one, every function the C files export must be in the header, and the
constants both sides name must agree.
"""

import ctypes
import os
import re

import pytest

from blender_addon.core import native
from blender_addon.core.native import loader, platforms

HEADER = os.path.join(platforms.SOURCE_DIR, "roughness_kernel.h")
pytestmark = pytest.mark.skipif(not os.path.isfile(HEADER), reason="the kernel's sources are not in the package")

# Every C type the boundary uses, as the loader declares it (pointers: addresses as c_void_p).
C_TYPES = {
    "int32_t": ctypes.c_int32,
    "int64_t": ctypes.c_int64,
    "double": ctypes.c_double,
    "void": None,
}


def _code(path):
    with open(path) as fh:
        text = fh.read()
    return re.sub(r"/\*.*?\*/", " ", text, flags=re.S)


def _ctype(decl):
    """The ctypes type of one C parameter or return declaration (a name after the type is dropped)."""
    decl = " ".join(decl.replace("const", " ").split())
    if "*" in decl:
        return ctypes.c_void_p
    words = decl.split()
    return C_TYPES[words[0]]


def header_functions():
    code = _code(HEADER)
    found = {}
    for ret, name, params in re.findall(r"RK_EXPORT\s+(\w+)\s+(\w+)\s*\(([^)]*)\)\s*;", code, flags=re.S):
        params = " ".join(params.split())
        args = [] if params in ("", "void") else [_ctype(p) for p in params.split(",")]
        found[name] = (C_TYPES[ret], args)
    return found


def test_the_header_declares_what_the_loader_declares():
    declared = header_functions()
    assert len(declared) >= 8  # not an empty parse
    assert sorted(declared) == sorted(loader.SIGNATURES)
    for name, (ret, args) in declared.items():
        want_ret, want_args = loader.SIGNATURES[name]
        assert want_ret == ret, name
        assert list(want_args) == args, f"{name}: the header has {len(args)} parameters, ctypes {len(want_args)}"


def test_the_window_calls_take_the_scratch_struct_not_ten_pointers():
    declared = header_functions()
    for name in ("rk_windows", "rk_gang_windows"):
        assert len(declared[name][1]) <= 15
    code = _code(HEADER)
    body = re.search(r"typedef\s+struct\s+rk_scratch\s*\{(.*?)\}\s*rk_scratch\s*;", code, flags=re.S).group(1)
    fields = []
    for decl in body.split(";"):
        decl = " ".join(decl.split())
        if decl:
            fields.append((re.findall(r"\w+", decl)[-1], _ctype(decl)))
    assert fields == [(name, kind) for name, kind in loader.RKScratch._fields_]


def test_every_exported_definition_is_declared_in_the_header():
    declared = header_functions()
    for path in platforms.sources():
        for name in re.findall(r"RK_EXPORT\s+\w+\s+(\w+)\s*\(", _code(path)):
            assert name in declared, f"{os.path.basename(path)} exports {name}, which the header does not declare"


def test_the_constants_agree():
    code = _code(HEADER)
    assert int(re.search(r"#define\s+RK_VERSION\s+(\d+)", code).group(1)) == native.KERNEL_VERSION
    enums = {k: int(v) for k, v in re.findall(r"\b(RK_\w+)\s*=\s*(\d+)", code)}
    assert (enums["RK_UMBRELLA"], enums["RK_VALUES"], enums["RK_TENSORS"], enums["RK_MOMENTS"]) == (
        native.UMBRELLA,
        native.VALUES,
        native.TENSORS,
        native.MOMENTS,
    )
    assert enums["RK_QUEUE_FULL"] == native.window_calls._QUEUE_FULL


def test_the_loaded_library_has_the_declared_signatures():
    ok, why = native.available()
    if not ok:
        pytest.skip(why)
    lib = native.load()
    for name, (ret, args) in loader.SIGNATURES.items():
        fn = getattr(lib, name)
        assert fn.restype == ret and list(fn.argtypes) == list(args), name
