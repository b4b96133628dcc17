"""Tiny pythonfmu FMUs for the master's own tests (no controller FMU needed).

``build_test_fmus(dest)`` builds ``Source.fmu`` and ``Gain.fmu`` once per test process.
"""
from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = {"Source": HERE / "cosim_test_source.py", "Gain": HERE / "cosim_test_gain.py"}
_BUILT: dict[str, Path] = {}


def build_test_fmus(dest: Path) -> dict[str, Path]:
    """{name: path} of the test FMUs, built into ``dest`` on the first call of the process."""
    if not _BUILT:
        from pythonfmu import FmuBuilder

        dest.mkdir(parents=True, exist_ok=True)
        for name, script in SCRIPTS.items():
            _BUILT[name] = Path(FmuBuilder.build_FMU(script, dest=dest))
    return dict(_BUILT)
