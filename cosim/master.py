"""The fixed-step co-simulation master: ``python -m cosim.master case1|case2|case3|path/to/case.toml``.

Runs a case (see :mod:`cosim.case`) once per compared controller and writes, atomically, into
the output directory (default ``results/<case>/``): ``<controller>.csv`` (``time`` and every
output of every FMU as ``<instance>.<variable>`` at every communication point, t = 0
included), ``summary.json`` (:mod:`cosim.metrics`) and the paper's figures (:mod:`cosim.plots`).

Algorithm (:func:`run_system`), on fmpy's FMU2Slave through :class:`cosim.fmu_instance.FmuInstance`:

1. instantiate every FMU (logging on); check parameters, connections and scenario against
   the model descriptions;
2. FMI 2.0 start-up: setupExperiment for all; parameters (and scenario events due at t = 0 on
   parameters); enterInitializationMode for all; inputs from the connections of the initial
   outputs (with the modifiers due at t = 0); exitInitializationMode for all;
3. for n = 0 .. N-1 with t = n*h (an integer step counter, never t += h): apply the scenario
   events due at n (see :mod:`cosim.scenario`), then

   * ``jacobi`` (default, as OSP libcosim's fixed-step algorithm): read every output at t,
     set every input from its connection (plus any override or bias), then step every FMU
     from t to t + h. A signal crosses one connection per step: an FMU sees at t the others'
     outputs at t, so a command computed in the step t -> t + h reaches its consumer at t + h;
   * ``gauss-seidel``: the FMUs are stepped one after another in the case's order (plant
     first), each with its inputs set from the freshest outputs (those of FMUs already
     stepped to t + h, the others' at t). The controller then plans from the plant's state at
     t + h, so the master sets its ``delay_compensation`` parameter to false (when it has one):
     both schemes then apply each command over the same interval and agree up to the
     controller's one-step prediction error;

4. record every output at t + h.

A failed FMU call stops the run with a :class:`RunError` naming the instance, the time and the
FMU's own message; FMU log messages go to ``on_log`` as they arrive; the FMUs are freed and
their extracted folders removed whatever happens.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

from cosim.case import COUPLINGS, CaseError, System, describe, load_case, validate_system
from cosim.fmu_instance import FmuError, FmuInstance, LogMessage
from cosim.scenario import Modifiers, ScenarioError, apply_step

__all__ = ["RunError", "CommandError", "run_system", "write_runs", "select_run", "build_fmus", "main"]


class RunError(RuntimeError):
    """A co-simulation run failed (an FMU call returned an error)."""


def _start_value(var) -> Any:
    start = var.start
    if var.type == "Real":
        return float(start) if start is not None else 0.0
    if var.type in ("Integer", "Enumeration"):
        return int(start) if start is not None else 0
    if var.type == "Boolean":
        return str(start).lower() in ("true", "1") if start is not None else False
    return start if start is not None else ""


def run_system(system: System, coupling: str = "jacobi",
               on_log: Optional[Callable[[LogMessage], None]] = None,
               progress: Optional[Callable[[int], None]] = None):
    """Run ``system`` from 0 to ``system.stop_time``; return a pandas DataFrame of every output.

    Parameters
    ----------
    coupling : "jacobi" | "gauss-seidel"
    on_log : called with each log message of each FMU as it arrives.
    progress : called with the number of steps done since the last call.

    Returns
    -------
    DataFrame with columns ``time`` and ``<instance>.<variable>`` (every output), N + 1 rows.
    """
    import pandas as pd

    if coupling not in COUPLINGS:
        raise ValueError(f"coupling {coupling!r} is not one of {', '.join(COUPLINGS)}")
    h, n_steps = system.step, system.n_steps
    instances: dict[str, FmuInstance] = {}
    where = {"instance": None, "t": 0.0}
    try:
        for f in system.fmus:
            where["instance"] = f.name
            instances[f.name] = FmuInstance(f.fmu, f.name, on_log=on_log)
        system = validate_system(system, {n: i.variables for n, i in instances.items()})
        order = [f.name for f in system.fmus]
        out_names = {n: instances[n].names("output") for n in order}
        connected = {n: [] for n in order}
        for c in system.connections:
            connected[c.dst].append((c.dst_var, c.src, c.src_var))
        events = sorted(system.scenario.events if system.scenario else (),
                        key=lambda e: (apply_step(e.time, h), e.index))
        # variables a scenario drives that no connection does: set from their base value each step
        base: dict[str, dict[str, Any]] = {n: {} for n in order}
        init_only: dict[str, set[str]] = {n: set() for n in order}
        for e in events:
            if any(e.variable == dst for dst, _, _ in connected[e.model]):
                continue
            var = instances[e.model].variables[e.variable]
            params = system.fmu(e.model).parameters
            base[e.model][e.variable] = params.get(e.variable, _start_value(var))
            if var.causality == "parameter" and var.variability != "tunable":
                init_only[e.model].add(e.variable)
        modifiers = Modifiers()
        outputs: dict[str, dict[str, Any]] = {}

        def inputs_of(name: str) -> dict[str, Any]:
            values = {dst: modifiers.value(name, dst, outputs[src][src_var]) for dst, src, src_var in connected[name]}
            for var, value in base[name].items():
                if var not in init_only[name]:
                    values[var] = modifiers.value(name, var, value)
            return values

        def read(name: str) -> None:
            where["instance"] = name
            outputs[name] = instances[name].get(out_names[name])

        columns = ["time"] + [f"{n}.{v}" for n in order for v in out_names[n]]
        rows: list[list[Any]] = []

        def record(t: float) -> None:
            rows.append([t] + [outputs[n][v] for n in order for v in out_names[n]])

        # ---- initialisation (FMI 2.0 order), with the events due at n = 0 already in force
        k = 0
        while k < len(events) and apply_step(events[k].time, h) == 0:
            modifiers.apply(events[k])
            k += 1
        for name in order:
            where["instance"] = name
            instances[name].setup_experiment(0.0, system.stop_time)
            params = dict(system.fmu(name).parameters)
            params.update({v: modifiers.value(name, v, base[name][v]) for v in init_only[name]})
            instances[name].set(params)
        for name in order:
            where["instance"] = name
            instances[name].enter_initialization()
        for name in order:
            read(name)
        for name in order:
            where["instance"] = name
            instances[name].set(inputs_of(name))
        for name in order:
            where["instance"] = name
            instances[name].exit_initialization()
        for name in order:
            read(name)
        record(0.0)

        # ---- stepping
        for n in range(n_steps):
            t = n * h
            where["t"] = t
            while k < len(events) and apply_step(events[k].time, h) <= n:
                modifiers.apply(events[k])
                k += 1
            if coupling == "jacobi":
                values = {name: inputs_of(name) for name in order}
                for name in order:
                    where["instance"] = name
                    instances[name].set(values[name])
                for name in order:
                    where["instance"] = name
                    instances[name].do_step(t, h)
                for name in order:
                    read(name)
            else:
                for name in order:
                    where["instance"] = name
                    instances[name].set(inputs_of(name))
                    instances[name].do_step(t, h)
                    read(name)
            record((n + 1) * h)
            if progress is not None:
                progress(1)
        return pd.DataFrame(rows, columns=columns)
    except FmuError as exc:
        message = str(exc)
        if "at t =" not in message:
            message += f" (at t = {where['t']:.6g} s)"
        raise RunError(message) from None
    finally:
        for inst in instances.values():
            inst.close()


# ====================================================================== command line
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.master",
        description="Run a case of the paper's simulation study (section 4) through the FMUs and write "
                    "CSVs, summary.json and figures.",
        epilog="Exit status: 0 success, 2 bad arguments or a bad case/scenario file, 1 a failed run.")
    add_run_arguments(parser, out_help="output directory (default: results/<case>/ under the current directory); "
                                       "replaced atomically when the run succeeds",
                      fault_info_help="override the controllers' fault_info parameter: 'oracle' (the controller is "
                                      "told the fault through its fault_rudder_* inputs) or 'detect' (its own detector)")
    parser.add_argument("--coupling", choices=COUPLINGS,
                        help="co-simulation coupling (default: the case's, else jacobi): 'jacobi' steps all FMUs "
                             "on the outputs at t; 'gauss-seidel' steps them in the case's order on the "
                             "freshest outputs")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar, no table, no FMU warnings (FMU errors and the final error are "
                             "still shown)")
    return parser


def add_run_arguments(parser: argparse.ArgumentParser, out_help: str, fault_info_help: str) -> None:
    """The options every case runner shares (this master and ``cosim.libcosim``); --quiet is added last."""
    parser.add_argument("case", help="case1 | case2 | case3 (cosim/cases/<name>.toml) or a path to a case .toml")
    parser.add_argument("--controllers", metavar="A,B",
                        help="comma-separated subset of the case's controllers to run (default: all of them)")
    parser.add_argument("--out", metavar="DIR", type=Path, help=out_help)
    parser.add_argument("--no-plots", action="store_true", help="write CSVs and summary.json only, no PNG figures")
    parser.add_argument("--fault-info", choices=("oracle", "detect"), help=fault_info_help)


class CommandError(Exception):
    """A command-line run that must stop: ``code`` is the exit status, the message its one-line reason."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


