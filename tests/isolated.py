"""Run Python code in a fresh subprocess in which this project is NOT importable.

Used to prove that an FMU's bundled copy of the project code is complete, and that a host
crash (or a clean exit) after an FMU failure is seen from the outside.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_PRELUDE = f"""
import sys, importlib.util
ROOT = {str(ROOT)!r}
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in type(f).__module__.lower()
                    and "editable" not in getattr(f, "__name__", "").lower()]
sys.path[:] = [p for p in sys.path if p not in ("", ".", ROOT)]
for _m in [m for m in sys.modules if m.split(".")[0] in ("auv_model", "fmu_common", "fmu_plant", "fmu_controller", "cosim")]:
    del sys.modules[_m]
for _pkg in ("auv_model", "fmu_common", "fmu_plant", "fmu_controller", "cosim"):
    assert importlib.util.find_spec(_pkg) is None, f"project package {{_pkg}} is still importable"
"""


def run_isolated(code: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``code`` (dedented) with the project hidden; cwd is a neutral folder."""
    script = _PRELUDE + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=timeout, cwd="/")
