"""A seeded mutation fuzzer of the mesh readers.

Seeds are generated meshes written by every writer, hand-made variants of
each format (colours, comments, binary OFF, odd PLY layouts) and, when
../shared is present, small meshes cut from the real ones and the raw heads
of the real files. Each input is one seed with one mutation: a truncation,
byte or bit flips, an edited header number, a huge count, a chunk deleted or
repeated, inserted junk, lines swapped or repeated, a PLY type changed.

Every input must either load into valid arrays (finite float64 (N, 3)
vertices, int64 (M, 3) faces indexing them; a binary STL, one with a NUL
byte, never as an empty mesh) or raise a MeshFormatError whose message
starts with the file's name, and the peak memory traced while
reading must stay within a bound proportional to the file's size.

The default run (2,500 inputs) takes a few seconds; a longer one:
``pytest tests/core/test_fuzz_io.py --fuzz-count 20000 -s`` (or
``ROUGHNESS_FUZZ_COUNT=20000``), which prints the table of outcomes by kind
of mutation. Any input that breaks the rule is saved under the test's
tmp_path and named in the failure, with its index to replay it.
"""

import collections
import os
import re
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from blender_addon.core import shapes
from blender_addon.core.io import (
    MeshFormatError,
    load_mesh,
    save_obj,
    save_off,
    save_ply,
    save_stl,
)

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "meshes"
# Memory bound: a multiple of the file's size plus a constant for the
# interpreter's own small allocations. Measured peaks are under 40x.
BOUND_FACTOR, BOUND_CONSTANT = 64, 2 * 2**20


def _option(config, name, env, default):
    value = config.getoption(name, default=None)
    return int(value if value is not None else os.environ.get(env, default))


# ------------------------------------------------------------------ seeds


def _written(vertices, faces, tag):
    """One mesh through every writer: {(name, extension): bytes}."""
    import tempfile

    out = {}
    writers = [
        (".off", save_off, {}),
        (".obj", save_obj, {}),
        (".ply", save_ply, {"encoding": "ascii"}),
        (".ply", save_ply, {}),
        (".ply", save_ply, {"encoding": "binary_big_endian", "dtype": np.float32}),
        (".stl", save_stl, {"ascii": True}),
        (".stl", save_stl, {}),
    ]
    with tempfile.TemporaryDirectory() as folder:
        for k, (ext, save, options) in enumerate(writers):
            path = os.path.join(folder, f"s{k}{ext}")
            save(path, vertices, faces, **options)
            out[(f"{tag}-{k}", ext)] = Path(path).read_bytes()
    return out


HAND_MADE = {
    ("coff", ".off"): b"COFF\n# colours\n4 2 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n"
    b"1 1 0 0 0 255 255\n0 1 0 9 9 9 255\n3 0 1 2 255 0 0\n4 0 2 3 1 0.1 0.2 0.3 1.0\n",
    ("noff", ".off"): b"NOFF 3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n",
    ("4off", ".off"): b"4OFF\n3 1 0\n0 0 0 2\n2 0 0 2\n0 4 0 2\n3 0 1 2\n",
    ("boff", ".off"): b"OFF BINARY\n"
    + np.array([4, 2, 0], ">i4").tobytes()
    + np.array([0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0], ">f4").tobytes()
    + np.array([3, 0, 1, 2, 0, 4, 0, 1, 2, 3, 0], ">i4").tobytes(),
    ("objx", ".obj"): b"# x\nmtllib a.mtl\nv 0 0 0\nv 1 0 0 1.0\nv 1 1 0 1 0 0\nv 0 1 \\\n 0\nvt 0 0\nvn 0 0 1\n"
    b"g g\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -3//1 -1//1\nl 1 2\n",
    ("plyx", ".ply"): b"ply\nformat ascii 1.0\ncomment c\nelement material 1\nproperty list uchar float d\n"
    b"element vertex 4\nproperty double x\nproperty float y\nproperty short z\n"
    b"property list uchar int nb\nelement face 2\nproperty uchar flags\n"
    b"property list uchar int vertex_indices\nproperty float q\nend_header\n"
    b"2 0.5 0.5\n0 0 0 1 3\n1 0 0 0\n1 1 0 2 0 1\n0 1 0 0\n1 3 0 1 2 0.5\n2 4 0 1 2 3 0.5\n",
    ("plyb", ".ply"): b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    b"property float z\nelement face 1\nproperty list int64 uint vertex_index\nend_header\n"
    + np.array([0, 0, 0, 1, 0, 0, 0, 1, 0], ">f4").tobytes()
    + np.array([3], ">i8").tobytes()
    + np.array([0, 1, 2], ">u4").tobytes(),
}