def select_run(args: argparse.Namespace, default_out: Callable[[Any], Path]):
    """(case, chosen controllers, output folder, parameter overrides) from the shared options.

    Raises CommandError(2, ...) for a bad case or scenario file, unknown controllers or a bad --out.
    """
    try:
        case = load_case(args.case)
    except (CaseError, ScenarioError) as exc:
        raise CommandError(2, str(exc)) from None
    if args.controllers:
        chosen = [c.strip() for c in args.controllers.split(",") if c.strip()]
        unknown = [c for c in chosen if c not in case.controllers]
        if unknown or not chosen:
            raise CommandError(2, f"--controllers: unknown controller(s) {unknown} for {case.name}; "
                                  f"choose from {', '.join(case.controllers)}")
    else:
        chosen = list(case.controllers)
    out_dir = args.out if args.out is not None else default_out(case)
    if out_dir.exists() and not out_dir.is_dir():
        raise CommandError(2, f"--out: {out_dir} exists and is not a directory")
    overrides = {"fault_info": args.fault_info} if args.fault_info else {}
    return case, chosen, out_dir, overrides


def build_fmus(case, chosen: Sequence[str]) -> None:
    """Build the project's FMUs the chosen systems use, when missing or stale; CommandError(1, ...) on failure."""
    from cosim.build import FMUS, ensure_built

    names = [n for n in case.fmu_names(chosen) if n in FMUS]
    try:
        ensure_built(names, quiet=True)
    except Exception as exc:  # noqa: BLE001 - any build failure ends the run
        raise CommandError(1, f"could not build the FMUs {names}: {type(exc).__name__}: {exc}") from None


