"""The Python FMUs' win64 binary: ``fmu_common/native/fmi2_python.c`` cross-compiled with MinGW-w64
(``cosim.fmus.binary.win64_binary``), which finds CPython at run time (docs/hosting.md).

Checked here: every Python FMU carries that DLL (not pythonfmu's); it exports exactly the FMI 2.0
co-simulation functions (the Linux binary's set) and imports no pythonXY.dll; under Wine, with no
Windows CPython on this machine, a small MinGW host (tests/win64_probe_host.c) loads it, gets the
version and types platform, and every fmi2Instantiate answers NULL with a message naming what was
looked for: nothing found, a PYTHONHOME without the DLL, a DLL that lacks a C-API function, one
without a standard library, one that does not start; then the host exits 0. All in one Wine process.
Without MinGW the FMUs get no win64 binary at all (pythonfmu's is dropped), checked without MinGW.
Not checked (no Windows CPython here): a real interpreter loaded and run by the DLL.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.fmus import binary
from cosim.fmus.builder import BUILD_DIR

PYTHON_FMUS = ("AUVPlant", "FTMPC", "BFTC", "Guidance")
HOST_C = Path(__file__).with_name("win64_probe_host.c")
OBJDUMP = "x86_64-w64-mingw32-objdump"
PYTHON_DLL = "python{}{}.dll".format(*sys.version_info[:2])


def _need(*tools):
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        pytest.skip(f"{' and '.join(missing)} not installed (Debian: apt-get install gcc-mingw-w64-x86-64 wine "
                    f"wine64; .ci/run installs them)")


@pytest.fixture(scope="module")
def dll(fmus, tmp_path_factory):
    _need(binary.MINGW, OBJDUMP)
    out = tmp_path_factory.mktemp("win64") / "FTMPC.dll"
    with zipfile.ZipFile(fmus["FTMPC"]) as z:
        assert "binaries/win64/FTMPC.dll" in z.namelist(), "MinGW is installed but FTMPC.fmu has no win64 binary"
        out.write_bytes(z.read("binaries/win64/FTMPC.dll"))
    return out


def test_every_python_fmu_carries_the_dll_built_from_the_projects_source(fmus, dll):
    ours = binary.win64_binary(BUILD_DIR / ".binary").read_bytes()
    for name in PYTHON_FMUS:
        with zipfile.ZipFile(fmus[name]) as z:
            win64 = [n for n in z.namelist() if n.startswith("binaries/win64/")]
            assert win64 == [f"binaries/win64/{name}.dll"], (name, win64)
            assert z.read(win64[0]) == ours, f"{name}.fmu's win64 binary is not cosim.fmus.binary's"


def _fmi2_cs_functions() -> set[str]:
    """The functions fmi2Functions.h declares for co-simulation (common ones included, model exchange not)."""
    text = (binary.fmi_headers() / "fmi2Functions.h").read_text()
    model_exchange = text.rindex("Functions for FMI2 for Model Exchange")
    co_simulation = text.rindex("Functions for FMI2 for Co-Simulation")
    declared = re.compile(r"FMI2_Export\s+\w+TYPE\s+(fmi2\w+)\s*;")
    return set(declared.findall(text[:model_exchange])) | set(declared.findall(text[co_simulation:]))


def test_the_dll_exports_exactly_the_fmi2_functions_and_imports_no_python(dll, plant_fmu, tmp_path):
    dump = subprocess.run([OBJDUMP, "-p", str(dll)], capture_output=True, text=True, check=True).stdout
    table = dump.split("[Ordinal/Name Pointer] Table", 1)[1]
    exports = set(re.findall(r"^\s*\[\s*\d+\]\s+(\S+)\s*$", table.split("\n\n", 1)[0], re.M))
    imports = re.findall(r"DLL Name: (\S+)", dump)
    expected = _fmi2_cs_functions()
    assert len(expected) == 34 and exports == expected, sorted(exports ^ expected)
    so = tmp_path / "AUVPlant.so"
    with zipfile.ZipFile(plant_fmu) as z:
        so.write_bytes(z.read("binaries/linux64/AUVPlant.so"))
    linux = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    assert {line.split()[-1] for line in linux.splitlines() if " T " in line} == expected   # the same calls
    assert sorted(i.lower() for i in imports) == ["kernel32.dll", "msvcrt.dll"], imports       # no pythonXY.dll


def _fake_pythons(root: Path) -> list[Path]:
    """Folders with python3XY.dll impostors: one exporting a single function, one exporting every name the
    binary resolves (functions doing nothing, Py_IsInitialized 0) without a standard library, and the
    same with a Lib\\os.py, whose Py_InitializeEx starts nothing."""
    names = re.findall(r"^\s+F\([^,]+, (\w+),", binary.SOURCE.read_text(), re.M)
    assert len(names) > 40 and "Py_IsInitialized" in names
    finalizing = "Py_IsFinalizing" if sys.version_info >= (3, 13) else "_Py_IsFinalizing"
    names = [finalizing if n == "PY_IS_FINALIZING" else n for n in names]
    full = ["int Py_IsInitialized(void) { return 0; }", "int _Py_NoneStruct[4];", "void *PyExc_ImportError;"]
    full += [f"void {n}(void) {{}}" for n in names if n != "Py_IsInitialized"]
    sources = {"partial": "int Py_IsInitialized(void) { return 0; }\n", "full": "\n".join(full) + "\n"}
    folders = []
    for name, stdlib in (("partial", False), ("full", False), ("full", True)):
        folder = root / f"{name}{'-stdlib' if stdlib else ''}"
        (folder / "Lib").mkdir(parents=True)
        if stdlib:
            (folder / "Lib" / "os.py").write_text("")
        source = root / f"{name}.c"
        source.write_text(sources[name])
        subprocess.run([binary.MINGW, "-shared", str(source), "-o", str(folder / PYTHON_DLL)], check=True)
        folders.append(folder)
    return folders


def _windows(path: Path) -> str:
    return "Z:" + str(path).replace("/", "\\")      # Wine's drive Z: is the Linux root


def test_under_wine_it_loads_and_each_instantiate_without_cpython_is_null_with_the_reason(dll, tmp_path):
    _need(binary.MINGW, "wine")
    host = tmp_path / "host.exe"
    subprocess.run([binary.MINGW, str(HOST_C), f"-I{binary.fmi_headers()}", "-o", str(host), "-static-libgcc"],
                   check=True)
    partial, full, with_stdlib = _fake_pythons(tmp_path / "fake")
    homes = [tmp_path / "no-python-here", partial, full, with_stdlib]
    resources = "file:///" + _windows(tmp_path / "resources").replace("\\", "/")
    env = dict(os.environ, WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    for name in ("PYTHONHOME", "PYTHONPATH"):
        env.pop(name, None)
    result = subprocess.run(["wine", str(host), str(dll), resources, *map(_windows, homes)], capture_output=True,
                            text=True, timeout=300, env=env)
    out = result.stdout.replace("\r", "")
    assert result.returncode == 0 and out.endswith("DOSTEP 3\nDONE\n"), (result.returncode, out, result.stderr[-2000:])
    lines = out.splitlines()
    assert lines[:2] == ["VERSION 2.0", "PLATFORM default"]
    answers = [line for line in lines if line.startswith(("ME ", "CS "))]
    logs = [line for line in lines if line.startswith("LOG ")]
    assert answers == ["ME NULL"] + ["CS NULL"] * 5 and len(logs) == 6, out
    assert all(line.startswith("LOG 3 logStatusError fmi2Instantiate: ") for line in logs), out
    assert "co-simulation only" in logs[0]
    version = "{}.{}".format(*sys.version_info[:2])
    assert (f"no CPython {version} (64-bit) found: {PYTHON_DLL} is not loaded in this process, PYTHONHOME is not "
            f"set, and it is not on the DLL search path (error 126)" in logs[1]), logs[1]
    assert "numpy" in logs[1] and "set PYTHONHOME" in logs[1]
    assert f"PYTHONHOME's {_windows(homes[0])}\\{PYTHON_DLL} did not load (error 126), and it is not" in logs[2], logs[2]
    assert f"{_windows(partial)}\\{PYTHON_DLL} is not a usable CPython {version}: it exports no " in logs[3], logs[3]
    assert (f"found {_windows(full)}\\{PYTHON_DLL} but not its standard library ({_windows(full)}\\Lib\\os.py"
            in logs[4]), logs[4]
    assert f"could not start the Python interpreter (set PYTHONHOME to the CPython {version}" in logs[5], logs[5]


def _fake_fmu(path: Path, win64: bool = True) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>")
        z.writestr("binaries/linux64/X.so", b"pythonfmu's so")
        if win64:
            z.writestr("binaries/win64/X.dll", b"pythonfmu's dll")
        z.writestr("resources/slavemodule.txt", "x")
    return path


def test_replace_binary_puts_ours_for_both_platforms_or_drops_pythonfmus_win64(tmp_path, monkeypatch):
    so, dll = tmp_path / "ours.so", tmp_path / "ours.dll"
    so.write_bytes(b"our so")
    dll.write_bytes(b"our dll")
    for had_win64 in (True, False):
        fmu = _fake_fmu(tmp_path / f"with-{had_win64}.fmu", had_win64)
        binary.replace_binary(fmu, so, dll)
        with zipfile.ZipFile(fmu) as z:
            assert z.read("binaries/linux64/X.so") == b"our so" and z.read("binaries/win64/X.dll") == b"our dll"
            assert z.read("resources/slavemodule.txt") == b"x"
    fmu = _fake_fmu(tmp_path / "no-mingw.fmu")
    monkeypatch.setattr(binary, "mingw_compiler", lambda: None)
    assert binary.win64_binary(tmp_path / "cache") is None      # no MinGW: no win64 binary ...
    binary.replace_binary(fmu, so, binary.win64_binary(tmp_path / "cache"))
    with zipfile.ZipFile(fmu) as z:                                # ... and pythonfmu's is not kept
        assert sorted(z.namelist()) == ["binaries/linux64/X.so", "modelDescription.xml", "resources/slavemodule.txt"]
    assert "x86_64-w64-mingw32-gcc not found" in binary.NO_WIN64