def _submesh(vertices, faces, nfaces):
    """The first ``nfaces`` faces and the vertices they use, renumbered."""
    faces = faces[:nfaces]
    used, inverse = np.unique(faces, return_inverse=True)
    return vertices[used], inverse.reshape(faces.shape)


def seeds():
    out = dict(HAND_MADE)
    out.update(_written(*shapes.icosphere(1), "icosphere"))
    v, f = shapes.grid(3)
    out.update(_written(v, f, "grid"))
    # Issue 20: a binary STL whose header starts with 'solid' (CAD exporters write them).
    out[("stl-solid-header", ".stl")] = _binary_stl_with_a_solid_header()
    quads = np.array([[0, 1, 2, 3], [0, 3, 4, 5]])
    out.update(_written(np.random.default_rng(1).normal(size=(6, 3)) * 1e3, quads, "quads"))
    if SHARED.is_dir():
        for name in ("bimba_original.off", "fandisk.obj", "armadillo.obj"):
            path = SHARED / name
            if path.is_file():
                out.update(_written(*_submesh(*load_mesh(path), 150), name))
        for name in ("bimba_original.off", "fandisk.obj", "dragon_vrip.ply"):
            path = SHARED / name
            if path.is_file():
                with open(path, "rb") as f:
                    head = b"".join(f.readline() for _ in range(2000))
                out[(f"{name}-head", path.suffix)] = head
    return out


# -------------------------------------------------------------- mutations

HUGE = [
    b"1000000000000",
    b"1" + b"0" * 30,
    b"4294967295",
    b"18446744073709551615",
    b"2147483647",
    b"-1",
    b"1e300",
    b"\xc2\xb2",
    b"1_0",
    b"0",
    b"nan",
    b"9" * 120,
    b"+3",
    b"3.5",
]
JUNK = [
    b" nan ",
    b"1_0",
    b"\xef\xbb\xbf",
    b"/",
    b"//",
    b"\x00" * 7,
    b"\n",
    b"inf",
    b"-",
    b" 1e999 ",
    b"\r",
    b"#",
    b"\\\n",
    b"element junk 1000000000\n",
    b"property list uint64 int x\n",
    b"property float w\n",
    b"property float x\n",  # issue 20: a repeated name, refused
    b"property list uchar int vertex_indices\n",
    b"f 1 2 3\n",
    b"v 1 2\n",
    b"3 0 1 2\n",
    b"solid\n",
    b"vertex 1 2 3\n",
    b"end_header\n",
    b"\xff\xfe",
    b"\t\t",
    b"1/2",
]
TYPE_SWAPS = [
    (b"float", b"double"),
    (b"double", b"float"),
    (b"uchar", b"int64"),
    (b"int", b"uint64"),
    (b"little", b"big"),
    (b"big", b"little"),
    (b"uchar", b"float"),
    (b"binary_little_endian", b"ascii"),
    (b"ascii", b"binary_little_endian"),
    (b"vertex_indices", b"vertex_index"),
    (b"OFF", b"COFF"),
]
_NUMBER = re.compile(rb"[0-9]+(?:\.[0-9]+)?")


def _truncate(rng, data):
    return data[: int(rng.integers(0, len(data)))]


def _byte_flip(rng, data):
    a = bytearray(data)
    for _ in range(int(rng.integers(1, 9))):
        a[int(rng.integers(len(a)))] = int(rng.integers(256))
    return bytes(a)


def _bit_flip(rng, data):
    a = bytearray(data)
    for _ in range(int(rng.integers(1, 5))):
        a[int(rng.integers(len(a)))] ^= 1 << int(rng.integers(8))
    return bytes(a)


def _replace_number(rng, data, window):
    found = list(_NUMBER.finditer(data[:window]))
    if not found:
        return _byte_flip(rng, data)
    m = found[int(rng.integers(len(found)))]
    return data[: m.start()] + HUGE[int(rng.integers(len(HUGE)))] + data[m.end() :]


def _header_edit(rng, data):
    return _replace_number(rng, data, 400)