class _Console:
    """Prints to stderr without breaking a tqdm bar."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.bar = None

    def write(self, text: str) -> None:
        if self.bar is not None:
            from tqdm import tqdm
            tqdm.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr)

    def log(self, msg: LogMessage) -> None:
        if msg.status in ("ERROR", "FATAL", "DISCARD") or (msg.status == "WARNING" and not self.quiet):
            self.write(f"[{msg.instance}] FMU {msg.status}: {msg.message.rstrip()}")


def _fail(code: int, message: str) -> int:
    print(f"error: {' '.join(message.split())}", file=sys.stderr)
    return code


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)

    # ---- the case (form), the controllers, the options (exit 2), then the FMUs (exit 1)
    try:
        case, chosen, out_dir, overrides = select_run(args, lambda case: Path("results") / case.name)
        build_fmus(case, chosen)
    except CommandError as exc:
        return _fail(exc.code, str(exc))
    coupling = args.coupling or case.coupling

    # ---- every system checked against its FMUs before anything runs
    try:
        described: dict[Path, dict] = {}
        systems = {}
        for c in chosen:
            system = case.system(c, overrides)
            variables = {f.name: described.setdefault(f.fmu, describe(f.fmu)) for f in system.fmus}
            if coupling == "gauss-seidel" and "delay_compensation" in variables.get("controller", {}):
                # the plant is stepped first and the controller sees its fresh outputs: no delay to compensate
                system = case.system(c, {**overrides, "delay_compensation": False})
            systems[c] = validate_system(system, variables, where=f"{case.path.name} [controllers.{c}]")
    except (CaseError, ScenarioError) as exc:
        return _fail(2, str(exc))

    console = _Console(args.quiet)

    def run_one(c: str, bar):
        console.bar = bar
        try:
            return run_system(systems[c], coupling, on_log=console.log,
                              progress=bar.update if bar is not None else None)
        finally:
            console.bar = None

    return write_runs(case, chosen, systems, run_one, out_dir, coupling=coupling, fault_info=args.fault_info,
                      plots=not args.no_plots, quiet=args.quiet)


def write_runs(case, chosen: Sequence[str], systems: dict, run_one: Callable, out_dir: Path, *, coupling: str,
               fault_info: Optional[str], plots: bool, quiet: bool, engine: Optional[str] = None,
               failures: tuple = (RunError,)) -> int:
    """Run each chosen controller with ``run_one(controller, progress_bar_or_None) -> DataFrame`` and
    write, atomically, its CSV, ``summary.json`` and the figures into ``out_dir``; print the table.

    Shared by this master and ``cosim.libcosim``. Returns the exit status: 0, 1 on a failed run
    (an exception in ``failures``, or any other error, reported in one line), 130 on Ctrl-C.
    """
    from cosim import metrics
    from cosim.atomic import atomic_directory

    show_bar = sys.stderr.isatty() and not quiet
    fault_time = metrics.fault_time(case)
    labels = {c: case.controllers[c].label for c in chosen}
    suffix = f" ({engine})" if engine else ""
    current = None
    try:
        with atomic_directory(out_dir) as tmp:
            results = {}
            for c in chosen:
                current = c
                bar = None
                if show_bar:
                    from tqdm import tqdm
                    bar = tqdm(total=systems[c].n_steps, desc=f"{case.name} {c}{suffix}", unit="step",
                               file=sys.stderr, leave=False)
                try:
                    df = run_one(c, bar)
                finally:
                    if bar is not None:
                        bar.close()
                df.to_csv(tmp / f"{c}.csv", index=False)
                results[c] = df
            current = None
            summary = metrics.summarize(case, results, fault_time, coupling=coupling,
                                        fault_info=fault_info, labels=labels)
            if engine:
                summary["engine"] = engine
            (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
            if plots:
                from cosim import plots as figures
                figures.make_figures(results, tmp, fault_time=fault_time, labels=labels,
                                     figures=case.figures, title=f"{case.name}{suffix}: {case.description}")
    except failures as exc:
        return _fail(1, f"{case.name} [{current}]: {exc}; no results written")
    except KeyboardInterrupt:
        return _fail(130, "interrupted; no results written")
    except Exception as exc:  # noqa: BLE001 - e.g. disk full: one line, exit 1
        where = f" [{current}]" if current else ""
        return _fail(1, f"{case.name}{where}: {type(exc).__name__}: {exc}; no results written")
    if not quiet:
        print(metrics.format_table(summary))
        print(f"results in {out_dir}/", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
