"""Run a case with OSP libcosim instead of our master: ``python -m cosim.libcosim case1|case2|case3|case.toml``.

For each compared controller it writes the case's SSP and scenario file (:mod:`cosim.interop.ssp`, into
``build/`` for the cases in ``cosim/cases``, into a temporary folder for any other case file),
loads them with libcosimpy (``CosimExecution.from_ssp_file``, a scenario manager with
``load_scenario``), steps the execution to the stop time and writes, atomically, into the
output directory (default ``results/<case>-libcosim/``) the same files as ``python -m
cosim.master``: ``<controller>.csv`` with ``time`` and every output of every FMU as
``<instance>.<variable>`` at every communication point (t = 0 included), ``summary.json`` and the
figures, so :mod:`cosim.studies.analysis.metrics` and :mod:`cosim.studies.figures.plots` read either engine's results.

What libcosim does (its fixed-step algorithm, libcosim 0.11): the FMUs are stepped in parallel
from the outputs of the previous communication point, which is the master's ``jacobi``
coupling; a case with ``coupling = "gauss-seidel"`` is refused. Scenario events are applied
before the step that starts at or after their time, as in the master, but only from the first
step on (the master has events due at t = 0 in force during initialisation already).

Recording: Real and Integer outputs through a time-series observer (full double precision, every
step, t = 0 included); Boolean and String outputs through a file observer restricted to them
(libcosimpy's time-series observer has no Boolean or String samples, and libcosim initialises an
execution inside its first step, so no value can be read between initialisation and that step).
The ``time`` column is n * h as in the master, not libcosim's nanosecond clock.

FMU log messages go to libcosim's console log (stderr) at warning level and above (error only
with ``--quiet``); a failed step stops the run with libcosim's error message (exit 1).
"""
from __future__ import annotations

import argparse
import csv
import shutil
import sys
import tempfile
from ctypes import POINTER, c_char_p, c_double, c_int, c_int64, c_size_t, c_uint32
from pathlib import Path
from typing import Any, Callable, Optional

from cosim.cli.options import (
    CommandError,
    run_parser,
    build_fmus,
    fail,
    command,
    select_run,
)
from cosim.cli.set_option import check_settings, parse_settings
from cosim.config.case import CASES_DIR
from cosim.config.errors import CaseError, ScenarioError
from cosim.engine.loop import DeferredInterrupt
from cosim.engine.system import System, build_systems
from cosim.hosting.variables import describe

__all__ = ["LibcosimError", "run_ssp", "main"]


class LibcosimError(RuntimeError):
    """libcosim could not load or run a system."""


def _lib():
    try:
        from libcosimpy._internal import libcosimc
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise LibcosimError("libcosimpy is not installed: pip install -e '.[libcosim]' "
                            "(or pip install libcosimpy)") from exc
    return libcosimc()


_CONSOLE = []


def _console_log(level: str) -> None:
    """libcosim's console log (stderr) at ``level``: without it libcosim shows no FMU message at all."""
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    if not _CONSOLE:
        fn = _lib().cosim_log_setup_simple_console_logging
        fn.restype, fn.argtypes = None, []
        fn()
        _CONSOLE.append(True)
    log_output_level(getattr(CosimLogLevel, level))


def _last_error() -> str:
    from libcosimpy._internal import get_last_error_message

    try:
        return get_last_error_message()
    except Exception:  # noqa: BLE001 - best effort for a message
        return "(no message from libcosim)"


def _samples(kind: str, observer, slave: int, ref: int, count: int) -> tuple[list[int], list]:
    """(step numbers, values) of one Real or Integer variable (``kind``) from step 0, ``count`` samples.

    Called through ctypes directly: libcosimpy 0.0.6's ``time_series_real_samples`` trims its
    result by the number of zero step numbers, which drops a sample whenever step 0 is read.
    """
    from libcosimpy.CosimObserver import CosimObserver

    ctype = c_double if kind == "Real" else c_int
    fn = getattr(_lib(), f"cosim_observer_slave_get_{kind.lower()}_samples")
    fn.restype = c_int64
    fn.argtypes = [POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                   POINTER(ctype), POINTER(c_int64), POINTER(c_int64)]
    values, steps, times = (ctype * count)(), (c_int64 * count)(), (c_int64 * count)()
    n = fn(observer.ptr(), slave, ref, 0, count, values, steps, times)
    if n < 0:
        raise LibcosimError(f"could not read the samples of variable {ref} of slave {slave}: {_last_error()}")
    return list(steps[:n]), list(values[:n])