def _huge_count(rng, data):
    """Counts where the formats keep them: PLY element lines, the OFF count
    line, binary STL's word at 80, binary OFF's three words."""
    counts = list(re.finditer(rb"(element \S+ )([0-9]+)", data[:2000]))
    if counts:
        m = counts[int(rng.integers(len(counts)))]
        return data[: m.start(2)] + HUGE[int(rng.integers(len(HUGE)))] + data[m.end(2) :]
    if len(data) >= 84 and not data.lstrip().startswith(b"solid") or b"BINARY" in data[:40]:
        at = 80 if b"BINARY" not in data[:40] else data.index(b"BINARY") + 7 + 4 * int(rng.integers(3))
        value = [2**32 - 1, 2**31 - 1, 2**31, 10**9, 0][int(rng.integers(5))]
        return data[:at] + int(value).to_bytes(4, "little" if at == 80 else "big") + data[at + 4 :]
    return _replace_number(rng, data, 200)


def _wrong_size(rng, data):
    i, j = sorted(int(x) for x in rng.integers(0, len(data) + 1, 2))
    if rng.random() < 0.5:
        return data[:i] + data[j:]  # a chunk deleted
    return data[:j] + data[i:j] + data[j:]  # a chunk repeated


def _junk(rng, data):
    i = int(rng.integers(0, len(data) + 1))
    if rng.random() < 0.2:
        junk = rng.integers(0, 256, int(rng.integers(1, 16)), dtype=np.uint8).tobytes()
    else:
        junk = JUNK[int(rng.integers(len(JUNK)))]
    return data[:i] + junk + data[i:]


def _lines(rng, data):
    lines = data.split(b"\n")
    if len(lines) < 3:
        return _junk(rng, data)
    i, j = (int(x) for x in rng.integers(0, len(lines), 2))
    if rng.random() < 0.5:
        lines[i], lines[j] = lines[j], lines[i]
    else:
        lines.insert(i, lines[j])
    return b"\n".join(lines)


def _header_line_repeated(rng, data):
    """A line of the header (the first 30 lines) repeated elsewhere in it: a
    PLY property or element declared twice, an OFF count line twice."""
    lines = data.split(b"\n")
    head = min(len(lines), 30)
    if head < 3:
        return _junk(rng, data)
    i, j = (int(x) for x in rng.integers(1, head, 2))
    lines.insert(i, lines[j])
    return b"\n".join(lines)


def _type_swap(rng, data):
    head = data[:600]
    options = [(a, b) for a, b in TYPE_SWAPS if a in head]
    if not options:
        return _header_edit(rng, data)
    a, b = options[int(rng.integers(len(options)))]
    return head.replace(a, b, 1) + data[600:]


MUTATIONS = {
    "truncation": _truncate,
    "byte flip": _byte_flip,
    "bit flip": _bit_flip,
    "header number": _header_edit,
    "huge count": _huge_count,
    "wrong size": _wrong_size,
    "inserted junk": _junk,
    "lines moved": _lines,
    "header twice": _header_line_repeated,
    "ply/off type": _type_swap,
}


# ----------------------------------------------------------------- checks


def _outcome(path, size):
    """('loaded' | 'refused' | a defect's description, peak traced bytes)."""
    tracemalloc.start()
    try:
        vertices, faces = load_mesh(path)
    except MeshFormatError as e:
        result = "refused" if str(e).startswith(path.name + ": ") else f"error without the name: {e}"
    except Exception as e:  # the fuzzer exists to catch anything else, as a defect
        result = f"{type(e).__name__}: {e}"
    else:
        result = _valid(vertices, faces)
        if result == "loaded" and len(faces) == 0 and path.suffix == ".stl" and b"\0" in path.read_bytes():
            result = "a binary STL read as an empty mesh"  # issue 20: its size disagrees, it must say so
        elif result == "loaded" and path.suffix == ".ply" and _repeated_ply_property(path.read_bytes()):
            result = "a PLY element with a repeated property name loaded"  # issue 20: which one is a guess
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    if result in ("loaded", "refused") and peak > BOUND_FACTOR * size + BOUND_CONSTANT:
        result = f"peak memory {peak} bytes for a file of {size}"
    return result, peak


