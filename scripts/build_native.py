#!/usr/bin/env python3
"""Build the native kernel's shared library for each platform the add-on ships.

    python scripts/build_native.py              # all six platforms, with zig
    python scripts/build_native.py --host --cc cc
    python scripts/build_native.py --target macos-arm64 windows-x86_64
    python scripts/build_native.py --sanitize   # host, ASan + UBSan, to build/native-sanitize/

zig (``python -m ziglang cc``, the ``ziglang`` package on PyPI) cross-compiles
for every target from any machine; it is needed at build time only, and is
pip-installed into the repository's ``.venv`` when no Python here has it.
Each library is written under a temporary name, checked (format,
architecture, minimum OS, exported version function, and on this machine's
own platform that ctypes loads it), then renamed into place, so that a
failed build never leaves a half-written library where the loader looks.

The kernel is every ``.c`` file of one folder (one algorithm per file,
``roughness_kernel.h`` their boundary): ``--source`` names that folder or a
file in it (default: the package's ``core/native``), and every ``.c`` there
goes into the one library. The flags are ``platforms.CFLAGS``, the same as
the loader's own ``cc`` build.

Every build records in ``build-info.json`` beside the libraries the compiler,
the flags and the sha256 of the sources (all ``.c`` and ``.h``) and of the library, so that
``build_addon.py`` can tell a zig build of the current source from a stale
one or from the host ``cc`` build that a source checkout makes for itself.
"""

import argparse
import datetime
import functools
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLATFORMS_PY = os.path.join(ROOT, "blender_addon", "core", "native", "platforms.py")
SANITIZE_DIR = os.path.join(ROOT, "build", "native-sanitize")
# A zig release may change the code it generates: the builds stay on one series.
ZIGLANG = "ziglang>=0.17,<0.18"
# The kernel's version function: the loader calls rk_version(); the name
# first planned for it is accepted too (the placeholder fixture exports it).
VERSION_SYMBOLS = ("rk_version", "roughness_kernel_version")

SANITIZE_FLAGS = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g"]


def load_platforms():
    """``platforms.py`` loaded from its file, so that neither the add-on
    package (which may import bpy) nor its core (numpy) is imported."""
    spec = importlib.util.spec_from_file_location("_roughness_platforms", PLATFORMS_PY)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


platforms = load_platforms()
BUILD_INFO = platforms.BUILD_INFO
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import library_headers  # noqa: E402  (beside this script)

sys.path.pop(0)


class BuildError(Exception):
    pass


def python_executable():
    """A Python interpreter: this one, unless this runs inside a Blender
    binary (whose sys.executable is Blender), then the repo's .venv or python3."""
    if os.path.basename(sys.executable).lower().startswith("python"):
        return sys.executable
    return _venv_python() or shutil.which("python3") or shutil.which("python")


sha256 = platforms._sha256


# -- the compilers -------------------------------------------------------------


def _python_has_ziglang(python):
    try:
        return subprocess.run([python, "-c", "import ziglang"], capture_output=True, timeout=60).returncode == 0
    except OSError:
        return False


def _venv_python():
    for path in (os.path.join(ROOT, ".venv", "bin", "python"), os.path.join(ROOT, ".venv", "Scripts", "python.exe")):
        if os.path.exists(path):
            return path
    return None


def find_zig():
    """The command that runs zig, without installing anything: ``$ZIG`` if
    set, else ``python -m ziglang`` with this Python or the repo's .venv."""
    if os.environ.get("ZIG"):
        return [os.environ["ZIG"]]
    if python_executable() == sys.executable and importlib.util.find_spec("ziglang"):
        return [sys.executable, "-m", "ziglang"]
    venv_python = _venv_python()
    if venv_python and _python_has_ziglang(venv_python):
        return [venv_python, "-m", "ziglang"]
    return None


_zig = None


