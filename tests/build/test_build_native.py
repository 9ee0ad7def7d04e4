"""scripts/build_native.py: zig's six libraries come out as the platforms
they are for, land atomically where the loader looks, are recorded so that
the zips ship only zig builds of the current source; and a kernel built
with AddressSanitizer and UndefinedBehaviorSanitizer runs under Python
with no report.

Until the real kernel's source is in the package, the builds use
``tests/native_fixture/placeholder_kernel.c`` (kept out of the package)."""

import ctypes
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import build_native  # noqa: E402  (standard library only)

sys.path.pop(0)
platforms = build_native.platforms
SCRIPT = os.path.join(ROOT, "scripts", "build_native.py")
PLACEHOLDER = os.path.join(ROOT, "tests", "native_fixture", "placeholder_kernel.c")
HAS_KERNEL = os.path.isfile(platforms.SOURCE)
HOST = platforms.host_tag()


def run_build(*args):
    proc = subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


needs_zig = pytest.mark.skipif(
    build_native.find_zig() is None, reason="no zig: pip install ziglang into this Python or .venv (or set ZIG)"
)
needs_cc = pytest.mark.skipif(
    shutil.which(os.environ.get("CC", "cc")) is None or HOST is None,
    reason="no system cc, or no platform tag for this machine",
)


@pytest.fixture(scope="module")
def zig_libs(tmp_path_factory):
    out = tmp_path_factory.mktemp("zig")
    log = run_build("--all", "--source", PLACEHOLDER, "--out", str(out))
    return out, log


# -- zig's builds -------------------------------------------------------------------


@needs_zig
def test_zig_builds_the_six_libraries_and_nothing_else(zig_libs):
    out, log = zig_libs
    names = sorted(os.listdir(out))
    assert len(platforms.TARGETS) == 6 and "windows-arm64" in platforms.TARGETS
    assert names == sorted([platforms.library_name(t) for t in platforms.TARGETS] + [build_native.BUILD_INFO])
    assert log.count(" -> ") == 6


@needs_zig
@pytest.mark.parametrize("tag", sorted(platforms.TARGETS))
def test_each_library_is_the_platform_it_is_for(zig_libs, tag):
    out, _ = zig_libs
    info = build_native.check_library(os.path.join(out, platforms.library_name(tag)), tag)
    fmt, arch, minos = build_native.EXPECTED[tag]
    assert (info["format"], info["arch"], info["kind"]) == (fmt, arch, "shared")
    if fmt == "mach-o":
        # Named in the target; zig's default would make the library macOS 15 only.
        assert info["minos"] == {"macos-x86_64": (10, 13), "macos-arm64": (11, 0)}[tag]
    if fmt == "elf":
        assert set(info["needed"]) <= {"libc.so.6", "libm.so.6"}
        assert info["glibc"] <= (2, 17)
    if fmt == "pe":
        assert info["symbols"] and info["symbols"][0] in info["exports"]


@needs_zig
def test_a_library_checked_as_another_platform_is_refused(zig_libs):
    out, _ = zig_libs
    # The two Windows builds differ by their PE machine type only (0x8664, 0xAA64).
    arm = os.path.join(out, platforms.library_name("windows-arm64"))
    assert build_native.library_headers.inspect(arm)["arch"] == "arm64"
    with pytest.raises(build_native.BuildError, match="not a pe x86_64"):
        build_native.check_library(arm, "windows-x86_64")
    x64 = os.path.join(out, platforms.library_name("windows-x86_64"))
    with pytest.raises(build_native.BuildError, match="not a pe arm64"):
        build_native.check_library(x64, "windows-arm64")
    aarch64 = os.path.join(out, platforms.library_name("linux-aarch64"))
    with pytest.raises(build_native.BuildError, match="not a elf x86_64"):
        build_native.check_library(aarch64, "linux-x86_64")
    macos = os.path.join(out, platforms.library_name("macos-x86_64"))
    with pytest.raises(build_native.BuildError, match="not a mach-o arm64"):
        build_native.check_library(macos, "macos-arm64")


@needs_zig
@pytest.mark.skipif(HOST != "linux-x86_64", reason="the Linux x86_64 library loads only there")
def test_the_zig_linux_library_loads_and_answers_its_version(zig_libs):
    out, log = zig_libs
    lib = ctypes.CDLL(os.path.join(out, platforms.library_name("linux-x86_64")))
    assert lib.roughness_kernel_version() == 1
    assert "loads, version 1" in log


