"""Co-simulation tooling around the FMUs: hosting them, configuring, running and studying runs.

Every module directly in ``cosim/`` is a command (``python -m cosim.<command>``; all of them are
also ``python -m cosim COMMAND``, ``__main__``); the work is done in the sub-packages, one job each
(README, "How it is built")::

    output/    files and folders written atomically; progress on a terminal or a pipe
    hosting/   one FMU instance through fmpy; what a model description declares
    config/    the files a user writes: faults, scenarios, cases, sweep specs, their schema; the
               controller registry
    fmus/      the project's FMUs: registry, pythonfmu build, the Python FMUs' binary, the native plant
    engine/    a system of FMUs and the fixed-step master loop that steps it; the fault-free twin
    cli/       the command table, the command line shared by the runners, running and writing a case
    interop/   SSP packages, a closed loop as one FMU, the libcosim runner, cross-check files, port tables
    studies/   run/ the Python run API, analysis/, figures/, sweep/, paper/, speed/ (benchmarks)

Arrows point down that list's order reversed: studies and interop use the engine, the engine
uses config and hosting, and nothing imports a command module.
"""
from pathlib import Path

COSIM_DIR = Path(__file__).resolve().parent
"""The ``cosim`` package folder (cases, scenarios, sweeps and golden tables live here)."""
ROOT = COSIM_DIR.parent
"""The repository (the FMUs land in ``ROOT / "build"``)."""