def zig_command():
    """``find_zig()``, installing ``ziglang`` into .venv when nothing has it."""
    global _zig
    if _zig:
        return _zig
    _zig = find_zig()
    if _zig:
        return _zig
    venv_python = _venv_python()
    if venv_python is None:
        raise BuildError(
            "zig is needed to cross-compile the kernel and no Python here has the ziglang "
            "package: run `python -m pip install ziglang` (or scripts/setup_env.sh, then "
            "this script again), or set ZIG to a zig binary"
        )
    # A venv being re-created (by setup_env.sh, say) runs as the base Python:
    # pip would then install into that one.
    probe = subprocess.run(
        [venv_python, "-c", "import sys; print(sys.prefix != sys.base_prefix)"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    if probe.stdout.strip() != "True":
        raise BuildError(
            "%s is not a working virtual environment: run scripts/setup_env.sh, "
            "then this script again" % os.path.join(ROOT, ".venv")
        )
    print("installing %s (a build-time dependency) into .venv" % ZIGLANG, flush=True)
    proc = subprocess.run([venv_python, "-m", "pip", "install", "-q", "--disable-pip-version-check", ZIGLANG])
    if proc.returncode != 0:
        raise BuildError("pip could not install ziglang into .venv")
    _zig = [venv_python, "-m", "ziglang"]
    return _zig


def zig_environment():
    """zig's global cache holds the MinGW runtime it builds on the first
    Windows build (minutes); keeping it in the user's cache folder (zig's own
    default, made explicit) lets every later build and CI run reuse it."""
    env = dict(os.environ)
    if not env.get("ZIG_GLOBAL_CACHE_DIR"):
        base = env.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        env["ZIG_GLOBAL_CACHE_DIR"] = os.path.join(base, "zig")
    env.setdefault("ZIG_LOCAL_CACHE_DIR", env["ZIG_GLOBAL_CACHE_DIR"])
    return env


def run_compiler(cmd, env=None, cwd=None):
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    if proc.returncode != 0:
        raise BuildError("compiler failed (%s):\n%s%s" % (" ".join(cmd), proc.stdout, proc.stderr))
    return proc


@functools.lru_cache(maxsize=None)
def _tool_version(cmd):
    proc = subprocess.run(list(cmd), capture_output=True, text=True, env=zig_environment())
    return (proc.stdout or proc.stderr).strip().splitlines()[0] if proc.returncode == 0 else "?"


def tool_version(cmd):
    """The first line ``cmd`` prints (``zig version``, ``cc --version``), asked once."""
    return _tool_version(tuple(cmd))


# -- checking what came out ----------------------------------------------------

# What each tag must come out as: (format, architecture, minimum OS or None).
EXPECTED = {
    "linux-x86_64": ("elf", "x86_64", None),
    "linux-aarch64": ("elf", "aarch64", None),
    "macos-x86_64": ("mach-o", "x86_64", (10, 13)),
    "macos-arm64": ("mach-o", "arm64", (11, 0)),
    "windows-x86_64": ("pe", "x86_64", None),
    "windows-arm64": ("pe", "arm64", None),
}
# A shared library of ours may need the C library and libm and nothing else.
ELF_ALLOWED_NEEDED = {"libc.so.6", "libm.so.6"}
GLIBC_MAX = (2, 17)


def check_library(path, tag, sanitized=False):
    """Raise BuildError unless ``path`` is what ``tag`` must be; return the
    header information, with the version the library reports when it runs here."""
    try:
        info = library_headers.inspect(path, VERSION_SYMBOLS)
    except ValueError as exc:
        raise BuildError(str(exc)) from None
    fmt, arch, minos = EXPECTED[tag]
    problems = []
    if (info["format"], info["arch"], info["kind"]) != (fmt, arch, "shared"):
        problems.append(
            "is %s %s %s, not a %s %s shared library" % (info["format"], info["arch"], info["kind"], fmt, arch)
        )
    if minos is not None and info.get("minos") != minos:
        problems.append("needs macOS %s, not %s" % (info.get("minos"), "%d.%d" % minos))
    if fmt == "elf" and not sanitized:
        extra = sorted(set(info["needed"]) - ELF_ALLOWED_NEEDED)
        if extra:
            problems.append("needs %s beyond libc and libm" % ", ".join(extra))
        if info["glibc"] and info["glibc"] > GLIBC_MAX:
            problems.append("needs glibc %s, newer than %d.%d" % (".".join(map(str, info["glibc"])), *GLIBC_MAX))
    if fmt == "pe" and not set(VERSION_SYMBOLS) & set(info["exports"]):
        problems.append(
            "exports no %s (exports: %s)" % (" or ".join(VERSION_SYMBOLS), ", ".join(info["exports"]) or "nothing")
        )
    elif not info["symbols"]:
        problems.append("has no %s symbol" % " or ".join(VERSION_SYMBOLS))
    if not problems and tag == platforms.host_tag() and not sanitized:
        info["version"] = load_and_ask_version(path, info["symbols"][0])
    if problems:
        raise BuildError("%s (%s): %s" % (os.path.basename(path), tag, "; ".join(problems)))
    return info


def load_and_ask_version(path, symbol):
    """Load the library with ctypes in a child Python (so that this process
    holds no handle to it) and return what its version function answers."""
    code = (
        "import ctypes, sys\n"
        "lib = ctypes.CDLL(sys.argv[1])\n"
        "f = lib.%s\nf.restype = ctypes.c_int; f.argtypes = []\n"
        "print(f())\n" % symbol
    )
    proc = subprocess.run([python_executable(), "-c", code, path], capture_output=True, text=True, timeout=60)
    if proc.returncode != 0 or not proc.stdout.strip().lstrip("-").isdigit():
        raise BuildError(
            "%s does not load with ctypes or its %s does not answer:\n%s%s" % (path, symbol, proc.stdout, proc.stderr)
        )
    return int(proc.stdout.strip())


# -- building --------------------------------------------------------------------


def compile_command(tag, compiler, source, output, sanitize=False):
    """The command that builds ``tag``'s library of every C file of ``source``'s kernel into ``output``."""
    flags = list(platforms.CFLAGS) + list(platforms.LINK_FLAGS)
    if compiler == "zig":
        target = platforms.TARGETS[tag][0]
        # -s: no debug information or local symbols (the Windows DLL shrinks
        # from 220 KB to 75 KB); the exported functions stay.
        cmd = zig_command() + ["cc", "-target", target] + flags + ["-s"]
        if tag.startswith("linux-"):
            cmd.append("-fPIC")
    else:
        cmd = [os.environ.get("CC", "cc")] + flags + ["-fPIC"]
    if sanitize:
        cmd += SANITIZE_FLAGS
    cmd += ["-o", output] + platforms.sources(source)
    if tag.startswith("linux-"):
        cmd.append("-lm")  # libm is part of libSystem on macOS and of the CRT on Windows
    return cmd


def sanitized_library_path(tag=None, out_dir=None):
    tag = tag or platforms.host_tag()
    stem, suffix = os.path.splitext(platforms.library_name(tag))
    return os.path.join(out_dir or SANITIZE_DIR, stem + "-asan" + suffix)


def build_one(tag, compiler, source, out_dir=None, sanitize=False):
    """Compile ``source`` for ``tag``; return the record for build-info.json."""
    if sanitize:
        final = sanitized_library_path(tag, out_dir)
    elif out_dir:
        final = os.path.join(out_dir, platforms.library_name(tag))
    else:
        final = platforms.library_path(tag)
    os.makedirs(os.path.dirname(final), exist_ok=True)
    env = zig_environment() if compiler == "zig" else None
    # Compiled in a scratch folder (zig writes a DLL's import library beside
    # it, which the zips want none of), then copied beside its final name and
    # renamed: the rename is atomic, so the loader never sees a partial file.
    with tempfile.TemporaryDirectory(prefix="build_native-") as scratch:
        built = os.path.join(scratch, os.path.basename(final))
        cmd = compile_command(tag, compiler, source, built, sanitize)
        run_compiler(cmd, env, cwd=scratch)
        info = check_library(built, tag, sanitized=sanitize)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=os.path.dirname(final))
        os.close(fd)
        try:
            shutil.copyfile(built, tmp)
            os.chmod(tmp, 0o755)
            os.replace(tmp, final)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
    version_cmd = (zig_command() + ["version"]) if compiler == "zig" else [cmd[0], "--version"]
    return (
        final,
        info,
        {
            "compiler": compiler,
            "compiler_version": tool_version(version_cmd),
            "command": _portable_command(cmd, built, platforms.sources(source), compiler),
            "sources": [os.path.basename(f) for f in platforms.sources(source)],
            "source_sha256": platforms.sources_sha256(source),
            "library": os.path.basename(final),
            "library_sha256": sha256(final),
            "sanitized": bool(sanitize),
            "built": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        },
    )


def _portable_command(cmd, output, sources, compiler):
    """The command as a user would type it (no temporary or absolute paths)."""
    if compiler == "zig":
        cmd = ["zig"] + cmd[cmd.index("cc") :]
    else:
        cmd = [os.path.basename(cmd[0])] + cmd[1:]
    return [(os.path.basename(c) if c == output or c in sources else c) for c in cmd]


def read_build_info(folder):
    try:
        with open(os.path.join(folder, BUILD_INFO)) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return {}


def write_build_info(folder, records):
    info = read_build_info(folder)
    info.update(records)
    tmp = os.path.join(folder, BUILD_INFO + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(dict(sorted(info.items())), fh, indent=1)
        fh.write("\n")
    os.replace(tmp, os.path.join(folder, BUILD_INFO))


def zig_build_problems(source=None, folder=None):
    """{tag: why} for each library in ``folder`` (default: the package's)
    that is not a zig build of ``source``'s kernel (every ``.c`` and ``.h`` beside it) as it is now;
    empty when all are."""
    source = source or platforms.SOURCE
    folder = folder or platforms.LIB_DIR
    info = read_build_info(folder)
    source_hash = platforms.sources_sha256(source)
    problems = {}
    for tag in platforms.TARGETS:
        name = platforms.library_name(tag)
        path = os.path.join(folder, name)
        record = info.get(tag) or {}
        if not os.path.isfile(path):
            problems[tag] = "%s is missing" % name
        elif record.get("compiler") != "zig" or record.get("sanitized"):
            problems[tag] = "%s is not a zig build" % name
        elif record.get("library_sha256") != sha256(path):
            problems[tag] = "%s was replaced since the zig build (by a host cc build?)" % name
        elif record.get("source_sha256") != source_hash:
            problems[tag] = "%s was built from another version of the sources in %s" % (
                name,
                platforms.kernel_folder(source),
            )
    return problems


def describe(tag, info):
    parts = ["%s %s" % (info["format"], info["arch"])]
    if info.get("minos"):
        parts.append("macOS %d.%d+" % info["minos"])
    if info.get("glibc"):
        parts.append("glibc %s+" % ".".join(map(str, info["glibc"])))
    if info.get("needed"):
        parts.append("needs " + " ".join(info["needed"]))
    if info.get("exports"):
        parts.append("exports " + " ".join(info["exports"]))
    if "version" in info:
        parts.append("loads, version %d" % info["version"])
    return "%-15s %7d bytes  %s" % (tag, info["size"], ", ".join(parts))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--all", action="store_true", help="every platform (the default)")
    which.add_argument("--host", action="store_true", help="this machine's platform only")
    which.add_argument(
        "--target",
        nargs="+",
        metavar="TAG",
        choices=sorted(platforms.TARGETS),
        help="these platforms: " + ", ".join(platforms.TARGETS),
    )
    parser.add_argument(
        "--source",
        default=platforms.SOURCE_DIR,
        help="the kernel's folder, or a C file in it: every .c there is compiled (default: the package's core/native)",
    )
    parser.add_argument(
        "--out", help="output folder (default: the package's lib/ folder; build/native-sanitize/ with --sanitize)"
    )
    parser.add_argument(
        "--cc",
        choices=("zig", "cc"),
        default=None,
        help="compiler: zig (default; cross-compiles) or the system cc ($CC; this machine's platform only)",
    )
    parser.add_argument(
        "--sanitize",
        action="store_true",
        help="build this machine's library with cc and AddressSanitizer + "
        "UndefinedBehaviorSanitizer, to a separate path",
    )
    args = parser.parse_args(argv)

    host = platforms.host_tag()
    compiler = args.cc or ("cc" if args.sanitize else "zig")
    if args.sanitize or args.host or compiler == "cc":
        if host is None:
            parser.error("this machine has no platform tag: use --target with zig")
        if args.target and args.target != [host] or args.all:
            parser.error("--cc cc and --sanitize build this machine's library (%s) only" % host)
        tags = [host]
    else:
        tags = args.target or list(platforms.TARGETS)
    if args.sanitize and compiler != "cc":
        parser.error("--sanitize builds with the system cc")
    source = os.path.abspath(args.source)
    if not os.path.exists(source) or not platforms.sources(source):
        parser.error("no C source at %s" % source)

    if compiler == "zig":
        env = zig_environment()
        print("zig %s, cache %s" % (tool_version(zig_command() + ["version"]), env["ZIG_GLOBAL_CACHE_DIR"]), flush=True)
    records, failed = {}, []
    for tag in tags:
        try:
            path, info, record = build_one(tag, compiler, source, args.out, args.sanitize)
        except BuildError as exc:
            failed.append(tag)
            print("FAILED %s: %s" % (tag, exc), file=sys.stderr, flush=True)
            continue
        if not args.sanitize:
            records.setdefault(os.path.dirname(path), {})[tag] = record
        print(describe(tag, info) + "  -> " + os.path.relpath(path), flush=True)
    for folder, recs in records.items():
        write_build_info(folder, recs)
    if failed:
        print("build_native: %d of %d failed: %s" % (len(failed), len(tags), " ".join(failed)), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BuildError as exc:
        sys.exit("build_native: %s" % exc)
