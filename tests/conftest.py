"""Shared fixtures: the FMUs are built once per test session (skipped when up to date).

Every test that needs a project FMU takes it from here (``fmus`` by name, or one of the single-FMU
fixtures), so the build happens in one place.
"""
from __future__ import annotations

import pytest

from cosim.fmus.builder import ensure_built


@pytest.fixture(scope="session")
def fmus():
    """Paths of all built FMUs, by name (AUVPlant, FTMPC, BFTC, Guidance)."""
    return ensure_built()


@pytest.fixture(scope="session")
def plant_fmu(fmus):
    return fmus["AUVPlant"]


@pytest.fixture(scope="session")
def ftmpc_fmu(fmus):
    return fmus["FTMPC"]


@pytest.fixture(scope="session")
def guidance_fmu(fmus):
    return fmus["Guidance"]


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory):
    """The tests' own small FMUs (``tests/fmus.py``: Source, Gain, ...), built once per session."""
    from tests.fmus import build_test_fmus
    return build_test_fmus(tmp_path_factory.mktemp("test_fmus"))