def _file_observer(log_dir: Path, config: Path):
    """A libcosim file observer logging only the variables named in ``config`` (LogConfig.xml)."""
    from libcosimpy.CosimObserver import CosimObserver

    fn = _lib().cosim_file_observer_create_from_cfg
    fn.restype = POINTER(CosimObserver)
    fn.argtypes = [c_char_p, c_char_p]
    ptr = fn(str(log_dir).encode(), str(config).encode())
    if not ptr:
        raise LibcosimError(f"could not create a file observer: {_last_error()}")
    return CosimObserver(CosimObserver._CosimObserver__create_key, ptr)


def _log_config(variables: dict[str, list[str]]) -> str:
    from xml.sax.saxutils import quoteattr

    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<simulators timeStampedFileNames="false">']
    for instance, names in variables.items():
        lines.append(f'  <simulator name={quoteattr(instance)} decimationFactor="1">')
        lines += [f"    <variable name={quoteattr(n)}/>" for n in names]
        lines.append("  </simulator>")
    lines.append("</simulators>")
    return "\n".join(lines) + "\n"


def run_ssp(ssp: Path | str, scenario: Optional[Path | str], system: System,
            progress: Optional[Callable[[int], None]] = None, log_level: str = "WARNING"):
    """Run an SSP (written by :mod:`cosim.interop.ssp` for ``system``) with libcosim; return the master's DataFrame.

    ``system`` gives the instances (column order), the step and the stop time; the SSP's own
    DefaultExperiment gives the algorithm. Raises :class:`LibcosimError` when libcosim fails.
    """
    import pandas as pd

    _lib()
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    _console_log(log_level)
    h, n_steps = system.step, system.n_steps
    order = [f.name for f in system.fmus]
    outputs = {f.name: [v for v in describe(f.fmu).values() if v.causality == "output"] for f in system.fmus}
    tmp = Path(tempfile.mkdtemp(prefix="cosim-libcosim-"))
    try:
        # Ctrl-C is acted on between chunks of steps, never inside an FMU (loading included)
        with DeferredInterrupt() as interrupt:
            try:
                execution = CosimExecution.from_ssp_file(str(ssp))
            except AssertionError:
                if interrupt.requested:      # Ctrl-C while libcosim instantiated the FMUs
                    raise KeyboardInterrupt from None
                raise LibcosimError(f"libcosim could not load {ssp}: {_last_error()}") from None
            index = {s.name.decode(): s.index for s in execution.slave_infos()}
            missing = [n for n in order if n not in index]
            if missing:
                raise LibcosimError(f"{ssp} has no component(s) {missing}; it has {sorted(index)}")
            series = CosimObserver.create_time_series(buffer_size=n_steps + 1)
            if not execution.add_observer(series):
                raise LibcosimError(f"could not add an observer: {_last_error()}")
            kinds = {"Real": CosimVariableType.REAL, "Integer": CosimVariableType.INTEGER}
            for name in order:
                for v in outputs[name]:
                    if v.type in kinds and not series.start_time_series(index[name], int(v.valueReference), kinds[v.type]):
                        raise LibcosimError(f"could not observe {name}.{v.name}: {_last_error()}")
            others = {n: [v.name for v in outputs[n] if v.type not in kinds] for n in order}
            others = {n: names for n, names in others.items() if names}
            files = None
            if others:
                config = tmp / "LogConfig.xml"
                config.write_text(_log_config(others))
                files = _file_observer(tmp / "logs", config)
                if not execution.add_observer(files):
                    raise LibcosimError(f"could not add the file observer: {_last_error()}")
            manipulator = None
            if scenario is not None:
                manipulator = CosimManipulator.create_scenario_manager()
                if not execution.add_manipulator(manipulator) or not execution.load_scenario(manipulator, str(scenario)):
                    raise LibcosimError(f"libcosim could not load the scenario {scenario}: {_last_error()}")
            done = 0
            chunk = max(1, min(100, n_steps))
            while done < n_steps:
                interrupt.check()
                k = min(chunk, n_steps - done)
                if not execution.step(k):
                    if interrupt.requested:
                        raise KeyboardInterrupt
                    t = execution.status().current_time * 1e-9
                    raise LibcosimError(f"libcosim step failed at t = {t:.6g} s: {' '.join(_last_error().split())}")
                done += k
                if progress is not None:
                    progress(k)

        columns: dict[str, list[Any]] = {"time": [n * h for n in range(n_steps + 1)]}
        for name in order:
            for v in outputs[name]:
                if v.type not in kinds:
                    continue
                steps, values = _samples("Real" if v.type == "Real" else "Integer", series, index[name],
                                         int(v.valueReference), n_steps + 1)
                if steps != list(range(n_steps + 1)):
                    raise LibcosimError(f"{name}.{v.name}: libcosim recorded steps {steps[:3]}..{steps[-3:]} "
                                        f"({len(steps)}), expected 0..{n_steps}")
                columns[f"{name}.{v.name}"] = values
        # the file observer writes its last rows when the execution (which holds it) is destroyed
        del execution, manipulator, files
        import gc
        gc.collect()
        for name, names in others.items():
            columns.update(_read_file_log(tmp / "logs", name, names, outputs[name], n_steps))
        ordered = ["time"] + [f"{n}.{v.name}" for n in order for v in outputs[n]]
        return pd.DataFrame({c: columns[c] for c in ordered})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _read_file_log(log_dir: Path, instance: str, names: list[str], variables, n_steps: int) -> dict[str, list[Any]]:
    # <instance>.csv, or <instance>_<date>_<time>.csv: libcosim 0.11 ignores timeStampedFileNames="false"
    found = [p for p in log_dir.glob(f"{instance}*.csv")
             if p.stem == instance or p.stem[len(instance):len(instance) + 1] == "_"]
    if len(found) != 1:
        raise LibcosimError(f"libcosim's file observer wrote {len(found)} log files for {instance} "
                            f"({[p.name for p in found]}); expected one")
    path = found[0]
    types = {v.name: v.type for v in variables}
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    cols = {h.split(" [")[0]: i for i, h in enumerate(header)}
    steps = [int(r[cols["StepCount"]]) for r in body]
    if steps != list(range(n_steps + 1)):
        raise LibcosimError(f"{path.name}: steps {steps[:3]}..{steps[-3:]} ({len(steps)}), expected 0..{n_steps}")
    out = {}
    for name in names:
        raw = [r[cols[name]] for r in body]
        out[f"{instance}.{name}"] = [s not in ("0", "false") for s in raw] if types[name] == "Boolean" else raw
    return out


