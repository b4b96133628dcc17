"""Run the chosen controllers of a case and write their results atomically (CSV, summary.json, figures)."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable, Optional, Sequence

from cosim.output.atomic import atomic_directory
from cosim.cli.options import fail
from cosim.cli.provenance import run_record
from cosim.engine.loop import RunError
from cosim.studies.run.case_run import run_case
from cosim.studies.run.results import write_case_run

__all__ = ["write_runs"]


def write_runs(case, chosen: Sequence[str], systems: dict, run_one: Callable, out_dir: Path, *, coupling: str,
               fault_info: Optional[str], plots: bool, quiet: bool, engine: Optional[str] = None,
               failures: tuple = (RunError,), twin_one: Optional[Callable] = None,
               described: Optional[dict] = None) -> int:
    """Run each chosen controller with ``run_one(controller, progress_bar_or_None) -> DataFrame`` and
    write, atomically, its CSV, ``summary.json`` and the figures into ``out_dir``; print the table.

    ``twin_one(controller, progress_bar_or_None) -> DataFrame`` runs the controller's fault-free twin
    (:func:`cosim.engine.twin.fault_free`); its CSV goes to ``out_dir/twin/<controller>.csv``, and
    summary.json's ``fault_effect`` and the heading figure use it; it returns None when the system has
    no fault events (the run is then its own twin and no twin CSV is written). None: no twin.
    summary.json also records what was run (:func:`cosim.cli.provenance.run_record`: version, case
    file and its hash, fault information, every FMU's effective parameters); ``described`` is the
    {FMU path: variables} cache of the systems' build, read again where missing.

    Shared by ``python -m cosim.master`` and ``python -m cosim.libcosim``. Returns the exit status: 0, 1 on a failed run
    (an exception in ``failures``, or any other error, reported in one line), 130 on Ctrl-C.
    """
    from cosim.studies.analysis import metrics

    show_bar = not quiet   # a bar on a terminal, a line every 10 % elsewhere (cosim.output.progress)
    suffix = f" ({engine})" if engine else ""
    current = None
    try:
        with atomic_directory(out_dir) as tmp:
            def with_bar(run, c, what):
                bar = None
                if show_bar:
                    from cosim.output.progress import progress
                    bar = progress(systems[c].n_steps, f"{case.name} {c}{what}{suffix}")
                try:
                    return run(c, bar)
                finally:
                    if bar is not None:
                        bar.close()

            def runner(system, c, what, _progress):
                nonlocal current
                current = c if not what else f"{c}, fault-free twin"
                return with_bar(run_one if not what else twin_one, c, what)

            # the run itself is the Python API's (cosim.studies.run.case_run), with this command's engine and bars
            run = run_case(case, chosen, fault_info=fault_info, coupling=coupling, twin=twin_one is not None,
                           runner=runner, engine=engine, systems={c: systems[c] for c in chosen})
            current = None
            summary = run.summary
            summary.update(run_record(case, {c: systems[c] for c in chosen}, described))
            write_case_run(run, tmp, plots=plots, title_suffix=suffix)
    except failures as exc:
        return fail(1, f"{case.name} [{current}]: {exc}; no results written")
    except KeyboardInterrupt:
        return fail(130, f"interrupted; no results written ({out_dir} left as it was)")
    except Exception as exc:  # noqa: BLE001 - e.g. disk full: one line, exit 1
        where = f" [{current}]" if current else ""
        return fail(1, f"{case.name}{where}: {type(exc).__name__}: {exc}; no results written")
    if not quiet:
        from cosim.studies.analysis.verdict import verdict_lines
        scenario = getattr(case, "scenario", None)   # the fault, then the scenario file's events, in words
        fault = scenario.description if scenario is not None and scenario.description else None
        print("\n".join(verdict_lines(summary, fault)))
        print()
        print(metrics.format_table(summary))
        print(f"results in {out_dir}/", file=sys.stderr)
    return 0
