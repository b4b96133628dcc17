"""Make a pythonfmu 0.7 FMU binary safe to unload and to exit with, in any host (Linux).

The defect (pythonfmu 0.7.0's C++ runtime, ``binaries/linux64/<id>.so``): the binary holds its
interpreter guard in a static ``std::shared_ptr<PyState>`` and "resets" it from an ELF destructor
``finalizePythonInterpreter``. At process exit the C++ static destructor of the shared_ptr runs
first (``exit``'s atexit list) and frees the guard; ``_dl_fini`` then runs the ELF destructor,
which decrements a counter inside the freed heap block (a use-after-free write, seen with
valgrind). Depending on the heap's state that write corrupts malloc's free lists: an abort such as
"corrupted double-linked list" at the end of a run that had written its results. The first
pythonfmu binary loaded in a process is never unloaded (it defines GNU-unique symbols), so it is
always there at exit; an unloaded one (``dlclose``) runs the two destructors in the safe order.

In a host that is not Python (libcosim's ``cosim``, a C program), the guard also owns the
interpreter and finalizes it from that ELF destructor, i.e. after the static destructors of the
extension libraries the FMU imported (casadi, DAQP): Python then destroys casadi objects whose
library is already torn down and the process crashes at exit.

The remedy, from inside the FMU: register ``finalizePythonInterpreter`` of every loaded pythonfmu
binary with ``__cxa_atexit``, keyed to that binary's ``__dso_handle``, *after* the extension
libraries were loaded (at the end of initialisation). Exit handlers run in reverse order of
registration, so the guard is emptied while it is alive, and Python finalized while casadi is
intact; both destructors of the binary then find an empty guard. Keyed to the binary, the handler
also runs (harmlessly) and is dropped when the host unloads the binary, so it never points into an
unloaded library. Anything unexpected (no symbol table, not ELF64, not Linux) skips the remedy.
"""
from __future__ import annotations

import ctypes
import os
import struct
import sys
from typing import Optional

__all__ = ["guard_pythonfmu_exit", "guard_pythonfmu_exit_once", "pythonfmu_libraries", "release_pythonfmu_guard", "release_pythonfmu_guards",
           "script_rerun"]

_FN = "finalizePythonInterpreter"
_SYMTAB: dict[tuple, Optional[int]] = {}   # (st_dev, st_ino, st_size, st_mtime_ns) -> st_value of __dso_handle


class _DlInfo(ctypes.Structure):
    _fields_ = [("dli_fname", ctypes.c_char_p), ("dli_fbase", ctypes.c_void_p),
                ("dli_sname", ctypes.c_char_p), ("dli_saddr", ctypes.c_void_p)]


# ELF64 layout (System V gABI, <elf.h>): the fields read here, by name
ELFMAG = b"\x7fELF"
EI_CLASS, ELFCLASS64 = 4, 2            # e_ident[EI_CLASS]: 64-bit objects
EI_DATA, ELFDATA2LSB = 5, 1            # e_ident[EI_DATA]: little-endian
SHT_SYMTAB = 2                         # section type of the full symbol table
ELF64_EHDR_SHOFF = struct.Struct("<Q")            # Elf64_Ehdr.e_shoff, at offset 0x28
ELF64_EHDR_SHOFF_OFFSET = 0x28
ELF64_EHDR_SHENTSIZE_SHNUM = struct.Struct("<HH")  # Elf64_Ehdr.e_shentsize, e_shnum, at offset 0x3A
ELF64_EHDR_SHENTSIZE_OFFSET = 0x3A
ELF64_SHDR = struct.Struct("<IIQQQQIIQQ")          # Elf64_Shdr: name type flags addr offset size link info align entsize
ELF64_SYM = struct.Struct("<IBBHQQ")               # Elf64_Sym: name info other shndx value size