def _repeated_ply_property(data):
    """Whether a PLY header declares one property name twice in an element."""
    head = data.split(b"end_header", 1)[0].decode("latin-1").split("\n")
    names = None
    for line in head:
        words = line.split()
        if words[:1] == ["element"]:
            names = set()
        elif words[:1] == ["property"] and names is not None and len(words) in (3, 5):
            if words[-1] in names:
                return True
            names.add(words[-1])
    return False


def _valid(vertices, faces):
    if not (
        isinstance(vertices, np.ndarray)
        and vertices.dtype == np.float64
        and vertices.ndim == 2
        and vertices.shape[1] == 3
        and np.isfinite(vertices).all()
    ):
        return f"bad vertices {getattr(vertices, 'dtype', None)} {getattr(vertices, 'shape', None)}"
    if not (isinstance(faces, np.ndarray) and faces.dtype == np.int64 and faces.ndim == 2 and faces.shape[1] == 3):
        return f"bad faces {getattr(faces, 'dtype', None)} {getattr(faces, 'shape', None)}"
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        return "face index out of range"
    return "loaded"


def run_fuzzer(count, seed, folder):
    """Try ``count`` mutated inputs; returns (table by kind, defects)."""
    pool = sorted(seeds().items())
    kinds = sorted(MUTATIONS)
    table = collections.defaultdict(collections.Counter)
    defects, stats = [], []
    for i in range(count):
        rng = np.random.default_rng([seed, i])
        (name, ext), data = pool[int(rng.integers(len(pool)))]
        kind = kinds[int(rng.integers(len(kinds)))]
        mutated = MUTATIONS[kind](rng, data) if data else data
        path = folder / f"f{ext}"
        path.write_bytes(mutated)
        start = time.perf_counter()
        result, peak = _outcome(path, len(mutated))
        stats.append((len(mutated), peak, time.perf_counter() - start))
        table[kind]["tried"] += 1
        table[kind][result if result in ("loaded", "refused") else "defect"] += 1
        if result not in ("loaded", "refused"):
            keep = folder / f"defect-{i}-{name}{ext}"
            keep.write_bytes(mutated)
            defects.append(f"input {i} ({kind} of {name}{ext}, saved as {keep.name}): {result}")
    return table, defects, stats


def _print_table(table, stats, seed):
    size, peak, seconds = np.array(stats).T
    big = size >= 4096
    ratio = (peak[big] / size[big]).max() if big.any() else float("nan")
    print(
        f"\nreader fuzzer, seed {seed}: {len(stats)} inputs of up to {int(size.max())} bytes; "
        f"peak traced memory at most {int(peak.max())} bytes, {ratio:.1f}x the size of files over 4 KiB "
        f"(bound {BOUND_FACTOR}x + 2 MiB); slowest input {seconds.max():.2f} s (a log, not a test)"
    )
    print(f"{'mutation':<15} {'tried':>7} {'loaded':>7} {'refused':>8} {'defects':>8}")
    for kind in sorted(table):
        t = table[kind]
        print(f"{kind:<15} {t['tried']:>7} {t['loaded']:>7} {t['refused']:>8} {t['defect']:>8}")


def test_every_mutated_file_loads_validly_or_is_refused_by_name(request, tmp_path):
    count = _option(request.config, "--fuzz-count", "ROUGHNESS_FUZZ_COUNT", 2500)
    seed = _option(request.config, "--fuzz-seed", "ROUGHNESS_FUZZ_SEED", 11)
    table, defects, stats = run_fuzzer(count, seed, tmp_path)
    _print_table(table, stats, seed)
    assert not defects, f"{len(defects)} defects, first ones:\n" + "\n".join(defects[:10])
    # the mutations reach past the first check: some inputs still load
    assert sum(t["loaded"] for t in table.values()) > count // 20


def test_the_seeds_themselves_load():
    for (name, ext), data in seeds().items():
        if name.endswith("-head"):
            continue  # cut at 2000 lines: refused, the counts disagree
        path = Path(f"/tmp/fuzz-seed-{os.getpid()}{ext}")
        try:
            path.write_bytes(data)
            assert _outcome(path, len(data))[0] == "loaded", (name, ext)
        finally:
            path.unlink()


# ------------------------------------------- cases found by hand (issue 20)


def _binary_stl_with_a_solid_header():
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "s.stl")
        save_stl(path, *shapes.icosphere(1))
        data = Path(path).read_bytes()
    return b"solid exported by a CAD program".ljust(80, b" ") + data[80:]