@needs_zig
def test_the_record_tells_a_zig_build_of_this_source_from_anything_else(zig_libs, tmp_path):
    out, _ = zig_libs
    folder = tmp_path / "lib"
    shutil.copytree(out, folder)
    assert build_native.zig_build_problems(PLACEHOLDER, str(folder)) == {}
    for tag in platforms.TARGETS:
        assert platforms.recorded_build(tag, str(folder), PLACEHOLDER)["compiler"] == "zig"

    other = tmp_path / "other.c"
    other.write_text(open(PLACEHOLDER).read() + "\n/* changed */\n")
    stale = build_native.zig_build_problems(str(other), str(folder))
    assert sorted(stale) == sorted(platforms.TARGETS)
    assert all("another version" in why for why in stale.values())
    assert platforms.recorded_build("linux-x86_64", str(folder), str(other)) is None

    # A host build over the zig one (as a source checkout makes), and a missing one.
    host_lib = folder / platforms.library_name("linux-x86_64")
    host_lib.write_bytes(host_lib.read_bytes() + b"\0")
    os.remove(folder / platforms.library_name("windows-x86_64"))
    problems = build_native.zig_build_problems(PLACEHOLDER, str(folder))
    assert sorted(problems) == ["linux-x86_64", "windows-x86_64"]
    assert "replaced" in problems["linux-x86_64"] and "missing" in problems["windows-x86_64"]
    assert platforms.recorded_build("linux-x86_64", str(folder), PLACEHOLDER) is None
    assert platforms.recorded_build("windows-x86_64", str(folder), PLACEHOLDER) is None


# -- the host cc build ------------------------------------------------------------------


@needs_cc
def test_the_host_cc_build_loads_and_is_not_taken_for_a_zig_build(tmp_path):
    log = run_build("--host", "--cc", "cc", "--source", PLACEHOLDER, "--out", str(tmp_path))
    path = tmp_path / platforms.library_name(HOST)
    assert "loads, version 1" in log
    assert sorted(os.listdir(tmp_path)) == sorted([path.name, build_native.BUILD_INFO])
    lib = ctypes.CDLL(str(path))
    x = (ctypes.c_double * 3)(1.0, 4.0, 9.0)
    y = (ctypes.c_double * 3)()
    lib.roughness_placeholder_sqrt_sum.restype = ctypes.c_double
    assert lib.roughness_placeholder_sqrt_sum(x, y, ctypes.c_ssize_t(3)) == 6.0
    assert list(y) == [1.0, 2.0, 3.0]
    problems = build_native.zig_build_problems(PLACEHOLDER, str(tmp_path))
    assert problems[HOST].endswith("is not a zig build")