# ====================================================================== command line
def _parser() -> argparse.ArgumentParser:
    return run_parser(
        "python -m cosim.libcosim",
        "Run a case through OSP libcosim (libcosimpy) from its generated SSP and scenario, and write the same "
        "CSVs, summary.json and figures as python -m cosim.master.",
        out_help="output directory (default: results/<case>-libcosim/); replaced atomically on success",
        fault_info_help="override the controllers' fault_info parameter (written into the SSP's binding)",
        quiet_help="no progress bar, no table, FMU errors only")


@command(_parser)
def main(args) -> int:
    """Command-line entry point (``main(argv=None)``); returns the exit status."""
    try:
        case, chosen, out_dir, overrides = select_run(args, lambda case: Path("results") / f"{case.name}-libcosim")
        if case.coupling != "jacobi":
            raise CommandError(2, f"{case.name}: coupling {case.coupling!r}: libcosim's fixed-step algorithm is "
                                  f"Jacobi only")
        _lib()
        build_fmus(case, chosen)
        check_settings(case, chosen, parse_settings(args.set))
    except LibcosimError as exc:
        return fail(1, str(exc))
    except CommandError as exc:
        return fail(exc.code, str(exc))

    from cosim.interop import ssp as ssp_mod
    own_case = case.path.resolve().parent == CASES_DIR.resolve() and not overrides and not args.set
    ssp_dir = ssp_mod.BUILD_DIR if own_case else Path(tempfile.mkdtemp(prefix="cosim-ssp-"))
    try:
        systems, files = {}, {}
        try:
            described: dict[Path, dict] = {}
            systems = build_systems(case, chosen, overrides, described=described,
                                    override_origins={"fault_info": "--fault-info sets fault_info"})
            for c in chosen:
                ssp, scen, _ = ssp_mod.write_system(systems[c], case, c, ssp_dir, described)
                files[c] = (ssp, scen)
        except (CaseError, ScenarioError) as exc:
            return fail(2, str(exc))
        return _run_all(case, chosen, systems, files, out_dir, args)
    finally:
        if not own_case:
            shutil.rmtree(ssp_dir, ignore_errors=True)


def _run_all(case, chosen, systems, files, out_dir, args) -> int:
    from cosim.cli.results import run_and_write

    def run_one(system, c: str, twin: bool, progress):
        return run_ssp(files[c][0], files[c][1] if systems[c].scenario is not None else None, systems[c],
                       progress=progress, log_level="ERROR" if args.quiet else "WARNING")

    return run_and_write(case, chosen, systems, run_one, out_dir, coupling="jacobi", fault_info=args.fault_info,
                         plots=not args.no_plots, quiet=args.quiet, twin=False, engine="libcosim",
                         failures=(LibcosimError,))


if __name__ == "__main__":
    sys.exit(main())
