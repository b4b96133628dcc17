"""Shared fixtures: the FMUs are built once per test session (skipped when up to date)."""
from __future__ import annotations

import pytest

from cosim.fmus.builder import ensure_built


@pytest.fixture(scope="session")
def fmus():
    """Paths of all built FMUs, by name."""
    return ensure_built()


@pytest.fixture(scope="session")
def plant_fmu():
    return ensure_built(["AUVPlant"])["AUVPlant"]