def test_a_failed_compile_leaves_nothing_where_the_loader_looks(tmp_path):
    if shutil.which(os.environ.get("CC", "cc")) is None or HOST is None:
        pytest.skip("no system cc, or no platform tag for this machine")
    bad = tmp_path / "bad.c"
    bad.write_text("int roughness_kernel_version(void) { return }\n")
    out = tmp_path / "lib"
    proc = subprocess.run(
        [sys.executable, SCRIPT, "--host", "--cc", "cc", "--source", str(bad), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode != 0 and "compiler failed" in proc.stderr
    assert os.listdir(out) == []


def test_bad_arguments_are_refused_with_a_reason(tmp_path):
    proc = subprocess.run(
        [sys.executable, SCRIPT, "--target", "macos-arm64", "--cc", "cc"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2 and "this machine's library" in proc.stderr
    proc = subprocess.run(
        [sys.executable, SCRIPT, "--source", str(tmp_path / "none.c")], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2 and "no C source" in proc.stderr


# -- the sanitizers ------------------------------------------------------------------------


def libasan():
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None or not sys.platform.startswith("linux"):
        return None
    path = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    return path if os.path.isabs(path) and os.path.exists(path) else None


needs_asan = pytest.mark.skipif(libasan() is None, reason="needs cc with libasan on Linux (apt-get install gcc)")

# Calls the placeholder through ctypes, in bounds or past the end of its buffer.
PLACEHOLDER_CHILD = textwrap.dedent(r"""
    import ctypes, os, sys
    lib = ctypes.CDLL(os.environ["ROUGHNESS_NATIVE_LIB"])
    assert lib.roughness_kernel_version() == 1
    f = lib.roughness_placeholder_sqrt_sum
    f.restype = ctypes.c_double
    n = int(sys.argv[1])
    x = (ctypes.c_double * 1000)(*range(1000))
    out = (ctypes.c_double * 1000)()
    print("sum", f(x, out, ctypes.c_ssize_t(n)))
""")

SANITIZER_REPORTS = (
    "ERROR: AddressSanitizer",
    "runtime error:",
    "ERROR: LeakSanitizer",
    "SUMMARY: UndefinedBehaviorSanitizer",
)


def sanitized_env(lib):
    env = dict(
        os.environ,
        LD_PRELOAD=libasan(),
        ROUGHNESS_NATIVE_LIB=str(lib),
        ASAN_OPTIONS="detect_leaks=0",
        UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1",
    )
    env.pop("PYTHONPATH", None)
    return env


@pytest.fixture(scope="module")
def sanitized_placeholder(tmp_path_factory):
    out = tmp_path_factory.mktemp("asan")
    run_build("--sanitize", "--source", PLACEHOLDER, "--out", str(out))
    return build_native.sanitized_library_path(HOST, str(out))


@needs_asan
def test_the_sanitized_build_is_a_separate_library_linked_to_the_sanitizers(sanitized_placeholder):
    assert os.path.basename(sanitized_placeholder) != platforms.library_name(HOST)
    assert not sanitized_placeholder.startswith(platforms.LIB_DIR)
    needed = build_native.library_headers.inspect(sanitized_placeholder)["needed"]
    assert any(n.startswith("libasan") for n in needed)
    assert any(n.startswith("libubsan") for n in needed)


@needs_asan
def test_the_sanitizers_watch_a_call_through_ctypes(sanitized_placeholder, tmp_path):
    script = tmp_path / "child.py"
    script.write_text(PLACEHOLDER_CHILD)
    env = sanitized_env(sanitized_placeholder)
    ok = subprocess.run([sys.executable, str(script), "1000"], env=env, capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert not any(r in ok.stdout + ok.stderr for r in SANITIZER_REPORTS), ok.stderr
    assert "sum" in ok.stdout
    # The control: one element past the end is reported, and the process fails.
    over = subprocess.run([sys.executable, str(script), "1001"], env=env, capture_output=True, text=True, timeout=300)
    assert over.returncode != 0
    assert "ERROR: AddressSanitizer: " in over.stderr and "overflow" in over.stderr


@needs_asan
@pytest.mark.skipif(
    not HAS_KERNEL,
    reason="the kernel's source is not in the package yet (the placeholder test above covers the mechanism)",
)
def test_window_and_degenerate_tests_run_clean_on_the_sanitized_kernel(tmp_path):
    run_build("--sanitize", "--out", str(tmp_path))
    lib = build_native.sanitized_library_path(HOST, str(tmp_path))
    # Whole files, not a -k selection: with ROUGHNESS_NATIVE_LIB set, every
    # test whose backend is "native" or "auto" calls the sanitized library
    # (test_native.py holds the two backends' window and degenerate cases).
    files = [
        os.path.join(ROOT, "tests", "core", name)
        for name in ("test_windows.py", "test_degenerate.py", "test_native.py", "test_cluster_windows.py")
    ]
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *[f for f in files if os.path.isfile(f)]],
        cwd=ROOT,
        env=sanitized_env(lib),
        capture_output=True,
        text=True,
        timeout=1800,
    )
    log = proc.stdout + proc.stderr
    assert not any(r in log for r in SANITIZER_REPORTS), log[-6000:]
    assert proc.returncode == 0, log[-6000:]
    assert " passed" in log.splitlines()[-1], log[-2000:]


# -- what the zips take ------------------------------------------------------------------------


def test_no_zip_without_the_six_zig_builds(tmp_path, monkeypatch, capsys):
    """When the libraries are missing and zig cannot build them, build_addon
    stops with a message naming them, before writing any zip."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import build_addon
    finally:
        sys.path.pop(0)
    monkeypatch.setattr(build_addon.platforms, "SOURCE", PLACEHOLDER)
    monkeypatch.setattr(build_addon.platforms, "LIB_DIR", str(tmp_path / "lib"))
    # The build it starts (into that folder) fails at once.
    monkeypatch.setenv("ZIG", "/bin/false")
    with pytest.raises(SystemExit, match=r"no zip made.*missing"):
        build_addon.native_files()
    assert "building the native libraries with zig first" in capsys.readouterr().out


@pytest.mark.skipif(not HAS_KERNEL, reason="the kernel's source is not in the package")
def test_the_zips_carry_every_source_the_installed_add_on_rebuilds_from():
    """An installed add-on may rebuild its library with cc (loader.compile_command) and checks
    its record against the hash of every .c and .h: the zips must carry them all."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import build_addon
    finally:
        sys.path.pop(0)
    shipped = {rel for _, rel in build_addon.package_files()}
    kernel = sorted(f for f in os.listdir(platforms.SOURCE_DIR) if f.endswith((".c", ".h")))
    assert "roughness_kernel.h" in kernel and len(kernel) >= 3
    assert {os.path.join("core", "native", f) for f in kernel} <= shipped
    from blender_addon.core.native import loader

    cmd = loader.compile_command("cc", "out.so")
    assert [c for c in cmd if c.endswith(".c")] == platforms.sources()
    assert all(flag in cmd for flag in platforms.CFLAGS)
    zig = build_native.compile_command("windows-arm64", "cc", platforms.SOURCE_DIR, "out.dll")
    assert [c for c in zig if c.endswith(".c")] == platforms.sources()


def test_the_source_hash_covers_every_c_and_h_file(tmp_path):
    for name, text in (("a.c", "int a;"), ("b.c", "int b;"), ("k.h", "#define K 1")):
        (tmp_path / name).write_text(text)
    first = platforms.sources_sha256(str(tmp_path))
    assert platforms.sources_sha256(str(tmp_path / "a.c")) == first  # a file names its folder
    assert platforms.sources(str(tmp_path)) == [str(tmp_path / "a.c"), str(tmp_path / "b.c")]
    (tmp_path / "k.h").write_text("#define K 2")
    second = platforms.sources_sha256(str(tmp_path))
    (tmp_path / "c.c").write_text("int c;")
    assert len({first, second, platforms.sources_sha256(str(tmp_path))}) == 3
