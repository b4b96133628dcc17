"""The case runners' command body: run a case's controllers (the Python API, :func:`run_case`), then write
their results atomically (CSV, summary.json, figures), then print the verdict and the table."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional, Sequence

from cosim.output.atomic import atomic_directory
from cosim.cli.options import Console, fail
from cosim.cli.provenance import run_record
from cosim.engine.loop import RunError
from cosim.studies.run.case_run import CaseRun, ProgressHook, Runner, run_case
from cosim.studies.run.results import write_case_run

__all__ = ["run_and_write", "write_results"]


def run_and_write(case, chosen: Sequence[str], systems: dict, runner: Runner, out_dir: Path, *, coupling: str,
                  fault_info: Optional[str], plots: bool, quiet: bool, twin: bool = True,
                  engine: Optional[str] = None, failures: tuple = (RunError,), described: Optional[dict] = None,
                  console: Optional[Console] = None) -> int:
    """Run each chosen controller (and, with ``twin``, its fault-free twin) by :func:`run_case` with
    ``runner``, a progress bar per run unless ``quiet``; then :func:`write_results` into ``out_dir`` and
    print the verdict and the table.

    summary.json also records what was run (:func:`cosim.cli.provenance.run_record`: version, case file and
    its hash, fault information, every FMU's effective parameters); ``described`` is the {FMU path:
    variables} cache of the systems' build, read again where missing. ``console``: FMU log lines go above
    the bars. Shared by ``python -m cosim.master`` and ``python -m cosim.libcosim``. Returns the exit status:
    0, 1 on a failed run (an exception in ``failures``, or any other error, reported in one line), 130 on
    Ctrl-C; nothing is written unless every run succeeded.
    """
    from cosim.studies.analysis import metrics

    suffix = f" ({engine})" if engine else ""
    current = {"run": None}

    def tracked(system, c: str, is_twin: bool, progress):
        current["run"] = f"{c}, fault-free twin" if is_twin else c
        return runner(system, c, is_twin, progress)

    try:
        run = run_case(case, chosen, fault_info=fault_info, coupling=coupling, twin=twin, runner=tracked,
                       engine=engine, systems={c: systems[c] for c in chosen},
                       progress=None if quiet else _bars(case.name, suffix, console))
        current["run"] = None
        run.summary.update(run_record(case, {c: systems[c] for c in chosen}, described))
        write_results(run, out_dir, plots=plots, title_suffix=suffix)
    except failures as exc:
        return fail(1, f"{case.name} [{current['run']}]: {exc}; no results written")
    except KeyboardInterrupt:
        return fail(130, f"interrupted; no results written ({out_dir} left as it was)")
    except Exception as exc:  # noqa: BLE001 - e.g. disk full: one line, exit 1
        where = f" [{current['run']}]" if current["run"] else ""
        return fail(1, f"{case.name}{where}: {type(exc).__name__}: {exc}; no results written")
    if not quiet:
        from cosim.studies.analysis.verdict import verdict_lines
        scenario = getattr(case, "scenario", None)   # the fault, then the scenario file's events, in words
        fault = scenario.description if scenario is not None and scenario.description else None
        print("\n".join(verdict_lines(run.summary, fault)))
        print()
        print(metrics.format_table(run.summary))
        print(f"results in {out_dir}/", file=sys.stderr)
    return 0


def write_results(run: CaseRun, out_dir: Path, *, plots: bool, title_suffix: str = "") -> None:
    """Write a run's CSVs, summary.json and figures into ``out_dir``, atomically (the folder is replaced
    only when everything is written)."""
    with atomic_directory(out_dir) as tmp:
        write_case_run(run, tmp, plots=plots, title_suffix=title_suffix)


def _bars(case_name: str, suffix: str, console: Optional[Console]) -> ProgressHook:
    """A progress bar per run (a bar on a terminal, a line every 10 % elsewhere: cosim.output.progress)."""
    def bar(c: str, is_twin: bool, n_steps: int):
        from cosim.output.progress import progress
        b = progress(n_steps, f"{case_name} {c}{' twin' if is_twin else ''}{suffix}")
        if console is not None:
            console.bar = b
        return b
    return bar
