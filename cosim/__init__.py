"""Co-simulation tooling around the FMUs: hosting them, configuring, running and studying runs.

Every module directly in ``cosim/`` is a command (``python -m cosim.<command>``); the work is
done in the sub-packages, one job each (README, "How it is built")::

    hosting/   one FMU instance through fmpy; what a model description declares
    config/    the files a user writes: faults, scenarios, cases, sweep specs, and their schema
    engine/    a system of FMUs and the fixed-step master loop that steps it
    cli/       the command line shared by the runners, and atomic result writing
    interop/   SSP packages, the libcosim runner, port tables
    studies/   metrics, figures, the paper report, golden tables, sweeps, benchmarks

Arrows point down that list's order reversed: studies and interop use the engine, the engine
uses config and hosting, and nothing imports a command module.
"""
from pathlib import Path

COSIM_DIR = Path(__file__).resolve().parent
"""The ``cosim`` package folder (cases, scenarios, sweeps and golden tables live here)."""
ROOT = COSIM_DIR.parent
"""The repository (the FMUs land in ``ROOT / "build"``)."""