def _symtab_value(path: str, name: bytes) -> Optional[int]:
    """st_value of symbol ``name`` in the ELF64 little-endian file's .symtab (None if absent)."""
    with open(path, "rb") as fh:
        data = fh.read()
    if data[:4] != ELFMAG or data[EI_CLASS] != ELFCLASS64 or data[EI_DATA] != ELFDATA2LSB:
        return None
    (shoff,) = ELF64_EHDR_SHOFF.unpack_from(data, ELF64_EHDR_SHOFF_OFFSET)
    shentsize, shnum = ELF64_EHDR_SHENTSIZE_SHNUM.unpack_from(data, ELF64_EHDR_SHENTSIZE_OFFSET)
    sections = [ELF64_SHDR.unpack_from(data, shoff + i * shentsize) for i in range(shnum)]
    for _name, sh_type, _flags, _addr, sh_offset, sh_size, sh_link, _info, _align, _entsize in sections:
        if sh_type != SHT_SYMTAB:
            continue
        strtab_offset = sections[sh_link][4]           # the linked string table's sh_offset
        for i in range(sh_size // ELF64_SYM.size):
            st_name, _, _, _, st_value, _ = ELF64_SYM.unpack_from(data, sh_offset + ELF64_SYM.size * i)
            start = strtab_offset + st_name
            if data[start:data.index(b"\0", start)] == name:
                return st_value
    return None


def _exit_handler(path: str, libc) -> Optional[tuple[int, int]]:
    """(address of finalizePythonInterpreter, the binary's __dso_handle) of a loaded binary, or None."""
    st = os.stat(path)
    key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    if key not in _SYMTAB:
        _SYMTAB[key] = _symtab_value(path, b"__dso_handle")
    value = _SYMTAB[key]
    if value is None:
        return None
    lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)   # the binary already loaded: no new load
    try:
        fn = getattr(lib, _FN, None)
        if fn is None:
            return None
        fn_address = ctypes.cast(fn, ctypes.c_void_p).value
        info = _DlInfo()
        if not libc.dladdr(ctypes.c_void_p(fn_address), ctypes.byref(info)) or not info.dli_fbase:
            return None
        handle = info.dli_fbase + value
        if not any(lo <= handle and handle + 8 <= hi for lo, hi in _mapped_ranges(path)):
            return None                        # the file on disk is not the one loaded: do not guess
        if ctypes.c_void_p.from_address(handle).value != handle:   # crtstuff: void *__dso_handle = &__dso_handle
            return None
        return fn_address, handle
    finally:
        libc.dlclose(ctypes.c_void_p(lib._handle))   # give back the reference RTLD_NOLOAD took


def _mapped_ranges(path: str) -> list[tuple[int, int]]:
    """Address ranges at which ``path`` is mapped into this process."""
    ranges = []
    with open("/proc/self/maps") as fh:
        for line in fh:
            parts = line.split(None, 5)
            if len(parts) == 6 and parts[5].strip() == path:
                lo, hi = parts[0].split("-")
                ranges.append((int(lo, 16), int(hi, 16)))
    return ranges


def pythonfmu_libraries(include_deleted: bool = False) -> list[str]:
    """Paths of the FMU binaries (``.../binaries/linux64/*.so``) mapped into this process (Linux;
    [] elsewhere). ``include_deleted``: also binaries whose file was removed since they were loaded
    (their path without the " (deleted)" mark; ``dlopen(..., RTLD_NOLOAD)`` still finds them)."""
    try:
        with open("/proc/self/maps") as fh:
            lines = fh.readlines()
    except OSError:
        return []
    out: list[str] = []
    for line in lines:
        parts = line.split(None, 5)
        if len(parts) == 6 and "/binaries/linux64/" in parts[5]:
            path = parts[5].strip()
            if path.endswith(" (deleted)"):
                if not include_deleted:
                    continue                     # a deleted file's symbol table cannot be read
                path = path[:-len(" (deleted)")]
            if path.endswith(".so") and path not in out:
                out.append(path)
    return out


_REGISTERED: set[str] = set()   # binaries whose exit handler is registered in this process


def guard_pythonfmu_exit_once() -> int:
    """:func:`guard_pythonfmu_exit` if no binary is guarded yet in this process, else nothing.

    SafeSlave calls it at every instantiation: a host may free an instance without initialising it
    and must still exit safely. Once one binary is guarded this costs nothing (reading the process's
    maps at every instantiation left ~0.15 kB behind each time); the end of every initialisation
    guards the binaries loaded since (:func:`guard_pythonfmu_exit`).
    """
    return 0 if _REGISTERED else guard_pythonfmu_exit()


