"""What a shared library's header bytes say, read without any tool: ELF
(machine, DT_NEEDED, glibc symbol versions), Mach-O 64 (CPU type, minimum
macOS from LC_BUILD_VERSION or LC_VERSION_MIN_MACOSX) and PE32+ (machine,
DLL flag, export names). ``build_native.py`` checks its builds with it."""

import re
import struct

ELF_MACHINES = {62: "x86_64", 183: "aarch64"}
MACHO_CPUS = {0x01000007: "x86_64", 0x0100000C: "arm64"}
PE_MACHINES = {0x8664: "x86_64", 0xAA64: "arm64"}


def _elf_needed(data):
    """The DT_NEEDED names of a 64-bit little-endian ELF shared object."""
    (phoff,) = struct.unpack_from("<Q", data, 32)
    phentsize, phnum = struct.unpack_from("<HH", data, 54)
    loads, dynamic = [], None
    for i in range(phnum):
        p_type, _, p_offset, p_vaddr, _, p_filesz = struct.unpack_from("<IIQQQQ", data, phoff + i * phentsize)
        if p_type == 1:
            loads.append((p_vaddr, p_offset, p_filesz))
        elif p_type == 2:
            dynamic = (p_offset, p_filesz)
    if dynamic is None:
        return []

    def file_offset(vaddr):
        for start, off, size in loads:
            if start <= vaddr < start + size:
                return off + vaddr - start
        raise ValueError("ELF: address %#x outside every PT_LOAD" % vaddr)

    needed, strtab = [], None
    for pos in range(dynamic[0], dynamic[0] + dynamic[1], 16):
        tag, val = struct.unpack_from("<qQ", data, pos)
        if tag == 0:
            break
        if tag == 1:
            needed.append(val)
        elif tag == 5:
            strtab = file_offset(val)
    return [data[strtab + n : data.index(b"\0", strtab + n)].decode() for n in needed]


def _macho_minos(data, ncmds):
    pos = 32
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, pos)
        if cmd in (0x32, 0x24):  # LC_BUILD_VERSION, LC_VERSION_MIN_MACOSX
            (version,) = struct.unpack_from("<I", data, pos + (12 if cmd == 0x32 else 8))
            return (version >> 16, (version >> 8) & 0xFF)
        pos += size
    return None


def _pe_exports(data, pe):
    """The names a PE32+ DLL exports (its export directory's name table)."""
    (n_sections,) = struct.unpack_from("<H", data, pe + 6)
    (opt_size,) = struct.unpack_from("<H", data, pe + 20)
    opt = pe + 24
    if struct.unpack_from("<H", data, opt)[0] != 0x20B:
        raise ValueError("PE: not a PE32+ image")
    export_rva, _ = struct.unpack_from("<II", data, opt + 112)
    sections = [
        struct.unpack_from("<IIII", data, opt + opt_size + 40 * i + 8) for i in range(n_sections)
    ]  # virtual size, RVA, raw size, raw offset

    def file_offset(rva):
        for vsize, start, rsize, raw in sections:
            if start <= rva < start + max(vsize, rsize):
                return raw + rva - start
        raise ValueError("PE: address %#x outside every section" % rva)

    if export_rva == 0:
        return []
    count, _, names_rva = struct.unpack_from("<III", data, file_offset(export_rva) + 24)
    names = []
    for i in range(count):
        (rva,) = struct.unpack_from("<I", data, file_offset(names_rva) + 4 * i)
        start = file_offset(rva)
        names.append(data[start : data.index(b"\0", start)].decode())
    return names


def inspect(path, symbols=()):
    """What the header bytes say: a dict with format, arch, kind and, per
    format, minos (Mach-O), needed and glibc (ELF), exports (PE); and
    ``symbols``, those of the given names the file holds."""
    with open(path, "rb") as fh:
        data = fh.read()
    info = {"size": len(data)}
    if data[:4] == b"\x7fELF":
        if data[4] != 2 or data[5] != 1:
            raise ValueError("%s: not a 64-bit little-endian ELF" % path)
        e_type, machine = struct.unpack_from("<HH", data, 16)
        info.update(
            format="elf",
            arch=ELF_MACHINES.get(machine, "machine %d" % machine),
            kind="shared" if e_type == 3 else "type %d" % e_type,
            needed=_elf_needed(data),
        )
        # The version names of the symbols it binds (GLIBC_2.2.5, GLIBC_2.17...).
        info["glibc"] = max(
            (tuple(int(x) for x in m.groups() if x) for m in re.finditer(rb"GLIBC_(2)\.(\d+)(?:\.(\d+))?", data)),
            default=None,
        )
    elif data[:4] == b"\xcf\xfa\xed\xfe":
        cputype, _, filetype, ncmds = struct.unpack_from("<iIII", data, 4)
        info.update(
            format="mach-o",
            arch=MACHO_CPUS.get(cputype & 0xFFFFFFFF, hex(cputype)),
            kind="shared" if filetype == 6 else "filetype %d" % filetype,
            minos=_macho_minos(data, ncmds),
        )
    elif data[:2] == b"MZ":
        (pe,) = struct.unpack_from("<I", data, 0x3C)
        if data[pe : pe + 4] != b"PE\0\0":
            raise ValueError("%s: MZ header without a PE signature" % path)
        (machine,) = struct.unpack_from("<H", data, pe + 4)
        (characteristics,) = struct.unpack_from("<H", data, pe + 22)
        info.update(
            format="pe",
            arch=PE_MACHINES.get(machine, hex(machine)),
            kind="shared" if characteristics & 0x2000 else "not a DLL",
            exports=_pe_exports(data, pe),
        )
    else:
        raise ValueError("%s: neither ELF, Mach-O 64 nor PE" % path)
    # Every format keeps its symbol names NUL-terminated (Mach-O with a leading "_").
    info["symbols"] = [s for s in symbols if s.encode() + b"\0" in data]
    return info
