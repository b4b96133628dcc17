"""Copies of built FMUs with their bundled code changed: another build's code under the same GUID."""
from __future__ import annotations

import zipfile
from pathlib import Path


def heavier_plant(src: Path, dest: Path) -> Path:
    """A copy of AUVPlant.fmu whose bundled Table 1 has twice the mass m (30.5 -> 61 kg)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "resources/auv_model/parameters.py":
                patched = data.replace(b'_p(30.5, "kg"', b'_p(61.0, "kg"')
                assert patched != data
                data = patched
            zout.writestr(item, data)
    return dest