def _refusal(tmp_path, data, ext):
    path = tmp_path / f"case{ext}"
    path.write_bytes(data)
    result, _ = _outcome(path, len(data))
    assert result == "refused", result
    try:
        load_mesh(path)
    except MeshFormatError as e:
        return e.reason


def test_the_binary_stl_with_a_solid_header_is_a_seed_that_loads(tmp_path):
    path = tmp_path / "s.stl"
    path.write_bytes(_binary_stl_with_a_solid_header())
    vertices, faces = load_mesh(path)
    assert faces.shape == (80, 3) and vertices.shape == (42, 3)


@pytest.mark.parametrize("change", ["one byte short", "a triangle short", "one byte more", "header only", "cut"])
def test_a_binary_stl_whose_header_says_solid_and_whose_size_disagrees_is_refused(tmp_path, change):
    """Not an empty mesh (ascii STL has no NUL bytes and this has): the size is named."""
    data = _binary_stl_with_a_solid_header()
    data = {
        "one byte short": data[:-1],
        "a triangle short": data[:-50],
        "one byte more": data + b"\0",
        "header only": data[:84],
        "cut": data[:200],
    }[change]
    reason = _refusal(tmp_path, data, ".stl")
    assert "binary STL" in reason and f"{len(data)} bytes" in reason and "84 + 50 * 80 = 4084" in reason


def test_mutations_of_the_solid_header_stl_never_load_as_an_empty_mesh(tmp_path):
    data = _binary_stl_with_a_solid_header()
    for i in range(300):
        rng = np.random.default_rng([20, i])
        mutated = _wrong_size(rng, data) if i % 2 else _truncate(rng, data)
        path = tmp_path / "m.stl"
        path.write_bytes(mutated)
        result, _ = _outcome(path, len(mutated))
        if result == "loaded":  # cut inside the header: a text line 'solid ...', ascii STL with no facet
            assert len(load_mesh(path)[1]) > 0 or b"\0" not in mutated, i
        else:
            assert result == "refused", (i, result)


_PLY_HEAD = b"ply\nformat ascii 1.0\nelement vertex 3\n"


@pytest.mark.parametrize(
    "header, needle",
    [
        (
            b"property float x\nproperty float y\nproperty float z\nproperty float x\n"
            b"element face 1\nproperty list uchar int vertex_indices\n",
            "'x'",
        ),
        (
            b"property float x\nproperty float y\nproperty float z\n"
            b"element face 1\nproperty list uchar int vertex_indices\nproperty list uchar int vertex_indices\n",
            "'vertex_indices'",
        ),
        (
            b"property float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar red\n"
            b"element face 1\nproperty list uchar int vertex_indices\n",
            "'red'",
        ),
        (
            b"property float x\nproperty float y\nproperty float z\nproperty list uchar int x\n"
            b"element face 1\nproperty list uchar int vertex_indices\n",
            "'x'",
        ),
        (
            b"property float x\nproperty float y\nproperty float z\n"
            b"element face 1\nproperty uchar flags\nproperty list uchar int vertex_indices\nproperty float flags\n",
            "'flags'",
        ),
    ],
    ids=["scalar x", "face list", "colour", "scalar and list", "face scalar"],
)
def test_a_repeated_property_name_in_a_ply_element_is_refused(tmp_path, header, needle):
    """The last one would win (a reversed winding, a wrong axis) or another
    error would escape: the name is refused, with the element and the line."""
    rows = {
        "'x'": b"0 0 0 5\n1 0 0 5\n0 1 0 5\n",
        "'red'": b"0 0 0 1 2\n1 0 0 1 2\n0 1 0 1 2\n",
    }
    body = rows.get(needle, b"0 0 0\n1 0 0\n0 1 0\n")
    if b"list uchar int x" in header:
        body = b"0 0 0 1 7\n1 0 0 1 7\n0 1 0 1 7\n"
    face = b"3 0 1 2 3 2 1 0\n" if needle == "'vertex_indices'" else b"3 0 1 2\n"
    if needle == "'flags'":
        face = b"1 3 0 1 2 0.5\n"
    reason = _refusal(tmp_path, _PLY_HEAD + header + b"end_header\n" + body + face, ".ply")
    assert "two properties named" in reason and needle in reason, reason