def guard_pythonfmu_exit() -> int:
    """Register the exit handler of every loaded pythonfmu binary (again: the latest registration
    runs first at exit); return how many were registered. Never raises."""
    if not sys.platform.startswith("linux"):
        return 0
    try:
        libc = ctypes.CDLL(None)
        register = libc.__cxa_atexit
        register.restype = ctypes.c_int
        register.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    except (OSError, AttributeError):
        return 0
    libc.dlclose.argtypes = [ctypes.c_void_p]
    libc.dladdr.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    count = 0
    for path in pythonfmu_libraries():
        try:
            entry = _exit_handler(path, libc)
            if entry is not None and register(entry[0], None, entry[1]) == 0:
                _REGISTERED.add(path)
                count += 1
        except Exception:  # noqa: BLE001 - a remedy must never break the FMU
            continue
    return count


def script_rerun(script_globals: dict, script_locals: dict) -> bool:
    """Undo what pythonfmu 0.7 does to an FMU's script at every ``fmi2Instantiate`` (PythonFMU issue 229).

    Call it at the end of the FMU script as ``script_rerun(globals(), locals())``. pythonfmu 0.7
    imports the script module, then compiles the script again and runs it with the module's dict
    as globals and a fresh dict as locals, scans that dict for the slave class, takes the class
    from the module and drops one reference to the module's dict that it never took; it also
    inserts the resources folder into ``sys.path`` again. With a script that defines its class,
    the rerun's copy of the class (kept alive by a list pythonfmu never frees) held the missing
    reference, at ~28 kB per instance. Our scripts only import their class, so nothing new stays
    alive, and this gives the module's dict the reference pythonfmu will drop, and removes the
    repeated ``sys.path`` entry. Returns True on a rerun (False on the ordinary import).
    """
    if len(sys.path) > 1 and sys.path[0] in sys.path[1:]:
        entry = sys.path.pop(0)                 # the string pythonfmu inserted just now, again
        # pythonfmu created it with PyUnicode_FromString and never drops that reference: with our
        # local name and getrefcount's argument that makes 3; then it is the one, and freed here
        if sys.getrefcount(entry) == 3:
            ctypes.pythonapi.Py_DecRef(ctypes.py_object(entry))
        del entry
    if script_locals is script_globals:
        return False
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(script_globals))
    # pythonfmu only reads the *name* of the slave class from the rerun's dict (and takes the class
    # itself from the module), but keeps two strings per entry of that class's MRO: show it the
    # shortest class of the hierarchy under the same name
    from pythonfmu import Fmi2Slave
    for name, value in list(script_locals.items()):
        if isinstance(value, type) and issubclass(value, Fmi2Slave) and value is not Fmi2Slave:
            mro = value.__mro__
            script_locals[name] = mro[mro.index(Fmi2Slave) - 1]
    return True


def release_pythonfmu_guard(lib) -> bool:
    """Host side: empty the interpreter guard of one loaded pythonfmu binary (a ``ctypes.CDLL``),
    by calling its ``finalizePythonInterpreter``; False if the library is not pythonfmu's.

    Call it after ``fmi2FreeInstance`` and before unloading the binary. Safe while other instances
    exist (each keeps its own reference to the guard) and in a process whose interpreter was
    started by the host (the guard then never finalizes Python)."""
    fn = getattr(lib, _FN, None)
    if fn is None:
        return False
    fn.restype, fn.argtypes = None, []
    fn()
    return True


def release_pythonfmu_guards() -> int:
    """Host side: :func:`release_pythonfmu_guard` for every pythonfmu binary still loaded (deleted
    files included); returns how many. Meant for an ``atexit`` hook; never raises."""
    count = 0
    mode = getattr(os, "RTLD_NOLOAD", 0) | getattr(os, "RTLD_LAZY", 1)
    for path in pythonfmu_libraries(include_deleted=True):
        try:
            lib = ctypes.CDLL(path, mode=mode)   # the loaded library itself (no new load), even if deleted
            count += release_pythonfmu_guard(lib)
        except Exception:  # noqa: BLE001 - best effort at exit
            continue
    return count
