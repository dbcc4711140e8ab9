"""Is the compiled kernel's file whole?  Checked before it is loaded, so that a damaged build cannot crash.

A shared object that is truncated (an interrupted copy or install, a full disk) is mapped by the
dynamic loader all the same; touching a page beyond the end of the file then kills the process with
SIGBUS, which no Python code can catch.  :func:`unsound_build` reads the ELF header of
``fluxcal/pipeline/_ckernel*.so`` (without loading it) and checks that everything the header says the
file holds lies within it: the program header table, every loadable segment's file bytes, and the
section header table (which the linker writes last, so a truncated file loses it first).  Only the
layout is checked, not the code: a file of the right length whose bytes were altered is not caught.

Imports neither numba nor the extension.
"""

from __future__ import annotations

import os
import struct

__all__ = ["elf_problem", "kernel_path", "unsound_build"]

#: ELF identification: the magic number, then the class (1: 32-bit, 2: 64-bit) and the byte order (1: little).
_MAGIC = b"\x7fELF"
_PT_LOAD = 1


def kernel_path() -> str | None:
    """The path of the installed compiled kernel (``fluxcal.pipeline._ckernel``), or None when there is none."""
    import importlib.util

    try:
        spec = importlib.util.find_spec("fluxcal.pipeline._ckernel")
    except (ImportError, ValueError):
        return None
    origin = getattr(spec, "origin", None) if spec is not None else None
    return origin if origin and os.path.isfile(origin) else None


def elf_problem(path: str | os.PathLike[str]) -> str | None:
    """What is wrong with the ELF shared object ``path`` (one phrase), or None when its layout is whole.

    A file that is not ELF (another platform's format) is not judged here: None.
    """
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as fh:
            ident = fh.read(16)
            if len(ident) < 16:
                return f"is {size} bytes long, shorter than an ELF header"
            if ident[:4] != _MAGIC:
                return None
            wide, order = ident[4], ident[5]
            if wide not in (1, 2) or order not in (1, 2):
                return f"has an ELF header of unknown class {wide} or byte order {order}"
            end = "<" if order == 1 else ">"
            head_fmt = end + ("HHIQQQIHHHHHH" if wide == 2 else "HHIIIIIHHHHHH")
            head = fh.read(struct.calcsize(head_fmt))
            if len(head) < struct.calcsize(head_fmt):
                return f"is {size} bytes long, shorter than its ELF header"
            (_type, _machine, _version, _entry, phoff, shoff, _flags, _ehsize, phentsize, phnum, shentsize,
             shnum, _shstrndx) = struct.unpack(head_fmt, head)
            if phnum and phoff + phnum * phentsize > size:
                return f"is truncated: its program headers end at byte {phoff + phnum * phentsize}, the file at {size}"
            if shnum and shoff + shnum * shentsize > size:
                return f"is truncated: its section table ends at byte {shoff + shnum * shentsize}, the file at {size}"
            if not shnum and not shoff:
                return "has no section table (a truncated or stripped-to-nothing build)"
            ph_fmt = end + ("IIQQQQQQ" if wide == 2 else "IIIIIIII")
            need = struct.calcsize(ph_fmt)
            for i in range(phnum):
                fh.seek(phoff + i * phentsize)
                raw = fh.read(need)
                if len(raw) < need:
                    return f"is truncated inside program header {i}"
                fields = struct.unpack(ph_fmt, raw)
                if wide == 2:
                    p_type, p_offset, p_filesz = fields[0], fields[2], fields[5]
                else:
                    p_type, p_offset, p_filesz = fields[0], fields[1], fields[4]
                if p_type == _PT_LOAD and p_offset + p_filesz > size:
                    return (f"is truncated: its loadable segment {i} ends at byte {p_offset + p_filesz}, "
                            f"the file at {size}")
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    return None


def unsound_build() -> str | None:
    """Why the installed compiled kernel must not be loaded (a sentence naming the file), or None: it is
    sound, or there is none (then the import says so)."""
    path = kernel_path()
    if path is None:
        return None
    why = elf_problem(path)
    return None if why is None else f"the compiled kernel {path} {why}"
