"""Run a case through the master into a folder and read its results back (for reports and goldens)."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import pandas as pd

from cosim import master


@dataclass(frozen=True)
class CaseResults:
    """What one ``python -m cosim.master`` run wrote."""

    case: str
    folder: Path
    summary: dict
    traces: dict[str, pd.DataFrame]


def run_case(case: str, out: Path, fault_info: Optional[str] = None,
             controllers: Optional[Sequence[str]] = None, plots: bool = False) -> CaseResults:
    """Run ``case`` with the master's own command line into ``out``; RuntimeError if it fails."""
    argv = [case, "--out", str(out), "--quiet"]
    if fault_info:
        argv += ["--fault-info", fault_info]
    if controllers:
        argv += ["--controllers", ",".join(controllers)]
    if not plots:
        argv.append("--no-plots")
    code = master.main(argv)
    if code != 0:
        raise RuntimeError(f"python -m cosim.master {' '.join(argv)} exited with {code}")
    return read_results(case, out)


def read_results(case: str, folder: Path) -> CaseResults:
    """Read summary.json and every <controller>.csv of a results folder."""
    folder = Path(folder)
    summary = json.loads((folder / "summary.json").read_text())
    traces = {p.stem: pd.read_csv(p) for p in sorted(folder.glob("*.csv"))}
    return CaseResults(case, folder, summary, traces)
