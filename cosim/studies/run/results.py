"""A case run as files in a folder, and read back (for reports, golden tables and tests).

:func:`run_case_into` runs a case through the Python API (:func:`cosim.studies.run.case_run.run_case`) and
writes what the master writes: ``<controller>.csv``, ``twin/<controller>.csv``, ``summary.json`` and,
with ``plots``, the figures. :func:`read_results` reads such a folder.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import pandas as pd

from cosim.studies.run.case_run import CaseRun, run_case

__all__ = ["CaseResults", "run_case_into", "write_case_run", "read_results"]


@dataclass(frozen=True)
class CaseResults:
    """What one run wrote into a folder."""

    case: str
    folder: Path
    summary: dict
    traces: dict[str, pd.DataFrame]


def write_case_run(run: CaseRun, folder: Path, plots: bool = False, title_suffix: str = "") -> None:
    """Write ``run`` into ``folder``: the master's files (the folder is made; files in it are replaced).
    ``title_suffix`` follows the case name in the figures' titles (e.g. the engine)."""
    from cosim.studies.analysis import metrics

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for c, df in run.traces.items():
        df.to_csv(folder / f"{c}.csv", index=False)
        twin = run.twins.get(c)
        if twin is not None and twin is not df:
            (folder / "twin").mkdir(exist_ok=True)
            twin.to_csv(folder / "twin" / f"{c}.csv", index=False)
    (folder / "summary.json").write_text(json.dumps(run.summary, indent=2, allow_nan=False) + "\n")
    if plots:
        from cosim.studies.figures import plots as figures
        case = run.case
        faults = [(metrics.on_grid(f.time, case.step), f.what()) for f in case.faults]
        info = _fault_information(run)
        figures.make_figures(run.traces, folder, fault_time=metrics.fault_time(case), faults=faults,
                             labels={c: case.controllers[c].label for c in run.traces}, twins=run.twins,
                             figures=case.figures,
                             title=f"{case.name}{title_suffix}: {case.description}{f' ({info})' if info else ''}")


def _fault_information(run: CaseRun) -> str:
    """Where the controllers' fault knowledge came from, for the figures' title ("" with no fault)."""
    if not run.case.faults:
        return ""
    modes = {c: run.summary.get("fault_info", {}).get(c) for c in run.traces}
    words = {"oracle": "fault known at once (oracle)", "detect": "fault detected by the controllers"}
    if len(set(modes.values())) == 1:
        mode = next(iter(modes.values()))
        return words.get(mode, f"fault information: {mode}") if mode else ""
    return "fault information: " + ", ".join(f"{c} {m}" for c, m in modes.items() if m)


def run_case_into(case: str, out: Path, fault_info: Optional[str] = None,
                  controllers: Optional[Sequence[str]] = None, plots: bool = False) -> CaseResults:
    """Run ``case`` (the Python API) and write its results into ``out``; return them as read back."""
    write_case_run(run_case(case, controllers, fault_info=fault_info), out, plots=plots)
    return read_results(case, out)


def read_results(case: str, folder: Path) -> CaseResults:
    """Read summary.json and every <controller>.csv of a results folder."""
    folder = Path(folder)
    summary = json.loads((folder / "summary.json").read_text())
    traces = {p.stem: pd.read_csv(p) for p in sorted(folder.glob("*.csv"))}
    return CaseResults(case, folder, summary, traces)
