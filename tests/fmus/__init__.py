"""Tiny pythonfmu FMUs for the master's own tests (no controller FMU needed).

``build_test_fmus(dest)`` builds ``Source.fmu`` and ``Gain.fmu`` once per test process, with the
project's binary (``cosim.fmus.builder.build_script``), each in a fresh Python process (pythonfmu's
builder imports the script and edits ``sys.path`` in the building process; the tests' own process stays
as it was).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = {"Source": HERE / "cosim_test_source.py", "Gain": HERE / "cosim_test_gain.py"}
_BUILT: dict[str, Path] = {}


def build_test_fmus(dest: Path) -> dict[str, Path]:
    """{name: path} of the test FMUs, built into ``dest`` on the first call of the process."""
    if not _BUILT:
        dest.mkdir(parents=True, exist_ok=True)
        for name, script in SCRIPTS.items():
            code = ("import sys; from cosim.fmus.builder import build_script; "
                    "build_script(sys.argv[1], sys.argv[2])")
            subprocess.run([sys.executable, "-c", code, str(script), str(dest / f"{name}.fmu")],
                           check=True, capture_output=True, cwd=dest, timeout=120)
            _BUILT[name] = dest / f"{name}.fmu"
    return dict(_BUILT)
